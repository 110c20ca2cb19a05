"""``physguide demo``: the main job on the embedded sample input.

Builds (or reuses) the sample keypoint bag, plays it through the node graph
with ``physguide run`` (config/replay.yaml), records the graph's outputs to an
MCAP bag, and writes a picture of what happened. At this stage of the project
the graph is bag_player -> keypoints_check -> bag_recorder; the estimator and
the physics tracker join it as they land.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from .bagio import BagError, bag_info, read_messages, typestore
from .paths import config_file
from .sample import FAULTS, write_sample_bag


def _log(msg: str) -> None:
    print(f'[physguide demo] {msg}', flush=True)


def _plot(out_png: Path, checked: list, statuses: list, inputs: list) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from physguide_perception.keypoints import COCO17

    fig = plt.figure(figsize=(12, 7))
    gs = fig.add_gridspec(2, 4, height_ratios=[1.3, 1])
    edges = [(5, 7), (7, 9), (6, 8), (8, 10), (5, 6), (5, 11), (6, 12), (11, 12),
             (11, 13), (13, 15), (12, 14), (14, 16), (0, 5), (0, 6)]
    picks = np.linspace(0, len(checked) - 1, 4).astype(int) if checked else []
    for col, idx in enumerate(picks):
        ax = fig.add_subplot(gs[0, col])
        t, kp = checked[idx]
        for a, b in edges:
            if kp[a, 2] > 0 and kp[b, 2] > 0:
                ax.plot(kp[[a, b], 0], kp[[a, b], 1], '-', color='tab:blue')
        seen = kp[:, 2] > 0
        ax.scatter(kp[seen, 0], kp[seen, 1], s=12, c=kp[seen, 2], cmap='viridis', vmin=0, vmax=1)
        ax.set_xlim(0, 640)
        ax.set_ylim(480, 0)
        ax.set_aspect('equal')
        ax.set_title(f't = {t:.2f} s', fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    ax = fig.add_subplot(gs[1, :])
    if checked:
        t = np.array([c[0] for c in checked])
        for name in ('left_ankle', 'right_ankle', 'left_wrist'):
            j = COCO17.index(name)
            x = [c[1][j, 0] if c[1][j, 2] > 0 else np.nan for c in checked]   # gaps where dropped
            ax.plot(t, x, '.-', ms=3, label=f'{name} x (px)')
    reasons = sorted({s[1] for s in statuses} - {'ok'})
    for k, reason in enumerate(reasons):
        ts = [s[0] for s in statuses if s[1] == reason]
        ax.vlines(ts, 0, 640, colors=f'C{k + 3}', linestyles='dotted', label=f'status: {reason}')
    ax.set_xlabel('input stamp (s from start)')
    ax.set_ylim(200, 450)
    ax.legend(fontsize=8, loc='upper right', ncol=2)
    ax.set_title(f'{len(inputs)} frames in, {len(statuses)} statuses out, {len(checked)} frames passed on')
    fig.tight_layout()
    fig.savefig(out_png, dpi=100)
    plt.close(fig)


def run_demo(out_dir: str | Path = 'build/demo', processes: bool = False, frames: int = 150) -> int:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sample = out / 'sample_keypoints'
    try:
        info = bag_info(sample) if sample.exists() else None
    except BagError:
        info = None
    if info is None or info.message_count == 0 or {t.name: t.count for t in info.topics}.get('/keypoints') != frames:
        shutil.rmtree(sample, ignore_errors=True)
        _log(f'writing the sample input {sample} ({frames} frames, seeded)')
        write_sample_bag(sample, frames=frames)
    else:
        _log(f'reusing the sample input {sample}')
    outputs = out / 'outputs'
    shutil.rmtree(outputs, ignore_errors=True)
    cmd = [sys.executable, '-m', 'physguide_bringup.cli', 'run', '-c', str(config_file('replay.yaml')),
           '-p', f'bag_player.bag={sample}', '-p', f'bag_recorder.output={outputs}']
    if processes:
        cmd.append('--processes')
    _log('running: physguide run -c config/replay.yaml ' + ' '.join(cmd[6:]))
    t0 = time.monotonic()
    res = subprocess.run(cmd)
    wall = time.monotonic() - t0
    if res.returncode != 0:
        _log(f'physguide run failed with exit code {res.returncode}')
        return res.returncode

    store = typestore()
    inputs = [store.deserialize_cdr(m.data, m.msgtype) for m in read_messages(sample, ['/keypoints'])]
    t_first = inputs[0].header.stamp.sec + inputs[0].header.stamp.nanosec * 1e-9 if inputs else 0.0

    def rel(stamp):
        return stamp.sec + stamp.nanosec * 1e-9 - t_first

    statuses, checked = [], []
    for m in read_messages(outputs):
        msg = store.deserialize_cdr(m.data, m.msgtype)
        if m.topic.endswith('keypoints/status'):
            statuses.append((rel(msg.header.stamp), msg.reason))
        elif m.topic.endswith('keypoints/checked'):
            checked.append((rel(msg.header.stamp), np.column_stack([msg.x, msg.y, msg.confidence])))
    png = out / 'keypoints_status.png'
    _plot(png, checked, statuses, inputs)
    counts = Counter(r for _, r in statuses)
    accounted = len(statuses) == len(inputs)
    duration = rel(inputs[-1].header.stamp) if inputs else 0.0
    _log('outputs:')
    print(f'  sample input      {sample}')
    print(f'  recorded outputs  {outputs}  (physguide bag info {outputs})')
    print(f'  picture           {png}')
    print(f'\nSummary: {len(inputs)} keypoint frames in ({duration:.2f} s of input at 30 fps), '
          f'{len(statuses)} status messages out, {len(checked)} frames passed on as clean COCO-17. '
          f'Status reasons: {", ".join(f"{k} {v}" for k, v in sorted(counts.items()))}. '
          f'Injected faults: {len([f for i, f in FAULTS.items() if i < frames])} '
          f'({", ".join(sorted(set(FAULTS.values())))}). '
          f'Every input frame accounted for: {"yes" if accounted else "NO"}. '
          f'Graph wall time {wall:.1f} s including start-up, '
          f'{len(inputs) / max(wall, 1e-9):.1f} frames/s end to end at playback rate 1.0.')
    return 0 if accounted else 1

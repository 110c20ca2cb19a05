"""Damaged bags are caught and named in one line (never a traceback), bags we write carry chunk
CRCs, output pipes closed early end quietly, and a signal during `bag from-video` leaves a bag of
complete frames."""

import shutil
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

from helpers import ROOT, physguide

from physguide_bringup.bagio import BagError, bag_info
from physguide_bringup.demo import SAMPLE
from physguide_bringup.sample import write_sample_bag


def _flip(bag, n=64):
    """Flip ``n`` bytes in the middle of the bag's MCAP file."""
    f = next(bag.glob('*.mcap'))
    data = bytearray(f.read_bytes())
    mid = len(data) // 2
    for i in range(n):
        data[mid + i] ^= 0xFF
    f.write_bytes(bytes(data))


def _one_error_line(res, prog):
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert 'Traceback' not in res.stderr, res.stderr
    assert any(ln.startswith(prog) and 'error' in ln for ln in lines), res.stderr


def test_bags_we_write_carry_chunk_crcs_and_damage_is_found(tmp_path):
    write_sample_bag(tmp_path / 'bag', frames=200)
    raw = next((tmp_path / 'bag').glob('*.mcap')).read_bytes()
    import struct
    start = raw.index(b'\x06', 8)                    # the first chunk record after the header
    assert struct.unpack_from('<I', raw, start + 9 + 24)[0] != 0          # its CRC is written
    assert bag_info(tmp_path / 'bag').message_count > 200
    _flip(tmp_path / 'bag')
    with pytest.raises(BagError, match='corrupt|damaged'):
        bag_info(tmp_path / 'bag')
    res = physguide('bag', 'info', str(tmp_path / 'bag'))
    assert res.returncode == 1
    _one_error_line(res, 'physguide bag info')
    assert 'checksum' in res.stderr


def test_a_message_that_does_not_decode_is_named(tmp_path):
    """A bag without CRCs (written elsewhere) whose message bytes are cut: the decode fails and
    bag info names the topic, the message's index and its time."""
    from physguide_bringup.bagio import typestore
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = typestore()
    T = store.types
    with Writer(tmp_path / 'b', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/chatter', 'std_msgs/msg/String', typestore=store)
        for i in range(5):
            data = store.serialize_cdr(T['std_msgs/msg/String'](data=f'hello {i}'), 'std_msgs/msg/String')
            w.write(conn, 1_000_000_000 + i, data if i != 3 else data[:6])   # message 3 is cut short
    res = physguide('bag', 'info', str(tmp_path / 'b'))
    assert res.returncode == 1
    _one_error_line(res, 'physguide bag info')
    assert '/chatter message 3' in res.stderr and '1.000000003' in res.stderr


def test_demo_and_export_on_damaged_bags_fail_in_one_line(tmp_path):
    sample = tmp_path / 'sample'
    shutil.copytree(SAMPLE, sample)
    _flip(sample)
    res = physguide('demo', '--sample', str(sample), '--out', str(tmp_path / 'demo'), timeout=120)
    assert res.returncode == 1 and 'Traceback' not in res.stderr + res.stdout
    assert 'checksum' in res.stdout + res.stderr
    from physguide_bringup.export import write_run_bag
    from physguide_physics.humanoid import BodyDims, build_humanoid
    hum = build_humanoid(BodyDims.standard(1.75))
    write_run_bag(np.tile(hum.rest_qpos(), (400, 1)), hum, tmp_path / 'run')
    _flip(tmp_path / 'run')
    res = physguide('export', '--bag', str(tmp_path / 'run'), '--bvh', str(tmp_path / 'h.bvh'))
    assert res.returncode == 1
    _one_error_line(res, 'physguide export')


def test_a_pipe_closed_early_ends_quietly():
    cmd = f'set -o pipefail; "{sys.executable}" -m physguide_bringup.cli bag info "{SAMPLE}" | head -c 0'
    res = subprocess.run(['bash', '-c', cmd], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert 'Traceback' not in res.stderr and 'BrokenPipe' not in res.stderr


def test_a_signal_during_from_video_leaves_complete_frames(tmp_path):
    from skimage import data as skdata
    astro = cv2.cvtColor(cv2.resize(skdata.astronaut(), (240, 240)), cv2.COLOR_RGB2BGR)
    writer = cv2.VideoWriter(str(tmp_path / 'v.avi'), cv2.VideoWriter_fourcc(*'MJPG'), 30.0, (320, 240))
    for k in range(400):
        frame = np.full((240, 320, 3), 120, np.uint8)
        frame[:, k % 80:k % 80 + 240] = astro
        writer.write(frame)
    writer.release()
    out = tmp_path / 'bag'
    proc = subprocess.Popen([sys.executable, '-m', 'physguide_bringup.cli', 'bag', 'from-video', str(tmp_path / 'v.avi'),
                             '-o', str(out), '--keypoints'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT)
    deadline = time.monotonic() + 60
    while not out.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(3.0)                                    # some frames are written
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert 'interrupted (SIGINT)' in err and 'Traceback' not in err
    counts = {t.name: t.count for t in bag_info(out).topics}
    assert 0 < counts['/image'] < 400
    assert counts['/image'] == counts['/camera_info'] == counts['/keypoints'], counts

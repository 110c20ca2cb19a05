"""Putting each window's kinematic estimate on the floor before it is tracked (ROS-free, numpy).

One camera says little of how far away a person is, and through the camera's pose that error
becomes one of height too: the estimator's kinematic poses (guided, with the detector's 3D, on
12 validation clips) had their lowest point 30 mm above the floor at the median of the frames
where the truth touches it, 76 mm under it at the 10th percentile and 136 mm above it at the
90th; single clips sat 22 cm under it and 31 cm above it. The tracker's character stands on the
floor whatever its reference does, and the residual root force it may use is small, so it
cannot follow a reference that floats or sinks: by 25 cm of mean joint distance the frame counts
as failed and the character is re-seeded (on those 12 clips 80 % of the frames were tracked, and
41 % of the clip that floated 31 cm).

:func:`ground_to_floor` moves a window's poses up or down, all by the same height, so that the
window's floor level (a low quantile of its frames' lowest points, over the frames with a
detection: in half a second someone on their feet touches the floor) lies on the floor, z = 0
of the world. The estimator does it to every window it tracks (the final one, and those the
guidance simulates); ``EstimatorConfig.ground`` turns it off. Tried and not kept: moving along
the lines of sight instead (which keeps the image positions: the depth the floor would resolve)
put the root 0.4 to 1.1 m farther from the truth and tracked fewer frames (see the README).
"""

from __future__ import annotations

import numpy as np


def ground_to_floor(qpos: np.ndarray, lowest: np.ndarray, use: np.ndarray | None = None,
                    quantile: float = 0.2) -> np.ndarray:
    """(N, nq) world qpos (free root first, z up), (N,) height of each pose's lowest point (m),
    (N,) bool frames whose lowest point counts (default all) -> (N, nq), every frame moved up or
    down by the same height so that the ``quantile`` of the counted frames' lowest points is 0.
    Unchanged when no counted frame has a finite height."""
    if not 0.0 <= quantile <= 1.0:
        raise ValueError(f'quantile must be within 0..1, got {quantile}')
    q = np.array(qpos, dtype=np.float64, copy=True)
    low = np.asarray(lowest, dtype=np.float64)
    use = np.ones(len(q), bool) if use is None else np.asarray(use, bool)
    use = use & np.isfinite(low)
    if use.any():
        q[:, 2] -= float(np.quantile(low[use], quantile))
    return q

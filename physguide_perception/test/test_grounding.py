"""Putting a window's kinematic poses on the floor (physguide_perception.grounding; ROS-free, real
mujoco kinematics of the sample walk's humanoid), and the estimator doing it before it tracks."""

import numpy as np
import pytest

from physguide_perception.grounding import ground_frames, ground_to_floor
from physguide_perception.motion import Kinematics

from walk_sample import load_sample_walk, load_sample_walk_qpos


@pytest.fixture(scope='module')
def walk():
    _, _, cam, hum = load_sample_walk()
    kin = Kinematics(hum)
    return load_sample_walk_qpos(hum), cam, kin


def _lowest(kin, q):
    return kin(q, lowest=True)[2]


@pytest.mark.parametrize('lift', [0.25, -0.15])
def test_a_floating_or_sunken_window_comes_onto_the_floor(walk, lift):
    """The walk's 16 frames lifted (or sunk) by ``lift``: after grounding (quantile 0: the lowest
    frame) the window's lowest point is on the floor, every frame moved by the same height, the
    pose and the place across the floor left alone; the walk's own heights come back."""
    q, cam, kin = walk
    win = q[20:36].copy()
    own = _lowest(kin, win)
    win[:, 2] += lift
    low = _lowest(kin, win)
    out = ground_to_floor(win, low, quantile=0.0)
    after = _lowest(kin, out)
    print(f'lift {lift:+.2f} m: lowest {1000 * low.min():.1f} -> {1000 * after.min():.1f} mm '
          f'(the walk itself {1000 * own.min():.1f})')
    assert abs(after.min()) < 1e-9
    np.testing.assert_allclose(out[:, 2] - win[:, 2], -low.min(), atol=1e-12)
    np.testing.assert_array_equal(out[:, :2], win[:, :2])
    np.testing.assert_array_equal(out[:, 3:], win[:, 3:])
    np.testing.assert_allclose(after - own, -own.min(), atol=1e-9)


def test_quantile_counted_frames_and_nothing_to_count(walk):
    """The floor level is the quantile of the counted frames' lowest points; frames not counted
    (no detection) or without a finite height do not set it; nothing counted: unchanged."""
    q, _, _ = walk
    win = q[20:36].copy()
    low = np.linspace(0.0, 0.15, len(win))
    use = np.ones(len(win), bool)
    use[:4] = False
    out = ground_to_floor(win, low, use=use, quantile=0.5)
    np.testing.assert_allclose(out[:, 2] - win[:, 2], -np.median(low[4:]))
    low_nan = low.copy()
    low_nan[4] = np.nan
    np.testing.assert_allclose(ground_to_floor(win, low_nan, use=use, quantile=0.0)[:, 2] - win[:, 2], -low[5])
    np.testing.assert_array_equal(ground_to_floor(win, low, use=np.zeros(len(win), bool)), win)
    with pytest.raises(ValueError, match='quantile'):
        ground_to_floor(win, low, quantile=1.5)


def test_frames_near_the_floor_come_onto_it_and_a_flight_keeps_its_arc(walk):
    """Per frame: the walk's 16 frames with their heights disturbed by a seeded +-3 cm (a single
    camera's depth noise) and a hop of 25 cm in the middle: with a 10 cm band every frame near the
    floor has its lowest point on it, the hop's frames move as the frames on the floor around
    them do (the arc kept, 25 cm up), nothing moves across the floor or changes its pose; a band
    of 0, or no frame within it, changes nothing."""
    q, _, kin = walk
    win = q[20:36].copy()
    win[:, 2] -= _lowest(kin, win)                  # every frame on the floor
    rng = np.random.default_rng(0)
    noise = rng.uniform(-0.03, 0.03, len(win))
    hop = np.zeros(len(win))
    hop[6:10] = [0.15, 0.25, 0.25, 0.15]
    win[:, 2] += noise + hop
    low = _lowest(kin, win)
    out = ground_frames(win, low, 0.10)
    after = _lowest(kin, out)
    air = hop > 0
    print(f'lowest points {np.round(1000 * low).astype(int)} -> {np.round(1000 * after).astype(int)} mm')
    np.testing.assert_allclose(after[~air], 0.0, atol=1e-9)
    between = np.interp(np.flatnonzero(air), np.flatnonzero(~air), noise[~air])
    np.testing.assert_allclose(after[air], hop[air] + noise[air] - between, atol=1e-9)
    assert after[air].min() > 0.1
    np.testing.assert_array_equal(out[:, :2], win[:, :2])
    np.testing.assert_array_equal(out[:, 3:], win[:, 3:])
    np.testing.assert_array_equal(ground_frames(win, low, 0.0), win)
    np.testing.assert_array_equal(ground_frames(win, low + 0.5, 0.10), win)


@pytest.mark.parametrize('raise_by', [0.0, 0.4])
def test_the_estimator_puts_its_windows_on_the_floor(walk, raise_by):
    """The shipped networks on the sample walk's detections (denoised, T=5, without physics and so
    unguided), the camera believed ``raise_by`` higher than it is (a wrong camera height parameter
    lifts the whole estimate):
    grounded, the kinematic poses' lowest point sits on the floor (median within 2 cm, the floor
    level being a low quantile of each window); not grounded, it floats by about the error."""
    from dataclasses import replace

    from physguide_perception.runtime import MotionModels
    from physguide_perception.sampling import EstimatorConfig, SamplerConfig, SlidingWindowEstimator
    kps, _, cam, hum = load_sample_walk()
    believed = replace(cam, position=cam.position + np.array([0.0, 0.0, raise_by]))
    kin = Kinematics(hum)
    models = MotionModels()
    medians, on_floor = {}, {}
    for ground, band in ((True, 0.0), (False, 0.0), (True, 0.1)):
        est = SlidingWindowEstimator(models, hum, believed, EstimatorConfig(physics=False, ground=ground, ground_band=band,
                                                                            sampler=SamplerConfig(5, 0)), seed=0)
        est.reset()
        frames = []
        for f in range(len(kps)):
            frames += est.push(f, kps[f])
        frames += est.flush()
        q = np.array([fr.kinematic for fr in frames if fr.kinematic is not None and fr.status == 'ok'])
        low = _lowest(kin, q)
        medians[ground, band] = float(np.median(low))
        on_floor[ground, band] = float(np.mean(np.abs(low) < 1e-6))
    print(f'camera {raise_by:.1f} m higher than believed: lowest point median {1000 * medians[True, 0.0]:.1f} mm '
          f'grounded, {1000 * medians[False, 0.0]:.1f} mm not; frames on the floor {100 * on_floor[True, 0.0]:.0f} %, '
          f'{100 * on_floor[True, 0.1]:.0f} % with each frame put down (ground_band 0.1)')
    assert abs(medians[True, 0.0]) < 0.02
    # each frame within the band comes down: the walk has no frame in the air
    assert on_floor[True, 0.1] > 0.9 > on_floor[True, 0.0]
    if raise_by:
        assert medians[False, 0.0] > 0.5 * raise_by


def test_standing_feet_are_levelled_and_swinging_feet_left_alone(walk):
    """The sample walk's humanoid standing still with both feet turned 12 degrees toes-down on
    the floor: levelled fully the soles are flat and the toe hinges straight, at half weight half
    the pitch is left, the ankle joints do not move; a foot lifted 10 cm, or one that moves faster
    than 0.25 m/s, is not touched; weights outside 0..1 are refused."""
    from physguide_perception.grounding import StanceFeet
    from physguide_perception.sampling import EstimatorConfig
    q, cam, kin = walk
    feet = StanceFeet(kin.model)
    rest = np.zeros(kin.model.nq)
    rest[3] = 1.0                    # standing upright, every hinge at zero
    win = np.repeat(rest[None], 8, axis=0)
    for foot in feet.feet:
        win[:, foot['toe']] = 0.2
    tilt = np.radians(12.0)
    for foot in feet.feet:          # the hinge's sign: the one that turns the toes down
        trial = win[0].copy()
        trial[foot['pitch']] += tilt
        win[:, foot['pitch']] += tilt if feet._pitch(trial, foot) > 0 else -tilt
    win[:, 2] -= _lowest(kin, win).min()
    assert feet.standing(win, 30.0).all()
    before = [np.degrees(feet._pitch(win[0], f)) for f in feet.feet]
    full = feet(win, 30.0, 1.0)
    half = feet(win, 30.0, 0.5)
    after = [np.degrees(feet._pitch(full[0], f)) for f in feet.feet]
    mid = [np.degrees(feet._pitch(half[0], f)) for f in feet.feet]
    print(f'sole pitch {before} -> {after} (half weight {mid}) degrees')
    assert all(b == pytest.approx(12.0, abs=0.5) for b in before)
    assert all(abs(a) < 0.05 for a in after) and all(m == pytest.approx(b / 2, abs=0.2) for m, b in zip(mid, before))
    for foot in feet.feet:
        assert np.all(full[:, foot['toe']] == 0.0) and np.allclose(half[:, foot['toe']], 0.1)
    j_before, _ = kin(win)
    j_after, _ = kin(full)
    np.testing.assert_allclose(j_after[:, [7, 8]], j_before[:, [7, 8]], atol=1e-9)     # the ankle joints
    # only the frames asked for change
    part = feet(win, 30.0, 1.0, slice(4, None))
    np.testing.assert_array_equal(part[:4], win[:4])
    # lifted 10 cm, or walking at 0.6 m/s: no foot stands
    lifted = win.copy()
    lifted[:, 2] += 0.10
    moving = win.copy()
    moving[:, 0] += 0.02 * np.arange(len(win))
    for other in (lifted, moving):
        assert not feet.standing(other, 30.0).any()
        np.testing.assert_array_equal(feet(other, 30.0, 1.0), other)
    with pytest.raises(ValueError):
        feet(win, 30.0, 1.5)
    with pytest.raises(ValueError):
        EstimatorConfig(level_feet=-0.1).validate()
    with pytest.raises(ValueError, match='ground_band'):
        EstimatorConfig(ground_band=-0.1).validate()

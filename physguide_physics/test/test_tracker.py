"""Physics tracker: standing, walking, floating references, bad references, streaming."""

import numpy as np
import pytest

from physguide_physics import metrics
from physguide_physics.humanoid import BodyDims, build_humanoid
from physguide_physics.mocap.bvh import read_bvh
from physguide_physics.mocap.rigs import resample, to_canonical
from physguide_physics.retarget import Retargeter
from physguide_physics.tracker import Tracker

pytest.importorskip('mujoco')


@pytest.fixture(scope='module')
def standing():
    hum = build_humanoid(BodyDims.standard(1.75))
    return hum, Tracker(hum)


def _lowest(tracker, qpos):
    out = []
    for q in qpos:
        tracker.data.qpos[:] = q
        tracker._mj.mj_kinematics(tracker.model, tracker.data)
        out.append(tracker._lowest_point())
    return np.array(out)


def test_standing_still_for_ten_seconds(standing):
    hum, tr = standing
    ref = np.tile(hum.rest_qpos(), (300, 1))
    res = tr.simulate(ref, commit=300)
    assert res.success.all()
    assert np.abs(res.qpos[:, 2] - hum.standing_height).max() < 0.02
    feet = [c for c in res.contacts[-1] if c.in_contact]
    assert {c.body for c in feet} >= {'left_ankle', 'right_ankle'}
    total = sum(c.normal_force for c in feet)
    assert total == pytest.approx(hum.dims.mass * 9.81, rel=0.15)     # the feet carry the body
    assert all(c.normal[2] > 0.9 for c in feet)                        # normals point up


def test_floating_reference_ends_on_the_floor(standing):
    hum, tr = standing
    tr._committed = None
    ref = np.tile(hum.rest_qpos(), (90, 1))
    ref[:, 2] += 0.10
    res = tr.simulate(ref, commit=0)
    lowest = _lowest(tr, res.qpos[30:])
    in_contact = np.array([any(c.in_contact for c in cs) for cs in res.contacts[30:]])
    assert in_contact.all()
    assert metrics.max_penetration(lowest) <= 5.0
    assert metrics.floating(lowest, in_contact) <= 10.0


def test_bad_references_are_reported_not_raised(standing):
    hum, tr = standing
    tr._committed = None
    ref = np.tile(hum.rest_qpos(), (30, 1))
    ref[10] = np.nan
    ref[20, 7:] += 3.0                    # a 3 rad jump in one frame: absurd speed
    res = tr.simulate(ref, commit=0)
    assert res.reasons[10] == 'invalid_reference' and res.reasons[20] == 'invalid_reference'
    assert not res.success[10] and not res.success[20]
    assert res.success[:10].all() and res.success[11:20].all()
    assert np.all(np.isfinite(res.qpos)) and np.all(np.isfinite(res.joints))
    with pytest.raises(ValueError, match='reference must be'):
        tr.simulate(np.zeros((3, 5)))


def test_a_failed_frame_reports_the_error_that_failed_it(standing):
    """A reference that runs away sideways at 4 m/s: the character falls behind, the frames that fail
    report their distance (above fail_error), not the re-seeded character's near-zero one."""
    hum, tr = standing
    tr._committed = None
    ref = np.tile(hum.rest_qpos(), (60, 1))
    ref[20:, 1] += np.arange(40) * 4.0 / 30.0
    res = tr.simulate(ref, commit=0)
    failed = [i for i, r in enumerate(res.reasons) if r == 'tracking_error']
    assert failed and res.resets == len(failed)
    assert all(res.error[i] > tr.config.fail_error for i in failed), res.error[failed]
    assert all(res.error[i] < tr.config.fail_error for i in range(60) if res.success[i])


def test_a_commit_that_simulates_only_its_committed_frames_gives_them_exactly(standing):
    hum, _ = standing
    ref = np.tile(hum.rest_qpos(), (40, 1))
    ref[:, 7] = 0.4 * np.sin(np.linspace(0, 3, 40))          # the left leg swings sideways
    full, part = Tracker(hum), Tracker(hum)
    for k in range(0, 36, 2):                                # the estimator's rhythm: 4 sent, 2 committed
        a = full.simulate(ref[k:k + 4], commit=2)
        b = part.simulate(ref[k:k + 4], commit=2, frames=2)
        assert len(b.qpos) == len(b.success) == len(b.contacts) == 2
        np.testing.assert_array_equal(b.qpos, a.qpos[:2])
        np.testing.assert_array_equal(b.output, a.output[:2])
        assert b.reasons == a.reasons[:2]
    with pytest.raises(ValueError, match='frames must be within 2..4'):
        part.simulate(ref[:4], commit=2, frames=1)


def test_resimulation_is_deterministic_and_commits(standing):
    hum, tr = standing
    tr._committed = None
    ref = np.tile(hum.rest_qpos(), (20, 1))
    ref[:, 7] = np.linspace(0, 0.5, 20)       # raise the left leg sideways
    tr.simulate(ref[:1], commit=1)
    a = tr.simulate(ref[1:], commit=0)
    b = tr.simulate(ref[1:], commit=0)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    c = tr.simulate(ref[1:6], commit=5)
    np.testing.assert_array_equal(c.qpos, a.qpos[:5])
    d = tr.simulate(ref[6:], commit=0)        # continues from the committed frame 5 ...
    e = tr.simulate(ref[6:], commit=0)
    np.testing.assert_array_equal(d.qpos, e.qpos)
    # ... close to the one-shot run (the reference's finite differences differ at window edges)
    assert np.abs(d.qpos[0, :3] - a.qpos[5, :3]).max() < 0.01


def _runaway(hum, n=12):
    """Standing, then running away sideways at 8 m/s from frame 2: frames the character cannot follow."""
    ref = np.tile(hum.rest_qpos(), (n, 1))
    ref[2:, 1] += np.arange(n - 2) * 8.0 / 30.0
    return ref


def test_a_commit_that_fails_commits_a_fallback_that_tracks_every_frame(standing):
    """The runaway reference fails within its committed frames; the standing fallback tracks them
    all, so the tracker commits the fallback: its frames come back, and the committed state is the
    one a plain commit of the fallback leaves (the next window simulates exactly the same)."""
    hum, _ = standing
    ref, still = _runaway(hum), np.tile(hum.rest_qpos(), (12, 1))
    plain = Tracker(hum).simulate(ref, commit=10)
    assert not plain.success[:10].all() and not plain.fallback
    tr, other = Tracker(hum), Tracker(hum)
    res = tr.simulate(ref, commit=10, fallback=still)
    want = other.simulate(still, commit=10)
    assert res.fallback and res.success.all()
    np.testing.assert_array_equal(res.qpos, want.qpos)
    nxt = np.tile(hum.rest_qpos(), (6, 1))
    np.testing.assert_array_equal(tr.simulate(nxt, commit=0).qpos, other.simulate(nxt, commit=0).qpos)


def test_a_fallback_that_fails_too_leaves_the_first_simulation_committed(standing):
    hum, _ = standing
    ref = _runaway(hum)
    worse = ref.copy()
    worse[2:, 1] *= 2.0                      # runs away twice as fast
    tr, other = Tracker(hum), Tracker(hum)
    res = tr.simulate(ref, commit=10, fallback=worse)
    want = other.simulate(ref, commit=10)
    assert not res.fallback and not res.success.all()
    np.testing.assert_array_equal(res.qpos, want.qpos)
    assert res.reasons == want.reasons
    nxt = np.tile(hum.rest_qpos(), (6, 1))
    np.testing.assert_array_equal(tr.simulate(nxt, commit=0).qpos, other.simulate(nxt, commit=0).qpos)


def test_a_fallback_is_not_used_while_the_reference_tracks_or_nothing_is_committed(standing):
    hum, _ = standing
    still = np.tile(hum.rest_qpos(), (12, 1))
    sway = still.copy()
    sway[:, 7] = np.linspace(0, 0.3, 12)     # the left leg out sideways: tracked
    tr, other = Tracker(hum), Tracker(hum)
    res = tr.simulate(sway, commit=10, fallback=_runaway(hum))
    np.testing.assert_array_equal(res.qpos, other.simulate(sway, commit=10).qpos)
    assert res.success.all() and not res.fallback
    probe = tr.simulate(_runaway(hum), commit=0, fallback=still)    # a guided step's re-simulation
    assert not probe.fallback and not probe.success.all()
    for commit in (0, 2):
        with pytest.raises(ValueError, match='fallback must have'):
            tr.simulate(sway, commit=commit, fallback=still[:5])


def test_a_tentative_commit_that_fails_commits_nothing_and_the_same_frames_come_again(standing):
    """``tentative``: the runaway reference fails within its committed frames, so nothing is
    committed (the next window simulates as from the state before); the same frames sent again
    with the standing fallback give what one call with the fallback gives. A tentative commit that
    tracks, or one whose fallback tracks, commits as a plain one does."""
    hum, _ = standing
    ref, still = _runaway(hum), np.tile(hum.rest_qpos(), (12, 1))
    nxt = np.tile(hum.rest_qpos(), (6, 1))
    tr, eager, fresh = Tracker(hum), Tracker(hum), Tracker(hum)
    first = tr.simulate(ref, commit=10, tentative=True)
    plain = Tracker(hum).simulate(ref, commit=10)
    assert not first.committed and not first.fallback and not first.success[:10].all()
    np.testing.assert_array_equal(first.qpos, plain.qpos)              # the frames of a plain simulation
    assert tr._committed is None                                       # nothing committed
    np.testing.assert_array_equal(tr.simulate(nxt, commit=0).qpos, fresh.simulate(nxt, commit=0).qpos)
    again = tr.simulate(ref, commit=10, fallback=still)
    want = eager.simulate(ref, commit=10, fallback=still)
    assert again.committed and again.fallback
    np.testing.assert_array_equal(again.qpos, want.qpos)
    np.testing.assert_array_equal(tr.simulate(nxt, commit=0).qpos, eager.simulate(nxt, commit=0).qpos)
    # from a committed state too: declined, then the same again
    before = tr.simulate(nxt, commit=0).qpos
    assert not tr.simulate(ref, commit=10, tentative=True).committed
    np.testing.assert_array_equal(tr.simulate(nxt, commit=0).qpos, before)
    # tracked, or with a fallback that tracks: committed as without ``tentative``
    sway = still.copy()
    sway[:, 7] = np.linspace(0, 0.3, 12)
    a, b = Tracker(hum), Tracker(hum)
    res = a.simulate(sway, commit=10, tentative=True)
    assert res.committed and res.success.all()
    np.testing.assert_array_equal(res.qpos, b.simulate(sway, commit=10).qpos)
    np.testing.assert_array_equal(a.simulate(nxt, commit=0).qpos, b.simulate(nxt, commit=0).qpos)
    res = a.simulate(ref, commit=10, fallback=still, tentative=True)
    assert res.committed and res.fallback
    np.testing.assert_array_equal(res.qpos, b.simulate(ref, commit=10, fallback=still).qpos)
    # nothing to commit: a re-simulation as ever
    assert a.simulate(ref, commit=0, tentative=True).committed


def test_walking_clip_from_the_test_split(mocap_dir):
    canon = to_canonical(read_bvh(mocap_dir / 'cmu_iclone' / 'All_BVH' / 'subjects' / '007' / '007_03.bvh'))
    pos = resample(canon.positions, canon.fps, 30.0)
    hum = build_humanoid(BodyDims.fit(pos, canon.height_m))
    ref = Retargeter(hum).retarget(pos, 30.0).qpos
    res = Tracker(hum).simulate(ref, commit=len(ref))
    assert res.success.mean() >= 0.9, f'success {res.success.mean():.2f}'
    assert np.all(np.isfinite(res.qpos))
    stance = np.array([any(c.in_contact for c in cs if 'ankle' in c.body or 'foot' in c.body)
                       for cs in res.contacts])
    assert stance.mean() > 0.8


def test_a_reseed_joins_the_motion_without_a_jump(standing):
    """The runaway reference again: each failed frame re-seeds the character on the reference. The
    output glides there: no step beyond the reference's own motion, where an instant re-seed jumps."""
    from physguide_perception.motion import Kinematics
    from physguide_physics.tracker import TrackerConfig
    hum, _ = standing
    kin = Kinematics(hum)
    ref = np.tile(hum.rest_qpos(), (60, 1))
    ref[20:, 1] += np.arange(40) * 4.0 / 30.0
    ref_step = np.linalg.norm(np.diff(kin(ref)[0], axis=0), axis=-1).mean(axis=1)
    extra = {}
    for blend in (0, 15):
        tr = Tracker(hum, TrackerConfig(reseed_blend=blend))
        res = tr.simulate(ref, commit=0)
        assert res.resets > 0
        step = np.linalg.norm(np.diff(kin(res.output)[0], axis=0), axis=-1).mean(axis=1)
        extra[blend] = float(np.max(step - ref_step))                 # the jump beyond the reference's motion
        assert np.abs(kin(res.qpos)[0] - res.joints).max() < 0.02      # qpos and joints: the simulation itself
    assert extra[15] <= ref_step.max(), extra
    assert extra[0] > ref_step.max(), extra                          # without the glide: a jump
    # the glide carries across windows (the estimator commits a few frames per call)
    tr = Tracker(hum, TrackerConfig(reseed_blend=15))
    parts = [tr.simulate(ref[k:k + 4], commit=4) for k in range(0, 60, 4)]
    assert sum(p.resets for p in parts) > 0
    q = np.concatenate([p.output for p in parts])
    step = np.linalg.norm(np.diff(kin(q)[0], axis=0), axis=-1).mean(axis=1)
    assert float(np.max(step - ref_step)) <= ref_step.max()


def test_the_glide_after_a_reseed_stays_out_of_the_floor(standing):
    """A reference that drops 30 cm at once (its feet through the floor) fails the frame; the
    character is re-seeded on the floor and the output glides from where it was, continuing the
    reference's drop: that glide is lifted where it would put a point under the floor."""
    from physguide_perception.motion import Kinematics
    from physguide_physics.tracker import TrackerConfig
    hum, _ = standing
    kin = Kinematics(hum)
    ref = np.tile(hum.rest_qpos(), (40, 1))
    ref[20:, 2] -= 0.3
    assert kin(ref, lowest=True)[2][25] < -0.2                        # the reference goes through the floor
    res = Tracker(hum, TrackerConfig(reseed_blend=15)).simulate(ref, commit=0)
    assert res.resets > 0
    glided = np.flatnonzero(np.abs(res.output - res.qpos).max(axis=1) > 1e-9)
    assert len(glided) > 0                                            # the output did glide
    low = kin(res.output, lowest=True)[2]
    assert low.min() > -0.01, low.min()


def test_the_glide_after_a_reseed_stands_where_the_character_stands(standing):
    """A reference that jumps 30 cm up at once and stays there (a floating estimate) fails the frame;
    the character is re-seeded on the floor and the output glides from where it was, continuing the
    reference's rise: while the character stands on the floor, the glide's lowest point is kept at
    the character's (on a real clip the published feet floated up to 5 cm over 14 frames)."""
    from physguide_perception.motion import Kinematics
    from physguide_physics.tracker import TrackerConfig
    hum, _ = standing
    kin = Kinematics(hum)
    ref = np.tile(hum.rest_qpos(), (40, 1))
    ref[20:, 2] += 0.3
    res = Tracker(hum, TrackerConfig(reseed_blend=15)).simulate(ref, commit=0)
    assert res.resets > 0
    glided = np.flatnonzero(np.abs(res.output - res.qpos).max(axis=1) > 1e-9)
    assert len(glided) > 0                                            # the output did glide
    sim_low = kin(res.qpos, lowest=True)[2]
    out_low = kin(res.output, lowest=True)[2]
    standing_frames = glided[sim_low[glided] < 0.01]
    assert len(standing_frames) > 0
    print(f'glided frames {list(glided)}: output lowest point {1000 * out_low[glided].max():.1f} mm at most, '
          f'the character {1000 * sim_low[glided].max():.1f}')
    np.testing.assert_allclose(out_low[standing_frames], np.maximum(sim_low[standing_frames], 0.0), atol=1e-6)
    assert out_low.min() > -0.01


@pytest.fixture(scope='module')
def walk(mocap_dir):
    """The walk CMU 07_03 retargeted onto its fitted body: (humanoid, retarget, ankle joint indices)."""
    from physguide_physics.skeleton import JOINTS
    canon = to_canonical(read_bvh(mocap_dir / 'cmu_iclone' / 'All_BVH' / 'subjects' / '007' / '007_03.bvh'))
    pos = resample(canon.positions, canon.fps, 30.0)
    hum = build_humanoid(BodyDims.fit(pos, canon.height_m))
    return hum, Retargeter(hum).retarget(pos, 30.0), [JOINTS.index('left_ankle'), JOINTS.index('right_ankle')]


def test_swing_feet_land_where_the_reference_steps(walk):
    """Swing-foot placement (``foot_hz``, off by default): on a walk the simulated stance ankles
    stand closer to the reference's, as often tracked, and feet on the floor get no pull."""
    from dataclasses import replace
    from physguide_physics.tracker import TrackerConfig
    hum, rt, ankles = walk
    figures = {}
    for hz in (0.0, 6.0):
        res = Tracker(hum, replace(TrackerConfig(), foot_hz=hz)).simulate(
            rt.qpos, commit=len(rt.qpos))
        stance = metrics.stance_ankle_error(res.joints[:, ankles, 2], rt.joints[:, ankles, 2],
                                            rt.contacts & res.success[:, None])
        figures[hz] = (stance, res.success.mean())
    (off, ok_off), (on, ok_on) = figures.values()
    assert on < 0.8 * off and ok_on >= ok_off - 0.02, figures
    # both feet on the floor: no pull at all
    tr = Tracker(hum, replace(TrackerConfig(), foot_hz=6.0))
    tr.simulate(np.tile(hum.rest_qpos(), (30, 1)), commit=30)       # stands on both feet
    target = tr.data.site_xpos[[f['site'] for f in tr._feet]] + 0.1
    assert np.all(tr._swing_feet(target, np.zeros((2, 3)), np.empty(tr.nv - 6)) == 0.0)
    # streaming: re-simulating the window from a commit gives the same frames again
    tr = Tracker(hum, replace(TrackerConfig(), foot_hz=6.0))
    tr.simulate(rt.qpos[:40], commit=20)
    a, b = tr.simulate(rt.qpos[20:60], commit=0), tr.simulate(rt.qpos[20:60], commit=0)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    assert a.success.all()


def test_stance_feet_stand_as_the_reference_does(walk):
    """The ankle strategy (``stance_foot``, on by default): on a walk the simulated stance soles
    pitch as the reference's do and the stance ankles stand closer to the reference's height, as
    often tracked; a foot off the floor gets no offset, and re-simulation stays exact."""
    from dataclasses import replace
    from physguide_physics.tracker import TrackerConfig
    hum, rt, ankles = walk
    figures = {}
    for share in (0.0, 1.0):
        tr = Tracker(hum, replace(TrackerConfig(), stance_foot=share))
        res = tr.simulate(rt.qpos, commit=len(rt.qpos))
        stance = rt.contacts & res.success[:, None]
        error = metrics.stance_ankle_error(res.joints[:, ankles, 2], rt.joints[:, ankles, 2], stance)
        # the soles' pitch against the reference's in stance (degrees): the ankle bodies' forward axes
        pitch = []
        bodies = [tr._mj.mj_name2id(tr.model, tr._mj.mjtObj.mjOBJ_BODY, f'{side}_ankle') for side in ('left', 'right')]
        for q_sim, q_ref, feet in zip(res.qpos, rt.qpos, stance):
            for b, on in zip(bodies, feet):
                if on:
                    tilt = []
                    for q in (q_sim, q_ref):
                        tr.ref_data.qpos[:] = q
                        tr._mj.mj_kinematics(tr.ref_model, tr.ref_data)
                        tilt.append(np.degrees(np.arcsin(-tr.ref_data.xmat[b][6])))
                    pitch.append(abs(tilt[0] - tilt[1]))
        figures[share] = (error, float(np.median(pitch)), res.success.mean())
    (off, pitch_off, ok_off), (on, pitch_on, ok_on) = figures.values()
    print({k: tuple(round(float(x), 3) for x in v) for k, v in figures.items()})
    assert on < 0.8 * off and pitch_on < 0.7 * pitch_off and ok_on >= ok_off - 0.01, figures
    # a foot in the air gets no offset: the character held 0.5 m above the floor
    tr = Tracker(hum, replace(TrackerConfig(), stance_foot=1.0))
    tr.seed(rt.qpos[0])
    tr.data.qpos[2] += 0.5
    tr._mj.mj_forward(tr.model, tr.data)
    tr.ref_data.qpos[:] = rt.qpos[0]
    tr._mj.mj_kinematics(tr.ref_model, tr.ref_data)
    assert np.all(tr._stance_feet(tr.ref_data, np.empty(tr.model.nu)) == 0.0)
    # the guards: on the floor, a foot whose reference pitches its sole a little is turned; one
    # whose reference lifts the foot, or tilts its sole past stance_foot_tilt, is left alone
    mj = tr._mj
    pitch = [int(tr.ref_model.jnt_qposadr[mj.mj_name2id(tr.ref_model, mj.mjtObj.mjOBJ_JOINT, f'{side}_ankle_y')])
             for side in ('left', 'right')]

    def offsets(config, turn=0.0, lift=0.0):
        tr = Tracker(hum, config)
        tr.simulate(rt.qpos[:10], commit=10)           # standing on the floor, in contact
        tr.ref_data.qpos[:] = rt.qpos[9]
        tr.ref_data.qpos[pitch] += turn
        tr.ref_data.qpos[2] += lift
        mj.mj_kinematics(tr.ref_model, tr.ref_data)
        return np.abs(tr._stance_feet(tr.ref_data, np.empty(tr.model.nu))).max()
    on = replace(TrackerConfig(), stance_foot=1.0)
    no_height = replace(on, stance_foot_height=9.0)
    assert offsets(no_height, turn=0.1) > 0.05
    assert offsets(on, lift=0.2) == 0.0
    assert offsets(no_height, turn=on.stance_foot_tilt + 0.2) == 0.0
    assert offsets(replace(no_height, stance_foot_tilt=3.2), turn=on.stance_foot_tilt + 0.2) > 0.3
    # streaming: re-simulating the window from a commit gives the same frames again
    tr = Tracker(hum, replace(TrackerConfig(), stance_foot=1.0))
    tr.simulate(rt.qpos[:40], commit=20)
    a, b = tr.simulate(rt.qpos[20:60], commit=0), tr.simulate(rt.qpos[20:60], commit=0)
    np.testing.assert_array_equal(a.qpos, b.qpos)


def test_a_simulation_without_contact_lists_gives_the_same_frames(walk):
    """``simulate(contacts=False)`` (what a guided denoising step asks for) leaves the contact
    lists out and nothing else: the frames, their success and the committed state they move on to
    are those of the same simulation with its lists, with and without a fallback."""
    hum, rt, _ = walk
    floating = rt.qpos[20:60].copy()
    floating[:, 2] += 0.5                       # a reference the character cannot follow
    runs = {}
    for want in (True, False):
        tr = Tracker(hum)
        tr.simulate(rt.qpos[:40], commit=20)
        guided = tr.simulate(rt.qpos[20:60], commit=0, contacts=want)
        fell_back = tr.simulate(floating, commit=10, fallback=rt.qpos[20:60], contacts=want)
        after = tr.simulate(rt.qpos[30:70], commit=0, contacts=want)
        runs[want] = (guided, fell_back, after)
    for with_lists, without in zip(runs[True], runs[False]):
        assert len(with_lists.contacts) == len(with_lists.qpos) and without.contacts == []
        np.testing.assert_array_equal(with_lists.qpos, without.qpos)
        np.testing.assert_array_equal(with_lists.output, without.output)
        np.testing.assert_array_equal(with_lists.success, without.success)
        assert with_lists.fallback == without.fallback
    assert runs[True][1].fallback, 'the floating reference should have failed and the fallback been committed'

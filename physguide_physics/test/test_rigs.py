"""Every rig in the shared motion capture maps onto the canonical skeleton with plausible units."""

import numpy as np
import pytest

from physguide_physics.mocap.asf_amc import read_asf_amc
from physguide_physics.mocap.bvh import read_bvh
from physguide_physics.mocap.clip import MocapClip, MocapError
from physguide_physics.mocap.rigs import resample, to_canonical
from physguide_physics.skeleton import JOINTS


def test_every_shared_clip_maps(mocap_dir):
    rigs = set()
    for path in sorted(mocap_dir.rglob('*.bvh')):
        canon = to_canonical(read_bvh(path))
        rigs.add(canon.rig)
        assert 0.9 <= canon.height_m <= 2.3, (path, canon.height_m)
        pos = canon.positions
        head_above_ankles = pos[:, JOINTS.index('head'), 2] - pos[:, JOINTS.index('left_ankle'), 2]
        assert np.median(head_above_ankles) > 0.5 * canon.height_m, path     # z is up
    asf = next(mocap_dir.rglob('*.asf'))
    amc = next(asf.parent.glob('*.amc'))
    canon = to_canonical(read_asf_amc(asf, amc))
    assert canon.rig == 'cmu_asf' and canon.unit == 'given'
    rigs.add(canon.rig)
    assert rigs == {'iclone_cc', 'cgspeed_daz', 'cgspeed_motionbuilder', 'cmu_hip_knee', 'fair27', 'mixamo',
                    'cmu_asf'}


def test_unknown_rig_lists_what_it_could_not_map():
    names = ['Root', 'ThighL', 'ShinL', 'FootL']
    clip = MocapClip('x', 'x.bvh', names, [-1, 0, 1, 2], np.zeros((2, 4, 3)), 30.0, np.zeros((4, 3)))
    with pytest.raises(MocapError) as err:
        to_canonical(clip)
    text = str(err.value)
    assert 'no known rig matches' in text and 'pelvis (needs' in text and 'ThighL' in text


def test_resample_keeps_duration_and_interpolates():
    x = np.arange(121, dtype=float)[:, None] * np.ones((1, 3))    # 1 s at 120 fps
    y = resample(x, 120.0, 30.0)
    assert y.shape == (31, 3)
    np.testing.assert_allclose(y[:, 0], np.arange(31) * 4.0)


def test_unit_and_up_can_be_given(mocap_dir):
    clip = read_bvh(mocap_dir / 'TMoCo_InverseKinematics' / 'bvh' / '02_01.bvh')
    inferred = to_canonical(clip)
    given = to_canonical(clip, unit=inferred.meters_per_unit * 2, up='+y')
    assert given.unit == 'given' and given.up_axis == '+y' == inferred.up_axis
    np.testing.assert_allclose(given.positions, 2 * inferred.positions)
    sideways = to_canonical(clip, up='+x')
    assert sideways.up_axis == '+x'
    with pytest.raises(MocapError, match='up axis'):
        to_canonical(clip, up='up')

"""BVH and ASF/AMC readers: forward kinematics against hand-computed chains, and clear errors."""

import numpy as np
import pytest

from physguide_physics.mocap.asf_amc import INCH, read_asf_amc
from physguide_physics.mocap.bvh import read_bvh
from physguide_physics.mocap.clip import MocapError

BVH = """HIERARCHY
ROOT hip
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT knee
  {
    OFFSET 0 -10 0
    CHANNELS 3 Xrotation Zrotation Yrotation
    JOINT ankle
    {
      OFFSET 0 -8 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      End Site
      {
        OFFSET 0 0 3
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.01
0 100 0 0 0 0 0 0 0 0 0 0
5 100 0 90 0 0 0 0 0 0 0 0
0 100 0 0 0 0 90 0 0 0 0 0
"""


def test_bvh_forward_kinematics_by_hand(tmp_path):
    f = tmp_path / 'chain.bvh'
    f.write_text(BVH)
    clip = read_bvh(f)
    assert clip.joint_names == ['hip', 'knee', 'ankle', 'ankle_end']
    assert clip.parents == [-1, 0, 1, 2]
    assert clip.fps == pytest.approx(100.0)
    p = clip.positions
    # frame 0: straight chain down the y axis, end site forward along z
    np.testing.assert_allclose(p[0], [[0, 100, 0], [0, 90, 0], [0, 82, 0], [0, 82, 3]], atol=1e-9)
    # frame 1: root moved 5 in x and turned 90 degrees about z: -y becomes +x
    np.testing.assert_allclose(p[1], [[5, 100, 0], [15, 100, 0], [23, 100, 0], [23, 100, 3]], atol=1e-9)
    # frame 2: knee turned 90 degrees about x (its first channel): the shank's -y becomes -z
    # and the end site's +z offset turns into -y: Rx(90) (0, 0, 3) = (0, -3, 0)
    np.testing.assert_allclose(p[2], [[0, 100, 0], [0, 90, 0], [0, 90, -8], [0, 87, -8]], atol=1e-9)
    np.testing.assert_allclose(clip.rest_positions, p[0] - [0, 100, 0], atol=1e-9)   # root at its OFFSET


ASF = """:version 1.10
:name test
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name femur
     direction 0 -1 0
     length 10
     axis 0 0 0 XYZ
    dof rx ry rz
  end
  begin
     id 2
     name tibia
     direction 0 -1 0
     length 8
     axis 0 0 90 XYZ
    dof rx
  end
:hierarchy
  begin
    root femur
    femur tibia
  end
"""

AMC = """:FULLY-SPECIFIED
:DEGREES
1
root 0 20 0 0 0 0
femur 0 0 0
tibia 0
2
root 1 20 0 0 0 90
femur 0 0 0
tibia 0
3
root 0 20 0 0 0 0
femur 0 0 0
tibia 90
"""


def test_asf_amc_forward_kinematics_by_hand(tmp_path):
    (tmp_path / 'a.asf').write_text(ASF)
    (tmp_path / 'a.amc').write_text(AMC)
    clip = read_asf_amc(tmp_path / 'a.asf', tmp_path / 'a.amc', fps=120)
    assert clip.joint_names == ['root', 'femur', 'tibia']
    assert clip.meters_per_unit == pytest.approx(INCH / 0.45)
    p = clip.positions
    np.testing.assert_allclose(p[0], [[0, 20, 0], [0, 10, 0], [0, 2, 0]], atol=1e-9)
    # root turned 90 degrees about z: the leg's -y points to +x
    np.testing.assert_allclose(p[1], [[1, 20, 0], [11, 20, 0], [19, 20, 0]], atol=1e-9)
    # tibia rx = 90 about its own axis frame (C = 90 deg about z turns its x into world y):
    # the rotation is about world y, which leaves the tibia's -y direction unchanged
    np.testing.assert_allclose(p[2], [[0, 20, 0], [0, 10, 0], [0, 2, 0]], atol=1e-9)


def test_asf_local_axis_turns_the_dof(tmp_path):
    asf = ASF.replace('axis 0 0 90 XYZ', 'axis 0 0 0 XYZ')
    (tmp_path / 'b.asf').write_text(asf)
    (tmp_path / 'b.amc').write_text(AMC)
    p = read_asf_amc(tmp_path / 'b.asf', tmp_path / 'b.amc').positions
    # without the axis rotation, rx = 90 turns the tibia's -y into -z
    np.testing.assert_allclose(p[2, 2], [0, 10, -8], atol=1e-9)


@pytest.mark.parametrize('mutate,needle', [
    (lambda t: t[: t.index('MOTION')], 'no MOTION section'),
    (lambda t: t.rsplit('\n', 2)[0] + '\n', 'declares 3 frames but has 2'),
    (lambda t: t.replace('0 100 0 0 0 0 90 0 0 0 0 0', '0 100 0 0 0 0 90 0 0 0 0'), 'frame 2: 11 values'),
    (lambda t: t.replace('5 100 0 90', '5 nan 0 90'), 'NaN or infinite'),
    (lambda t: t.replace('CHANNELS 3 Xrotation Zrotation Yrotation', 'CHANNELS 3 Xrotation Wobble Yrotation'),
     'CHANNELS 3 followed by'),
])
def test_bvh_errors_are_clear(tmp_path, mutate, needle):
    f = tmp_path / 'bad.bvh'
    f.write_text(mutate(BVH))
    with pytest.raises(MocapError, match=needle):
        read_bvh(f)


def test_amc_errors_are_clear(tmp_path):
    (tmp_path / 'a.asf').write_text(ASF)
    (tmp_path / 'a.amc').write_text(AMC.replace('femur 0 0 0\ntibia 90', 'femur 0 0\ntibia 90'))
    with pytest.raises(MocapError, match='femur has 2 values'):
        read_asf_amc(tmp_path / 'a.asf', tmp_path / 'a.amc')
    (tmp_path / 'b.amc').write_text(AMC.replace('tibia 90', 'tibia nan'))
    with pytest.raises(MocapError, match='NaN'):
        read_asf_amc(tmp_path / 'a.asf', tmp_path / 'b.amc')
    (tmp_path / 'c.amc').write_text(AMC.replace('tibia 90', 'radius 90'))
    with pytest.raises(MocapError, match="bone 'radius' is not in the skeleton"):
        read_asf_amc(tmp_path / 'a.asf', tmp_path / 'c.amc')

"""`physguide data build | synth | show` on real motion capture, end to end."""

import json
import shutil

import numpy as np
import pytest

from helpers import physguide

from physguide_bringup.bagio import bag_info, read_messages

from physguide_physics.datadir import default_mocap_dir

MOCAP = default_mocap_dir()
pytestmark = pytest.mark.skipif(MOCAP is None, reason='no motion capture data found (set PHYSGUIDE_DATA)')
WALK = 'TMoCo_InverseKinematics__bvh__02_01'


@pytest.fixture(scope='module')
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp('data')
    res = physguide('data', 'build', '--mocap', str(MOCAP), '--out', str(out), '--json', str(out / 'r.json'),
                    '--only', WALK, 'eric-heiden', '--no-progress', timeout=600)
    assert res.returncode == 0, res.stderr
    return out, res


def test_build_writes_clips_bodies_and_report(built):
    out, res = built
    report = json.loads((out / 'r.json').read_text())
    clips = {c['clip']: c for c in report['clips']}
    assert set(clips) == {WALK, 'eric-heiden_mocap-roboschool-demo__examples__02_01'}
    for c in clips.values():
        assert c['error_mean_mm'] < 20 and c['frames'] > 50 and c['split'] == 'train'
    assert clips[WALK]['rig'] == 'cgspeed_motionbuilder'
    assert clips['eric-heiden_mocap-roboschool-demo__examples__02_01']['rig'] == 'cmu_asf'
    assert WALK in res.stdout and 'mean retargeting error' in res.stdout
    z = np.load(out / 'clips' / f'{WALK}.npz')
    n = int(clips[WALK]['frames'])
    assert z['qpos'].shape[0] == n and z['joints'].shape == (n, 24, 3) and z['rotations_6d'].shape == (n, 24, 6)
    assert z['root'].shape == (n, 7) and z['contacts'].shape == (n, 2) and float(z['fps']) == 30.0
    assert str(z['subject']) == 'cmu2'
    body = out / 'bodies' / f'{z["body"]}.xml'
    assert body.is_file() and body.with_suffix('.urdf').is_file()


def test_second_build_uses_the_cache(built):
    out, _ = built
    npz = out / 'clips' / f'{WALK}.npz'
    before = npz.stat().st_mtime_ns
    res = physguide('data', 'build', '--mocap', str(MOCAP), '--out', str(out), '--only', WALK, '--no-progress',
                    timeout=600)
    assert res.returncode == 0, res.stderr
    assert npz.stat().st_mtime_ns == before            # not retargeted again


def test_any_user_directory_and_clear_failures(tmp_path):
    user = tmp_path / 'my captures' / 'session A'
    user.mkdir(parents=True)
    shutil.copy(MOCAP / 'TMoCo_InverseKinematics' / 'bvh' / '02_01.bvh', user / 'walk take 3.bvh')
    (user / 'broken.bvh').write_text('HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n')
    res = physguide('data', 'build', '--mocap', str(tmp_path / 'my captures'), '--out', str(tmp_path / 'out'),
                    '--no-progress', timeout=600)
    assert res.returncode == 0, res.stderr
    index = json.loads((tmp_path / 'out' / 'index.json').read_text())
    assert [c['subject'] for c in index['clips']] == ['session A']
    assert index['failed'][0]['clip'].endswith('broken') and 'MOTION' in index['failed'][0]['error']
    assert 'FAILED' in res.stdout
    empty = tmp_path / 'empty'
    empty.mkdir()
    res = physguide('data', 'build', '--mocap', str(empty), '--out', str(tmp_path / 'o2'), '--no-progress')
    assert res.returncode == 1 and 'no .bvh, .amc or .fbx files' in res.stderr


def test_a_folder_where_every_file_fails_says_why(tmp_path):
    bad = tmp_path / 'bad'
    bad.mkdir()
    (bad / 'charleston1.amc').write_text(':FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 0 0 0 0\n')
    (bad / 'empty.bvh').write_text('HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n'
                                   ' End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n')
    res = physguide('data', 'build', '--mocap', str(bad), '--out', str(tmp_path / 'out'), '--no-progress')
    assert res.returncode == 1, res.stdout
    assert 'data set:' not in res.stdout and 'nothing built' in res.stderr
    assert 'charleston1.amc: no skeleton found' in res.stderr and 'charleston.asf' in res.stderr
    assert 'no frames' in res.stderr and 'RuntimeWarning' not in res.stderr
    assert 'built 0, failed 2' in res.stdout
    ev = physguide('eval', '--mocap', str(bad), '--work', str(tmp_path / 'work'), '--no-progress')
    assert ev.returncode == 1 and 'no skeleton found' in ev.stderr and 'all 2 files failed' in ev.stderr


def test_synth_bag_has_observations_and_ground_truth(built, tmp_path):
    out, _ = built
    res = physguide('data', 'synth', '--clip', WALK, '--data', str(out), '--out', str(tmp_path / 'bag'),
                    '--seed', '3')
    assert res.returncode == 0, res.stderr
    frames = json.loads((out / 'r.json').read_text())['clips']
    n = next(c['frames'] for c in frames if c['clip'] == WALK)
    counts = {t.name: t.count for t in bag_info(tmp_path / 'bag').topics}
    assert counts == {'/keypoints': n, '/camera_info': n, '/ground_truth/motion': n,
                      '/ground_truth/joint_states': n, '/ground_truth/camera_pose': n}
    from rclpy.serialization import deserialize_message
    from physguide_msgs.msg import HumanMotion, Keypoints2D
    from sensor_msgs.msg import JointState
    kps = [deserialize_message(m.data, Keypoints2D) for m in read_messages(tmp_path / 'bag', ['/keypoints'])]
    seen = [k for k in kps if len(k.x) == 17]
    assert len(seen) > 0.9 * n and all(k.layout == 'coco17' for k in kps)
    xs = np.array([k.x for k in seen])
    assert np.all(np.isfinite(xs)) and 0 < np.median(xs) < 640
    motion = deserialize_message(next(read_messages(tmp_path / 'bag', ['/ground_truth/motion'])).data, HumanMotion)
    assert len(motion.joint_names) == 24 and len(motion.positions) == 24 and len(motion.rotations_6d) == 144
    js = deserialize_message(next(read_messages(tmp_path / 'bag', ['/ground_truth/joint_states'])).data, JointState)
    assert js.name[0] == 'left_hip_x' and len(js.name) == len(js.position)
    again = physguide('data', 'synth', '--clip', WALK, '--data', str(out), '--out', str(tmp_path / 'bag2'),
                      '--seed', '3')
    assert again.returncode == 0
    kps2 = [deserialize_message(m.data, Keypoints2D) for m in read_messages(tmp_path / 'bag2', ['/keypoints'])]
    assert [list(k.x) for k in kps2] == [list(k.x) for k in kps]      # seeded


def test_show_writes_pictures(built, tmp_path):
    out, _ = built
    res = physguide('data', 'show', WALK, '--data', str(out), '--out', str(tmp_path / 'walk'))
    assert res.returncode == 0, res.stderr
    import cv2
    strip = cv2.imread(str(tmp_path / 'walk.png'))
    assert strip.shape == (6 * 320, 640, 3) and strip.std() > 5
    assert (tmp_path / 'walk_feet.png').stat().st_size > 10_000
    assert str(tmp_path / 'walk.png') in res.stdout
    bad = physguide('data', 'show', 'no_such_clip', '--data', str(out))
    assert bad.returncode == 1 and 'no clip matching' in bad.stderr

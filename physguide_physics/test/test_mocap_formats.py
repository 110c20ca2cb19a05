"""Motion capture in every form: compressed files, formats told by content, FBX (ASCII and binary),
ASF skeletons found on real folder layouts, and batches where bad files are skipped."""

import gzip
import lzma
import shutil

import numpy as np
import pytest

from fbx_fixture import scene, to_ascii, to_binary
from test_mocap_readers import AMC, ASF, BVH

from physguide_physics.dataset import build, discover, find_skeleton
from physguide_physics.mocap.asf_amc import read_asf_amc
from physguide_physics.mocap.bvh import read_bvh
from physguide_physics.mocap.clip import MocapError
from physguide_physics.mocap.fbx import read_fbx
from physguide_physics.mocap.files import detect_format, logical_stem, read_text, sniff


def _xz(path, data: bytes):
    path.write_bytes(lzma.compress(data))
    return path


def _gz(path, data: bytes):
    path.write_bytes(gzip.compress(data))
    return path


def test_compressed_files_read_like_plain_ones(tmp_path):
    plain = tmp_path / 'chain.bvh'
    plain.write_text(BVH)
    ref = read_bvh(plain)
    for name, write in (('chain.bvh.xz', _xz), ('chain.bvh.gz', _gz)):
        clip = read_bvh(write(tmp_path / name, BVH.encode()))
        np.testing.assert_array_equal(clip.positions, ref.positions)
        assert clip.name == 'chain' and clip.fps == ref.fps
    # the suffix lies: gzip data called .xz, and a BVH called .amc; the content decides
    liar = _gz(tmp_path / 'take.amc.xz', BVH.encode())
    assert sniff(liar) == 'bvh' and read_text(liar) == BVH
    assert logical_stem(tmp_path / '16_04 - jump.amc.xz') == '16_04 - jump'
    bad = tmp_path / 'broken.bvh.xz'
    bad.write_bytes(lzma.compress(BVH.encode())[:40])
    with pytest.raises(MocapError, match='corrupt xz'):
        read_bvh(bad)


def test_formats_are_told_by_content():
    assert detect_format(BVH.encode()) == 'bvh'
    assert detect_format(ASF.encode()) == 'asf'
    assert detect_format(AMC.encode()) == 'amc'
    assert detect_format(b'; FBX 6.1.0 project file\nFBXHeaderExtension:  {\n') == 'fbx'
    assert detect_format(b'Kaydara FBX Binary  \x00\x1a\x00') == 'fbx'
    assert detect_format(b'time,x,y,z\n0,1,2,3\n') is None


CHAIN = [('hip', -1, (0.0, 0.0, 0.0)), ('knee', 0, (0.0, -10.0, 0.0)), ('ankle', 1, (0.0, -8.0, 0.0))]


def _chain_scene(frames=5, fps=25.0):
    rot = np.zeros((3, frames, 3))
    rot[1, :, 0] = np.linspace(0.0, 90.0, frames)        # the knee turns about x
    root = np.stack([np.linspace(0.0, 4.0, frames), np.full(frames, 100.0), np.zeros(frames)], 1)
    return scene(CHAIN, fps, rot, root)


@pytest.mark.parametrize('kind', ['ascii', 'binary', 'ascii.xz'])
def test_fbx_forward_kinematics_by_hand(tmp_path, kind):
    tree = _chain_scene()
    data = to_binary(tree) if kind == 'binary' else to_ascii(tree).encode()
    path = tmp_path / 'chain.fbx'
    if kind.endswith('.xz'):
        path = _xz(tmp_path / 'chain.fbx.xz', data)
    else:
        path.write_bytes(data)
    assert sniff(path) == 'fbx'
    clip = read_fbx(path)
    assert clip.joint_names == ['hip', 'knee', 'ankle'] and clip.parents == [-1, 0, 1]
    assert clip.fps == pytest.approx(25.0) and clip.frames == 5 and clip.name == 'chain'
    p = clip.positions
    np.testing.assert_allclose(p[0], [[0, 100, 0], [0, 90, 0], [0, 82, 0]], atol=1e-4)
    # last frame: root moved 4 in x, the knee turned 90 degrees about x: Rx(90) (0, -8, 0) = (0, 0, -8)
    np.testing.assert_allclose(p[-1], [[4, 100, 0], [4, 90, 0], [4, 90, -8]], atol=1e-4)
    # half way: 45 degrees
    s = 8 * np.sqrt(0.5)
    np.testing.assert_allclose(p[2, 2], [2, 90 - s, -s], atol=1e-3)


def test_fbx_take_length_and_rate_come_from_the_file(tmp_path):
    path = tmp_path / 'long.fbx'
    path.write_text(to_ascii(_chain_scene(frames=49, fps=24.0)))
    clip = read_fbx(path)
    assert clip.frames == 49 and clip.fps == pytest.approx(24.0)


def test_fbx_errors_are_clear(tmp_path):
    junk = tmp_path / 'junk.fbx'
    junk.write_bytes(b'Kaydara FBX Binary  \x00\x1a\x00' + b'\x07' * 40)
    with pytest.raises(MocapError, match='junk.fbx'):
        read_fbx(junk)
    tree = _chain_scene()
    still = [n for n in tree if n[0] != 'Objects'] + [('Objects', [], [o for o in tree[2][2]
                                                                     if not o[0].startswith('Animation')])]
    path = tmp_path / 'still.fbx'
    path.write_text(to_ascii(still))
    with pytest.raises(MocapError, match='no animation take'):
        read_fbx(path)


def _asf_folder(tmp_path):
    """The layouts of real CMU data: skeletons named after the subject, in sibling folders."""
    root = tmp_path / 'mocap'
    (root / 'Rotations' / 'asf').mkdir(parents=True)
    (root / 'Rotations' / 'Testing').mkdir()
    (root / 'dance').mkdir()
    (root / 'other' / '35').mkdir(parents=True)
    (root / 'Rotations' / 'asf' / '16.asf').write_text(ASF)
    (root / 'Rotations' / 'asf' / '14.asf').write_text(ASF)
    _xz(root / 'Rotations' / 'Testing' / '16_04 - jump.amc.xz', AMC.encode())
    (root / 'Rotations' / 'Testing' / '35_18 - run.amc').write_text(AMC)
    (root / 'other' / '35' / '35.asf').write_text(ASF)
    for name in ('charleston.asf', 'lindy.asf'):
        (root / 'dance' / name).write_text(ASF)
    for name in ('charleston1.amc', 'charleston2.amc'):
        (root / 'dance' / name).write_text(AMC)
    (root / 'dance' / 'orphan.amc').write_text(AMC)
    (root / 'dance' / 'hinted.amc').write_text('#!OML:ASF ../other/35/35.asf\n' + AMC)
    return root


def test_asf_matching_on_real_layouts(tmp_path):
    root = _asf_folder(tmp_path)
    sources, failed = discover(root)
    skel = {s.path.name: s.skeleton.relative_to(root).as_posix() for s in sources}
    assert skel['16_04 - jump.amc.xz'] == 'Rotations/asf/16.asf'        # CMU numbering, sibling folder
    assert skel['35_18 - run.amc'] == 'other/35/35.asf'                 # further up the tree
    assert skel['charleston1.amc'] == skel['charleston2.amc'] == 'dance/charleston.asf'
    assert skel['hinted.amc'] == 'other/35/35.asf'                      # the header's hint
    assert [f['path'] for f in failed] == [str(root / 'dance' / 'orphan.amc')]
    assert 'orphan.asf' in failed[0]['error'] and 'no skeleton found' in failed[0]['error']
    assert {s.subject for s in sources if s.path.name.startswith('16_')} == {'cmu16'}
    clip = read_asf_amc(root / skel['16_04 - jump.amc.xz'], root / 'Rotations/Testing/16_04 - jump.amc.xz')
    assert clip.frames == 3 and clip.name == '16_04 - jump'


def test_a_single_skeleton_beside_the_motion_is_used(tmp_path):
    (tmp_path / '12.asf').write_text(ASF)
    amc = tmp_path / '02_01.amc'
    amc.write_text(AMC)
    assert find_skeleton(amc, tmp_path, {tmp_path: [tmp_path / '12.asf']}) == tmp_path / '12.asf'


# --- a batch with bad files among good ones ---------------------------------------------------

def _walk_bvh(mocap_dir):
    if mocap_dir is None:
        pytest.skip('no motion capture data found (set PHYSGUIDE_DATA)')
    return (mocap_dir / 'TMoCo_InverseKinematics' / 'bvh' / '02_01.bvh').read_bytes()


def test_bad_files_are_skipped_with_their_reason(tmp_path, mocap_dir):
    walk = _walk_bvh(mocap_dir)
    user = tmp_path / 'captures'
    user.mkdir()
    frames = walk.split(b'Frames:')[0]
    cut = frames + b'Frames: 60\nFrame Time: 0.008333\n' + b'\n'.join(walk.split(b'\n')[-61:-1]) + b'\n'
    _xz(user / '02_01 walk.bvh.xz', cut)
    (user / 'empty.bvh').write_bytes(frames + b'Frames: 0\nFrame Time: 0.008333\n')
    first = walk.split(b'Frame Time:')[1].split(b'\n')[1].split()
    nan_row = b' '.join(first[:3] + [b'nan'] * 3 + first[6:])         # the root's rotation is NaN
    (user / 'nan.bvh').write_bytes(frames + b'Frames: 2\nFrame Time: 0.008333\n' + nan_row + b'\n'
                                   + b' '.join(first) + b'\n')
    (user / 'orphan.amc').write_text(AMC)
    (user / 'notes.bvh').write_text('these are my notes')
    lines = []
    report = build(user, tmp_path / 'out', progress=False, workers=2, log=lines.append)
    assert [c['clip'] for c in report['clips']] == ['02_01_walk']
    reasons = {f['path'].rsplit('/', 1)[-1]: f['error'] for f in report['failed']}
    assert set(reasons) == {'empty.bvh', 'nan.bvh', 'orphan.amc', 'notes.bvh'}
    assert 'no frames' in reasons['empty.bvh'] and 'NaN' in reasons['nan.bvh']
    assert 'no skeleton found' in reasons['orphan.amc'] and 'not a BVH' in reasons['notes.bvh']
    assert not any('length unit' in r for r in reasons.values())
    assert len(lines) == 4 and all(line.startswith('skipped ') for line in lines)
    assert report['built'] == 1 and report['n_failed'] == 4
    assert report['frames']['train'] == report['clips'][0]['frames'] > 0 and report['clips'][0]['format'] == 'bvh'
    # a clip the humanoid follows worse than the limit is skipped with its error (the cache is reused)
    limit = report['clips'][0]['error_mean_mm'] / 2
    strict = build(user, tmp_path / 'out', progress=False, workers=1, max_error_mm=limit)
    assert strict['built'] == 0 and strict['n_failed'] == 5
    reason = {f['path'].rsplit('/', 1)[-1]: f['error'] for f in strict['failed']}['02_01 walk.bvh.xz']
    assert 'retargeting error' in reason and f'more than {limit:g} mm' in reason


def test_a_crashing_worker_skips_only_its_file(tmp_path):
    from physguide_physics import dataset

    class Bar:
        def update(self, n):
            pass
    results = dict(dataset._parallel(_crash_on_two, [(1,), (2,), (3,)], 2, Bar()))
    assert results == {0: 1, 1: None, 2: 3}


def _crash_on_two(x):
    if x == 2:
        import os
        os._exit(1)          # a worker dying in native code
    return x


def test_copied_real_layout_builds(tmp_path, mocap_dir):
    """The sxaxmz layout of the shared data: 16_04 - jump.amc.xz with Rotations/asf/16.asf."""
    if mocap_dir is None or not (mocap_dir / 'cmu_more' / 'cmu_amc_sxaxmz').is_dir():
        pytest.skip('no cmu_more data')
    src = mocap_dir / 'cmu_more' / 'cmu_amc_sxaxmz' / 'Rotations'
    dst = tmp_path / 'Rotations'
    (dst / 'Testing').mkdir(parents=True)
    shutil.copytree(src / 'asf', dst / 'asf')
    shutil.copy(src / 'Testing' / '16_04 - jump.amc.xz', dst / 'Testing')
    report = build(tmp_path, tmp_path / 'out', progress=False, workers=1)
    assert report['n_failed'] == 0 and report['built'] == 1
    clip = report['clips'][0]
    assert clip['rig'] == 'cmu_asf' and clip['subject'] == 'cmu16' and clip['error_mean_mm'] < 20


def test_a_manifest_names_the_subject_of_renamed_files(tmp_path):
    """cmu_more's acRNN files are called salsa/01.bvh; its MANIFEST.tsv says they are CMU 60_01."""
    (tmp_path / 'set' / 'salsa').mkdir(parents=True)
    _xz(tmp_path / 'set' / 'salsa' / '01.bvh.xz', BVH.encode())
    (tmp_path / 'set' / 'salsa' / '02.bvh').write_text(BVH)
    (tmp_path / 'set' / 'MANIFEST.tsv').write_text('staged_path\tformat\tcmu_trial\n'
                                                  'salsa/01.bvh.xz\tbvh\t60_01\n')
    sources, _ = discover(tmp_path)
    subjects = {s.path.name: s.subject for s in sources}
    assert subjects == {'01.bvh.xz': 'cmu60', '02.bvh': 'set/salsa'}
    from physguide_physics.dataset import split_of
    assert split_of('cmu60') == 'unseen' and split_of('cmu7') == 'test' and split_of('cmu1') == 'val'

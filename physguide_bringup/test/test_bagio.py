import json
from pathlib import Path

import numpy as np
import pytest

from physguide_bringup.bagio import BagError, BagWriter, bag_info, read_messages, typestore
from physguide_bringup.sample import FAULTS, write_sample_bag

MSGS = Path(__file__).resolve().parents[2] / 'physguide_msgs' / 'msg'


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sample_bag_round_trips_through_rosbags(tmp_path, storage):
    summary = write_sample_bag(tmp_path / 'bag', frames=45, storage=storage)
    info = bag_info(tmp_path / 'bag')
    assert info.storage == storage
    counts = {t.name: t.count for t in info.topics}
    assert counts == {'/keypoints': 45, '/camera_info': 2}
    store = typestore()
    msgs = [store.deserialize_cdr(m.data, m.msgtype) for m in read_messages(tmp_path / 'bag', ['/keypoints'])]
    assert len(msgs) == 45
    assert [i for i, m in enumerate(msgs) if m.person_id == -1] == [20, 21]
    assert summary['faults'] == {i: f for i, f in FAULTS.items() if i < 45}
    assert np.isnan(msgs[40].x).sum() == 7 and np.isnan(msgs[39].x).sum() == 0
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))


def test_start_offset_skips_the_beginning(tmp_path):
    write_sample_bag(tmp_path / 'bag', frames=60)
    n_all = sum(1 for _ in read_messages(tmp_path / 'bag', ['/keypoints']))
    n_late = sum(1 for _ in read_messages(tmp_path / 'bag', ['/keypoints'], start_offset_s=1.0))
    assert n_all == 60 and n_late == 30


def test_type_hashes_match_rosidl():
    """rosbags' RIHS01 hashes of our messages equal the ones rosidl generated at build time."""
    store = typestore()
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory('physguide_msgs')) / 'msg'
    except Exception:  # noqa: BLE001
        share = Path(__file__).resolve().parents[2] / '.venv' / 'share' / 'physguide_msgs' / 'msg'
    assert share.is_dir(), f'physguide_msgs is not installed ({share})'
    for name in ('Keypoints2D', 'HumanMotion', 'Contact', 'ContactArray', 'TrackingStatus'):
        generated = json.loads((share / f'{name}.json').read_text())
        want = {h['type_name']: h['hash_string'] for h in generated['type_hashes']}
        tname = f'physguide_msgs/msg/{name}'
        assert store.hash_rihs01(tname) == want[tname], name


def test_errors_are_bag_errors(tmp_path):
    with pytest.raises(BagError, match='no such bag'):
        bag_info(tmp_path / 'none')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='metadata.yaml is missing'):
        bag_info(tmp_path / 'empty')
    write_sample_bag(tmp_path / 'ok', frames=10)
    with pytest.raises(BagError, match='already exists'):
        BagWriter(tmp_path / 'ok')
    with pytest.raises(BagError, match='topics not in the bag'):
        list(read_messages(tmp_path / 'ok', ['/nope']))
    w = BagWriter(tmp_path / 'new')
    with pytest.raises(BagError, match='unknown to the bag typestore'):
        w.add_topic('/x', 'nope_msgs/msg/Nothing')
    w.close()


def test_truncated_mcap_is_reported(tmp_path):
    write_sample_bag(tmp_path / 'bag', frames=100)
    mcap = next((tmp_path / 'bag').glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match='bag'):
        bag_info(tmp_path / 'bag')


def test_summary_from_index_matches_full_read(tmp_path):
    from physguide_bringup.bagio import bag_summary
    write_sample_bag(tmp_path / 'bag', frames=50)
    quick, full = bag_summary(tmp_path / 'bag'), bag_info(tmp_path / 'bag')
    assert quick.topics == full.topics
    assert (quick.message_count, quick.start_ns, quick.end_ns) == (full.message_count, full.start_ns, full.end_ns)

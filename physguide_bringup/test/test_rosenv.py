import xml.etree.ElementTree as ET

from physguide_bringup import rosenv


def test_defaults_fill_only_unset_variables():
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    applied = rosenv.apply_network_defaults(env)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'      # the user's choice is kept
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in applied
    assert env['FASTDDS_DEFAULT_PROFILES_FILE'] == rosenv.fastdds_profile()
    assert env['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp'
    env2 = {}
    rosenv.apply_network_defaults(env2)
    assert env2['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_profile_is_loopback_and_shared_memory_only():
    ns = {'d': 'http://www.eprosima.com'}
    root = ET.parse(rosenv.fastdds_profile()).getroot()
    kinds = [t.find('d:type', ns).text for t in root.iterfind('.//d:transport_descriptor', ns)]
    assert sorted(kinds) == ['SHM', 'UDPv4']
    addresses = [a.text for a in root.iterfind('.//d:address', ns)]
    assert addresses == ['127.0.0.1']
    assert root.find('.//d:useBuiltinTransports', ns).text == 'false'
    seg = root.find('.//d:segment_size', ns)
    assert int(seg.text) >= 16 * 1024 * 1024


def test_private_domain_ids_are_in_the_safe_range():
    ids = {rosenv.private_domain_id(seed) for seed in range(200)}
    assert min(ids) >= 1 and max(ids) <= 100 and len(ids) > 50

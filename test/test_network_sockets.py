"""Loopback, proven: every socket of every node process of a running graph is bound to the
loopback interface, except the two send-only UDP sockets per process that the README's
Networking section explains (rmw_fastrtps adds a UDPv4 transport in LOCALHOST mode; Fast DDS
opens them on an ephemeral port, bound to 0.0.0.0 and to each other interface, and never reads
them). Sockets are read from /proc (no tools needed)."""

import ipaddress
import os
import re
from pathlib import Path

from helpers import CONFIG, ROOT, feed_and_count, publish_keypoints, start_physguide, stop, wait_for_nodes

LOOPBACK = (ipaddress.ip_network('127.0.0.0/8'), ipaddress.ip_network('::1/128'))
EPHEMERAL = tuple(int(x) for x in Path('/proc/sys/net/ipv4/ip_local_port_range').read_text().split())


def _table(kind: str) -> dict[int, tuple[str, str, int, str]]:
    """socket inode -> (protocol, address, port, state) from /proc/net/<kind>."""
    out = {}
    path = Path('/proc/net') / kind
    if not path.exists():
        return out
    for line in path.read_text().splitlines()[1:]:
        f = line.split()
        addr, port = f[1].split(':')
        raw = bytes.fromhex(addr)
        if len(raw) == 4:
            ip = str(ipaddress.IPv4Address(raw[::-1]))
        else:
            ip = str(ipaddress.IPv6Address(b''.join(raw[i:i + 4][::-1] for i in range(0, 16, 4))))
        out[int(f[9])] = (kind, ip, int(port, 16), f[3])
    return out


def sockets_of(pid: int) -> list[tuple[str, str, int, str]]:
    tables = {}
    for kind in ('udp', 'udp6', 'tcp', 'tcp6'):
        tables.update(_table(kind))
    out = []
    try:
        fds = list(Path(f'/proc/{pid}/fd').iterdir())
    except FileNotFoundError:       # a short-lived helper process that has ended: it binds nothing
        return out
    for fd in fds:
        try:
            m = re.match(r'socket:\[(\d+)\]', os.readlink(fd))
        except OSError:
            continue
        if m and int(m.group(1)) in tables:
            out.append(tables[int(m.group(1))])
    return out


def _children(pid: int) -> list[int]:
    kids = []
    try:
        tasks = list(Path(f'/proc/{pid}/task').iterdir())
    except FileNotFoundError:       # ended meanwhile
        return kids
    for task in tasks:
        try:
            text = (task / 'children').read_text().split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        kids += [int(k) for k in text]
    return kids + [g for k in kids for g in _children(k)]


def explained(sock) -> bool:
    """The send-only sockets the README explains: UDP, ephemeral port, 0.0.0.0 or an interface."""
    kind, ip, port, _ = sock
    return kind == 'udp' and EPHEMERAL[0] <= port <= EPHEMERAL[1] and not ipaddress.ip_address(ip).is_loopback


def test_every_node_process_binds_only_loopback_but_the_explained_send_sockets():
    readme = (ROOT / 'README.md').read_text()
    networking = readme[readme.index('## Networking'):]
    assert 'send-only' in networking and '0.0.0.0' in networking      # the exception is explained there
    proc = start_physguide('run', '-c', str(CONFIG / 'graph.yaml'), '--processes')
    try:
        wait_for_nodes('keypoints_check', 'motion_estimator', 'physics_tracker')
        publish_keypoints(5)
        pids = _children(proc.pid)
        assert len(pids) >= 3, pids
        report = {pid: sockets_of(pid) for pid in pids}
    finally:
        code, _, err = stop(proc)
    assert code == 0, err[-2000:]
    assert any(report.values()), 'no sockets seen: the node processes were not found'
    for pid, socks in report.items():
        for s in socks:
            loop = any(ipaddress.ip_address(s[1]) in net for net in LOOPBACK)
            assert loop or explained(s), f'process {pid} binds {s}, outside loopback and not explained'
        extra = [s for s in socks if explained(s)]
        assert len(extra) <= 2, f'process {pid}: more than the two explained send sockets: {extra}'
        assert not any(s[0].startswith('tcp') and not any(ipaddress.ip_address(s[1]) in n for n in LOOPBACK)
                       for s in socks), f'process {pid} listens on TCP outside loopback'


def test_the_strict_profile_binds_nothing_outside_loopback_and_still_carries_data(monkeypatch):
    from physguide_bringup.demo import SAMPLE
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', str(CONFIG / 'fastdds_localhost_strict.xml'))
    proc = start_physguide('run', '-c', str(CONFIG / 'graph.yaml'), '--processes')
    try:
        wait_for_nodes('keypoints_check', 'motion_estimator', 'physics_tracker')
        report = {pid: sockets_of(pid) for pid in _children(proc.pid)}
        got = feed_and_count(SAMPLE, {'/keypoints': 'keypoints', '/camera_info': 'camera_info'},
                             {'keypoints/status': 'physguide_msgs/msg/TrackingStatus',
                              'motion/status': 'physguide_msgs/msg/TrackingStatus'},
                             done={'keypoints/status': 129, 'motion/status': 129}, clock_topic='/keypoints',
                             subscribers={'/keypoints': 2, '/camera_info': 1})
    finally:
        code, _, err = stop(proc)
    assert code == 0, err[-2000:]
    assert len(report) >= 3 and any(report.values())
    for pid, socks in report.items():
        outside = [x for x in socks if not any(ipaddress.ip_address(x[1]) in n for n in LOOPBACK)]
        assert not outside, f'process {pid} binds {outside} with the strict profile'
    assert got['counts']['keypoints/status'] == got['counts']['motion/status'] == 129, got

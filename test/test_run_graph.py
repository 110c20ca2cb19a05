"""`physguide run`: starts a graph in one process or one process per node, works over DDS,
stops cleanly on SIGINT / SIGTERM and by itself when the bag has been played."""

import signal

import pytest
import yaml
from rclpy.serialization import deserialize_message

from helpers import (CONFIG, physguide, publish_keypoints, start_physguide, stop, wait_for_nodes,
                     wait_for_subscriptions)

from physguide_bringup.bagio import bag_info, read_messages
from physguide_bringup.sample import FAULTS, write_sample_bag

ANSWERS = {'/keypoints/status': 'physguide_msgs/msg/TrackingStatus',
           '/keypoints/checked': 'physguide_msgs/msg/Keypoints2D'}
MODES = [pytest.param([], id='one-process'), pytest.param(['--processes'], id='processes')]


def _two_node_graph(tmp_path):
    cfg = {
        'graph': {'name': 'two', 'nodes': [{'name': 'keypoints_check', 'executable': 'keypoints_check'},
                                           {'name': 'bag_recorder', 'executable': 'bag_recorder'}]},
        'keypoints_check': {'ros__parameters': {'min_keypoints': 6}},
        'bag_recorder': {'ros__parameters': {'output': str(tmp_path / 'out'),
                                             'topics': ['keypoints/status', 'keypoints/checked']}},
    }
    path = tmp_path / 'two.yaml'
    path.write_text(yaml.safe_dump(cfg))
    return path


@pytest.mark.parametrize('mode', MODES)
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_two_node_graph_runs_and_stops_cleanly(tmp_path, mode, sig):
    proc = start_physguide('run', '-c', str(_two_node_graph(tmp_path)), *mode)
    try:
        wait_for_nodes('keypoints_check', 'bag_recorder')
        wait_for_subscriptions('bag_recorder', '/keypoints/status', '/keypoints/checked')
        # the signal comes once the check has answered every frame (on a loaded machine the graph
        # can lag its input by seconds, and a stop drops what a node has not yet answered)
        answers = publish_keypoints(10, answers=ANSWERS)
    finally:
        code, _, err = stop(proc, sig)
    assert answers == {t: 10 for t in ANSWERS}
    assert code == 0, err
    assert 'Traceback' not in err
    counts = {t.name: t.count for t in bag_info(tmp_path / 'out').topics}   # the bag was finalised
    assert counts == {'/keypoints/status': 10, '/keypoints/checked': 10}


@pytest.mark.parametrize('mode', MODES)
def test_replay_graph_accounts_for_every_frame(tmp_path, mode):
    write_sample_bag(tmp_path / 'sample', frames=120)
    res = physguide('run', '-c', str(CONFIG / 'replay.yaml'), *mode,
                    '-p', f'bag_player.bag={tmp_path / "sample"}',
                    '-p', f'bag_recorder.output={tmp_path / "out"}', timeout=120)
    assert res.returncode == 0, res.stderr
    from physguide_msgs.msg import TrackingStatus
    statuses = [deserialize_message(m.data, TrackingStatus)
                for m in read_messages(tmp_path / 'out', ['/keypoints/status'])]
    checked = list(read_messages(tmp_path / 'out', ['/keypoints/checked']))
    assert len(statuses) == 120                        # one status per input frame
    reasons = {i: s.reason for i, s in enumerate(statuses) if s.reason != 'ok'}
    expected = {i: {'no_person': 'no_person', 'wrong_length': 'invalid_input',
                    'duplicate_stamp': 'duplicate_stamp', 'out_of_order': 'out_of_order'}[f]
                for i, f in FAULTS.items() if i < 120 and f != 'nan'}
    assert reasons == expected                         # the NaN frame is repaired, not rejected
    assert len(checked) == 120 - len(expected)


@pytest.mark.parametrize('mode', MODES)
def test_node_that_cannot_start_fails_the_run(tmp_path, mode):
    res = physguide('run', '-c', str(CONFIG / 'replay.yaml'), *mode,
                    '-p', f'bag_player.bag={tmp_path / "missing"}',
                    '-p', f'bag_recorder.output={tmp_path / "out"}', timeout=60)
    assert res.returncode == 1, res.stderr
    assert 'bag_player' in res.stderr and 'no such bag' in res.stderr
    assert 'Traceback' not in res.stderr


def test_one_process_executor_runs_every_node_at_once():
    """One-process mode: each node's callbacks may run while every other node is inside one, so a
    node that works in its callbacks cannot hold up a light node's input (more nodes than CPUs
    here: with one thread per CPU the barrier below is never reached)."""
    import os
    import threading
    import time

    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    from physguide_bringup.runner import executor_threads
    n = (os.cpu_count() or 1) + 2
    barrier = threading.Barrier(n, timeout=20.0)
    passed = []

    def work(name):
        def cb():
            try:
                barrier.wait()
                passed.append(name)
            except threading.BrokenBarrierError:
                pass
        return cb

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        nodes = [rclpy.create_node(f'physguide_test_busy_{k}', context=context) for k in range(n)]
        timers = [node.create_timer(0.01, work(node.get_name())) for node in nodes]
        executor = MultiThreadedExecutor(num_threads=executor_threads(n), context=context)
        for node in nodes:
            executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        deadline = time.monotonic() + 30.0
        while len(set(passed)) < n and not barrier.broken and time.monotonic() < deadline:
            time.sleep(0.05)
        for timer in timers:
            timer.cancel()
        barrier.abort()
        executor.shutdown(timeout_sec=5.0)
        spinner.join(timeout=5.0)
        for node in nodes:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert len(set(passed)) == n, f'{len(set(passed))} of {n} nodes ran a callback while the others were in one'


def test_a_stop_signal_leaves_busy_nodes_a_bounded_grace():
    """After SIGINT / SIGTERM a graph in one process spins on while a node is busy, at most
    SIGNAL_GRACE_S, and a second signal ends the grace at once."""
    import threading
    import time

    from physguide_bringup.runner import SIGNAL_GRACE_S, _grace, _StopFlag

    def busy_for(calls, then=None):
        seen = []

        def busy_nodes():
            seen.append(1)
            if len(seen) == calls and then:
                then()
            return {'bag_recorder': 3} if len(seen) <= calls else {}
        return busy_nodes, seen
    stop = _StopFlag()
    stop.event.set()                                  # the first signal
    busy_nodes, seen = busy_for(3)
    _grace(stop, busy_nodes)
    assert len(seen) == 4                             # on until the node was no longer busy
    busy_nodes, seen = busy_for(10 ** 9)              # busy throughout
    done = threading.Event()
    t0 = time.monotonic()
    threading.Thread(target=lambda: (_grace(stop, busy_nodes), done.set()), daemon=True).start()
    assert done.wait(60.0)                            # bounded
    assert time.monotonic() - t0 >= SIGNAL_GRACE_S
    busy_nodes, seen = busy_for(3, then=stop.event.set)   # a second signal during the grace
    _grace(stop, busy_nodes)
    assert len(seen) == 3

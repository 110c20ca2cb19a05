"""A node process whose middleware teardown hangs (a DDS layer stuck in rclpy's node destruction)
is ended by its watchdog after a clean stop, and the graph runner does not count that as a
failure; a node that failed keeps its failure (no watchdog). Real rclpy nodes in real processes;
the hang is rclpy's ``Node.destroy_node`` replaced by one that never returns."""

import signal
import subprocess
import sys
import textwrap
import time

from physguide_bringup.runner import EXIT_NODE_FAILED, EXIT_OK, _stop_children
from physguide_physics.node_runtime import TEARDOWN_WATCHDOG_S, TEARDOWN_WATCHDOG_SIGNAL

WATCHDOG = getattr(signal, TEARDOWN_WATCHDOG_SIGNAL)

HANGING_NODE = '''
import sys, threading, time
import rclpy.node
from rclpy.node import Node
from physguide_physics.node_runtime import CheckedParameters, run_node


def hang(self):
    print('teardown reached', file=sys.stderr, flush=True)
    time.sleep(600)


rclpy.node.Node.destroy_node = hang          # the middleware's part never returns


class Once(CheckedParameters, Node):
    def __init__(self, **kw):
        super().__init__('physguide_test_watchdog_' + sys.argv[1], **kw)
        self.finished = threading.Event()
        self.finished.set()                  # stops spinning at once, cleanly
        self.exit_code = int(sys.argv[2])


sys.exit(run_node(Once))
'''


def _start(tag: str, exit_code: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-c', textwrap.dedent(HANGING_NODE), tag, str(exit_code)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_hung_teardown_after_a_clean_stop_ends_by_the_watchdog_and_a_failed_node_keeps_its_failure():
    clean, failed = _start('clean', 0), _start('failed', 1)
    try:
        deadline = time.monotonic() + TEARDOWN_WATCHDOG_S + 20
        while clean.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert clean.returncode == -WATCHDOG, clean.returncode
        assert 'teardown reached' in clean.stderr.read()
        # the failed node is past its own teardown too, but nothing ends it: it is the runner's to
        # terminate, and its run fails
        assert failed.poll() is None
    finally:
        for proc in (clean, failed):
            if proc.poll() is None:
                proc.kill()
            proc.communicate()


def _child(body: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-c', textwrap.dedent(body)], stderr=subprocess.PIPE, text=True)


SIGINT_THEN = '''
import os, signal, sys, time
signal.signal(signal.SIGINT, lambda *_: {action})
print('ready', file=sys.stderr, flush=True)
time.sleep(60)
'''


def test_the_runner_counts_a_watchdog_exit_as_a_clean_stop_and_an_exit_code_as_a_failure(capsys):
    watched = _child(SIGINT_THEN.format(action=f'os.kill(os.getpid(), signal.{TEARDOWN_WATCHDOG_SIGNAL})'))
    failing = _child(SIGINT_THEN.format(action='os._exit(1)'))
    for proc in (watched, failing):
        assert proc.stderr.readline().strip() == 'ready'
    assert _stop_children({'watched': watched}, EXIT_OK, timeout=10) == EXIT_OK
    err = capsys.readouterr().err
    assert "node 'watched' stopped cleanly, then hung in the middleware's teardown" in err
    assert _stop_children({'failing': failing}, EXIT_OK, timeout=10) == EXIT_NODE_FAILED
    assert "node 'failing' exited with code 1 while stopping" in capsys.readouterr().err

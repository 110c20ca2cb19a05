"""Run a node graph in pip mode: in one process or one process per node.

This is what ``physguide run`` does where ``ros2 launch`` is not available.
It reads the same graph YAML as the launch files. Exit codes: 0 after a clean
stop (SIGINT, SIGTERM, or every node in ``stop_when_finished`` finished),
1 when a node failed to start or died, 2 for a bad graph file.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable

import yaml

from physguide_physics.node_runtime import (BUSY_FILE_ENV, STACK_DUMP_SIGNAL, TEARDOWN_WATCHDOG_S,
                                            TEARDOWN_WATCHDOG_SIGNAL, ParameterError, create_node, read_busy)

from .graph import GraphConfig
from .registry import load_class, lookup

EXIT_OK, EXIT_NODE_FAILED, EXIT_BAD_CONFIG = 0, 1, 2
SETTLE_S = 0.5   #: seconds without a busy node before an in-process graph stops (delivery of the last messages)
SIGNAL_GRACE_S = 1.0  #: seconds an in-process graph spins on after SIGINT / SIGTERM while a node is busy


def _log(msg: str) -> None:
    print(f'[physguide run] {msg}', file=sys.stderr, flush=True)


class _StopFlag:
    """Set by SIGINT / SIGTERM; restores the previous handlers on exit."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum = None
        self._old = {}

    def __enter__(self) -> '_StopFlag':
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, _frame) -> None:
        self.signum = signum
        self.event.set()

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _remap_args(graph: GraphConfig, name: str) -> list[str]:
    entry = graph.node(name)
    args = []
    for src, dst in entry.remappings.items():
        args += ['-r', f'{src}:={dst}']
    return args


def executor_threads(nodes: int) -> int:
    """Executor threads for ``nodes`` nodes in one process: one per node and two more (a service
    call's answer, a node with a second callback group), at least one per CPU. Each node's
    callbacks run one at a time; with fewer threads than nodes, a node that works in its callbacks
    (the tracker's per-chunk physics, the retargeter's QP) holds the threads and a light node's
    input queue fills behind it: keypoints_check ran up to 4 s behind its 30 Hz input with rclpy's
    default of one thread per CPU on two CPUs, and past its 100-frame queue it loses frames."""
    return max(os.cpu_count() or 1, nodes + 2)


def run_in_process(graph: GraphConfig, threads: int | None = None) -> int:
    """All nodes in this process on one multi-threaded executor (``threads``: default
    :func:`executor_threads`)."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    with _StopFlag() as stop:
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        nodes = []
        try:
            for entry in graph.nodes:
                cls = load_class(lookup(entry.executable))
                overrides = [Parameter(k, value=v) for k, v in entry.parameters.items()]
                cli = ['--ros-args', *_remap_args(graph, entry.name)] if entry.remappings else None
                try:
                    nodes.append(create_node(cls, node_name=entry.name, namespace=graph.namespace or None,
                                             parameter_overrides=overrides, cli_args=cli))
                except Exception as err:  # noqa: BLE001 - report which node, then stop cleanly
                    _log(f'node {entry.name!r} ({entry.executable}) failed to start: {err}')
                    return EXIT_BAD_CONFIG if isinstance(err, ParameterError) else EXIT_NODE_FAILED
                _log(f'started {entry.name} ({entry.executable})')
            executor = MultiThreadedExecutor(num_threads=threads or executor_threads(len(nodes)))
            for node in nodes:
                executor.add_node(node)
            watched = [n for n in nodes if n.get_name() in graph.stop_when_finished]
            spinner = threading.Thread(target=executor.spin, name='physguide-executor', daemon=True)
            spinner.start()
            drain = _Drain(graph)
            code = EXIT_OK

            def busy_nodes():
                return {n.get_name(): getattr(n, 'pending_frames', lambda: 0)() for n in nodes
                        if getattr(n, 'busy', lambda: False)()}
            while not stop.event.wait(0.05):
                failed = [n for n in nodes if getattr(n, 'exit_code', 0)]
                if failed:
                    _log(f'node {failed[0].get_name()!r} failed; stopping the graph')
                    code = EXIT_NODE_FAILED
                    break
                if watched and not drain.started and all(n.finished.is_set() for n in watched):
                    drain.start([n.get_name() for n in watched])
                if drain.done(busy_nodes):
                    break
                if not spinner.is_alive():
                    _log('the executor stopped unexpectedly; stopping the graph')
                    code = EXIT_NODE_FAILED
                    break
            if stop.signum is not None:
                _log(f'received {signal.Signals(stop.signum).name}; stopping')
                _grace(stop, busy_nodes)
            executor.shutdown(timeout_sec=5.0)
            spinner.join(timeout=5.0)
            return code
        finally:
            for node in reversed(nodes):
                try:
                    node.destroy_node()
                except Exception as err:  # noqa: BLE001
                    _log(f'error while stopping {node.get_name()}: {err}')
            rclpy.try_shutdown()


def _grace(stop: _StopFlag, busy_nodes) -> None:
    """After a stop signal, let an in-process graph's busy nodes (a recorder that has just been
    sent messages) take what has reached them: at most SIGNAL_GRACE_S, cut short by a second
    signal."""
    stop.event.clear()
    end = time.monotonic() + SIGNAL_GRACE_S
    while busy_nodes() and time.monotonic() < end and not stop.event.wait(0.05):
        pass


class _Drain:
    """The end of a run once the nodes of ``graph.stop_when_finished`` are done: ``drain_s``, then
    up to ``drain_max_s`` in all while a node still works through its input; once none does,
    SETTLE_S more (at most ``drain_s``) lets their last messages reach the subscribers."""

    def __init__(self, graph: GraphConfig):
        self.graph = graph
        self.until = self.quiet_since = None

    @property
    def started(self) -> bool:
        return self.until is not None

    def start(self, names) -> None:
        _log(f'{", ".join(names)} finished; stopping in {self.graph.drain_s:.1f} s')
        self.until = time.monotonic() + self.graph.drain_s

    def done(self, busy_nodes) -> bool:
        """Whether to stop now; ``busy_nodes()`` -> {node: frames still pending} of the busy ones."""
        now, g = time.monotonic(), self.graph
        if self.until is None or now < self.until:
            return False
        left = busy_nodes()
        if left:
            self.quiet_since = None
        elif self.quiet_since is None:
            self.quiet_since = now
        if self.quiet_since is not None and now - self.quiet_since >= min(SETTLE_S, g.drain_s):
            return True
        if now >= self.until - g.drain_s + g.drain_max_s:
            _log(_drain_timeout_message(g, left))
            return True
        return False


def _drain_timeout_message(graph: GraphConfig, left: dict) -> str:
    """What a drain that hit ``drain_max_s`` left behind (node -> frames without an answer)."""
    parts = ', '.join(f'{name} {n} frame{"s" if n != 1 else ""}' for name, n in left.items())
    return (f'drain_max_s ({graph.drain_max_s:g} s) reached with nodes still busy: {parts or "?"} left '
            'without an answer (raise graph.drain_max_s)')


def node_command(graph: GraphConfig, name: str, params_dir: Path) -> list[str]:
    """The command line that runs node ``name`` of ``graph`` in its own process."""
    entry = graph.node(name)
    params = params_dir / f'{name}.yaml'
    params.write_text(yaml.safe_dump(graph.params_file_dict(name)))
    args = [sys.executable, '-m', 'physguide_bringup.node_launcher', entry.executable,
            '--ros-args', '-r', f'__node:={name}']
    if graph.namespace.strip('/'):
        args += ['-r', f'__ns:=/{graph.namespace.strip("/")}']
    if entry.parameters:
        args += ['--params-file', str(params)]
    return args + _remap_args(graph, name)


def run_processes(graph: GraphConfig, popen: Callable = subprocess.Popen) -> int:
    """Each node in its own OS process; this process supervises them. After the nodes of
    ``stop_when_finished`` end and ``drain_s`` passes, the graph keeps running while a node
    reports itself busy (its :class:`~physguide_physics.node_runtime.BusyReport` file), up to
    ``drain_max_s``; a drain that times out says how many frames each busy node left."""
    import os
    with _StopFlag() as stop, tempfile.TemporaryDirectory(prefix='physguide-run-') as tmp:
        procs: dict[str, subprocess.Popen] = {}
        code = EXIT_OK
        try:
            busy_files = {entry.name: Path(tmp) / f'{entry.name}.busy' for entry in graph.nodes}
            for entry in graph.nodes:
                env = dict(os.environ, **{BUSY_FILE_ENV: str(busy_files[entry.name])})
                procs[entry.name] = popen(node_command(graph, entry.name, Path(tmp)), env=env)
                _log(f'started {entry.name} ({entry.executable}), pid {procs[entry.name].pid}')
            ended: set[str] = set()
            drain = _Drain(graph)

            def busy_nodes():
                state = {n: read_busy(f) for n, f in busy_files.items() if n not in ended}
                return {n: pending for n, (busy, pending) in state.items() if busy}
            while not stop.event.is_set():
                time.sleep(0.05)
                for name, proc in procs.items():
                    rc = proc.poll()
                    if rc is None or name in ended:
                        continue
                    ended.add(name)
                    if rc == -_WATCHDOG:
                        _log_watchdog(name)
                        rc = 0
                    if rc != 0:
                        _log(f'node {name!r} ({graph.node(name).executable}) exited with code {rc}; '
                             'stopping the graph')
                        # 2: the node refused its parameters (a bad graph file or -p); else it failed
                        code = EXIT_BAD_CONFIG if rc == EXIT_BAD_CONFIG else EXIT_NODE_FAILED
                        break
                    _log(f'node {name!r} finished')
                if code != EXIT_OK:
                    break
                if (graph.stop_when_finished and not drain.started
                        and all(n in ended for n in graph.stop_when_finished)):
                    drain.start(graph.stop_when_finished)
                if drain.done(busy_nodes):
                    break
                if len(ended) == len(procs):
                    break
            if stop.signum is not None:
                _log(f'received {signal.Signals(stop.signum).name}; stopping')
        finally:
            code = _stop_children(procs, code)
        return code


#: Seconds a node has to stop after SIGINT before it is terminated (and the run fails). Nodes
#: stop in well under a second; the margin is for a machine under heavy load.
STOP_TIMEOUT_S = 20.0


#: A node process ended by its teardown watchdog (``node_runtime.TEARDOWN_WATCHDOG_S``) exits
#: killed by this signal: it had stopped cleanly and done its own teardown (a recorder's bag is
#: closed), and then hung in the middleware's; that is not a failure of the run.
_WATCHDOG = int(getattr(signal, TEARDOWN_WATCHDOG_SIGNAL))


def _log_watchdog(name: str) -> None:
    _log(f'node {name!r} stopped cleanly, then hung in the middleware\'s teardown; its watchdog ended '
         f'the process after {TEARDOWN_WATCHDOG_S} s (not counted as a failure)')


def _stop_children(procs: dict, code: int, timeout: float = STOP_TIMEOUT_S) -> int:
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for name, proc in procs.items():
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            _log(f'node {name!r} did not stop within {timeout:.0f} s; its Python stacks follow; terminating it')
            try:
                proc.send_signal(getattr(signal, STACK_DUMP_SIGNAL))
                proc.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                pass
            proc.terminate()
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            code = code or EXIT_NODE_FAILED
        if proc.returncode == -_WATCHDOG:
            _log_watchdog(name)
        elif proc.returncode not in (0, None) and code == EXIT_OK:
            _log(f'node {name!r} exited with code {proc.returncode} while stopping')
            code = EXIT_NODE_FAILED
    return code

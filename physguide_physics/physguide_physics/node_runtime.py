"""What every physguide node executable shares (ROS glue, used by the nodes of all three packages;
no algorithm): parameters checked where they are given, and the ``main()`` that spins one node.

Parameters:

* :class:`CheckedParameters` (a mixin before ``rclpy.node.Node``) accepts an integer for a
  parameter declared with a float default (``-p physics_tracker.fps=60``, ``height: 2`` in a YAML);
* :func:`check_parameters` raises :class:`ParameterError` for parameters that were given but
  that the node does not declare (a typo such as ``strde``), naming the closest declared name;
* :func:`parameter_error` turns rclpy's refusals (a value outside the declared range, a value of
  the wrong type) into a :class:`ParameterError` with the range or the expected type.

:func:`run_node` spins one node until Ctrl-C / SIGTERM or until it sets ``node.finished``; a
node that cannot start is reported in one line (no traceback) and the process exits 1, or 2 on a
ParameterError (a bad graph file or command line, as the graph runner does for a malformed YAML).
"""

from __future__ import annotations

import difflib
import sys

EXIT_BAD_PARAMETER = 2


class ParameterError(ValueError):
    """A parameter given to a node that it does not declare, or a value it refuses."""


class CheckedParameters:
    """Mixin for rclpy nodes: an int override is taken as a float where the default is a float;
    and, in a node process of :func:`run_node`, the middleware's part of ``destroy_node`` runs
    under the teardown watchdog (:data:`TEARDOWN_WATCHDOG_S`)."""

    #: set by :func:`run_node` on the node it spins: seconds the middleware's teardown may take
    teardown_watchdog_s: float | None = None

    def destroy_node(self):
        # reached through the subclasses' own destroy_node (their work done: a recorder's bag
        # closed); what follows is rclpy's and the middleware's teardown alone
        if self.teardown_watchdog_s:
            _arm_teardown_watchdog(self.teardown_watchdog_s)
        return super().destroy_node()

    def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
        from rclpy.parameter import Parameter
        overrides = getattr(self, '_parameter_overrides', {})
        given = overrides.get(name)
        if (given is not None and isinstance(value, float) and not isinstance(value, bool)
                and given.type_ == Parameter.Type.INTEGER):
            overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))
        if descriptor is None:
            return super().declare_parameter(name, value, ignore_override=ignore_override)
        return super().declare_parameter(name, value, descriptor, ignore_override)


def unknown_parameters(node) -> list[str]:
    """'name (did you mean ...?)' for each parameter given to ``node`` that it does not declare."""
    given = set(getattr(node, '_parameter_overrides', {}))
    declared = {p for p in node._parameters}
    out = []
    for name in sorted(given - declared):
        close = difflib.get_close_matches(name, sorted(declared - {'use_sim_time'}), n=1, cutoff=0.5)
        out.append(f"{name!r}" + (f" (did you mean {close[0]!r}?)" if close else ''))
    return out


def check_parameters(node) -> None:
    """ParameterError naming the parameters ``node`` was given but does not declare."""
    unknown = unknown_parameters(node)
    if unknown:
        known = ', '.join(sorted(p for p in node._parameters if p != 'use_sim_time'))
        raise ParameterError(f'node {node.get_name()!r} has no parameter {", ".join(unknown)}; its parameters: '
                             f'{known}')


def parameter_error(err: Exception) -> ParameterError | None:
    """A ParameterError for rclpy's refusal of a given value, else None."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    if isinstance(err, ParameterError):
        return err
    if isinstance(err, InvalidParameterValueException):
        return ParameterError(f'bad value: {err}'.replace('Reason: ', ''))
    if isinstance(err, InvalidParameterTypeException):
        return ParameterError(f'bad type: {err}')
    return None


def create_node(node_cls, **node_kwargs):
    """``node_cls(**node_kwargs)`` with its parameters checked (:func:`check_parameters`); a node
    that refuses its parameters is destroyed and the refusal raised as a :class:`ParameterError`,
    any other start-up failure as it came."""
    try:
        node = node_cls(**node_kwargs)
    except Exception as err:
        bad = parameter_error(err)
        if bad is not None:
            raise bad from None
        raise
    try:
        check_parameters(node)
    except ParameterError:
        node.destroy_node()
        raise
    return node


#: Environment variable naming the file where a node process reports whether it is still busy
#: (for the graph runner's drain in ``--processes`` mode).
BUSY_FILE_ENV = 'PHYSGUIDE_BUSY_FILE'


class BusyReport:
    """Writes ``<busy 0|1> <pending frames>`` of a node with ``busy()`` (and optionally
    ``pending_frames()``) to the file named by :data:`BUSY_FILE_ENV`, when it changes; a process
    runner reads it to drain until every node's queue is empty. :meth:`start` updates it from a
    thread of its own, so that a node inside a long callback (a detector's first image) still says
    it is busy."""

    def __init__(self, node, path: str | None = None):
        import os
        import threading
        self.node = node
        self.path = path if path is not None else os.environ.get(BUSY_FILE_ENV, '')
        self._state = None
        self._stop = threading.Event()
        self._thread = None

    def start(self, period: float = 0.1) -> 'BusyReport':
        """Update the file every ``period`` seconds until :meth:`stop` (nothing without a file)."""
        import threading
        if self.path and hasattr(self.node, 'busy') and self._thread is None:
            def loop():
                while not self._stop.wait(period):
                    try:
                        self.update()
                    except Exception:  # noqa: BLE001 - a node being torn down; the runner reads the last state
                        pass
            self._thread = threading.Thread(target=loop, name='physguide-busy-report', daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None

    def update(self) -> None:
        """Write the node's state now, if it changed."""
        import os
        if not self.path or not hasattr(self.node, 'busy'):
            return
        pending = getattr(self.node, 'pending_frames', lambda: 0)()
        state = f'{int(bool(self.node.busy()))} {int(pending)}\n'
        if state == self._state:
            return
        tmp = f'{self.path}.tmp'
        try:
            with open(tmp, 'w') as fh:
                fh.write(state)
            os.replace(tmp, self.path)
            self._state = state
        except OSError:
            pass


def read_busy(path) -> tuple[bool, int]:
    """(busy, pending frames) from a :class:`BusyReport` file; (False, 0) when there is none."""
    try:
        busy, pending = open(path).read().split()
        return busy == '1', int(pending)
    except (OSError, ValueError):
        return False, 0


#: Signal on which a node prints every thread's Python stack to stderr (a runner sends it to a node
#: that does not stop in time, so that the log says where it was).
STACK_DUMP_SIGNAL = 'SIGUSR1'


def _stack_dump_on_request() -> None:
    import faulthandler
    import signal
    import threading
    if threading.current_thread() is threading.main_thread():
        try:
            faulthandler.register(getattr(signal, STACK_DUMP_SIGNAL), all_threads=True)
        except (AttributeError, RuntimeError, ValueError):
            pass


#: Seconds a node process's middleware teardown (rclpy's node and context destruction, after the
#: node's own teardown) may take after a clean stop before its watchdog ends the process. It takes
#: well under a second; but a DDS layer can hang there for good (seen once: ``physics_tracker``
#: stuck in rclpy's ``Node.destroy_node``, in the node handle's destruction, with the GIL held;
#: ros2/rclpy#456 and ros2/rmw_cyclonedds#104 describe the same kind of hang).
TEARDOWN_WATCHDOG_S = 8

#: How a node process ended by that watchdog exits: killed by this signal (the graph runner tells
#: it apart from a failure; nothing else in a node process uses it).
TEARDOWN_WATCHDOG_SIGNAL = 'SIGALRM'


def _arm_teardown_watchdog(seconds: float) -> None:
    """End this process ``seconds`` from now if it is still alive, whatever it is doing.

    A hang inside the middleware holds the GIL, so no Python code (no thread, no signal handler)
    can run again: the kernel's alarm with the signal's default action (terminate) is what ends
    it. Only for a node process after a clean stop (:func:`run_node` sets the node's
    ``teardown_watchdog_s`` then), never in a process that runs more than one node."""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return
    sig = getattr(signal, TEARDOWN_WATCHDOG_SIGNAL)
    sys.stdout.flush()
    sys.stderr.flush()
    signal.signal(sig, signal.SIG_DFL)
    signal.alarm(max(1, int(round(seconds))))


def _ignore_stop_signals() -> None:
    """SIGINT and SIGTERM ignored from now on (main thread only; elsewhere nothing changes)."""
    import signal
    import threading
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)


def run_node(node_cls, args=None, label: str | None = None, **node_kwargs) -> int:
    """Spin one node until Ctrl-C / SIGTERM, or until it sets ``node.finished``.

    Returns the process exit code: 0 on a clean stop, 1 when the node could not start or
    reported a failure through ``node.exit_code``, 2 when it refused its parameters.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    _stack_dump_on_request()
    code = 0
    try:
        with rclpy.init(args=args):
            try:
                node = create_node(node_cls, **node_kwargs)
            except Exception as err:  # noqa: BLE001 - report any start-up failure in one line
                prefix = label or f'{node_cls.__name__}: failed to start'
                print(f'{prefix}: {err}', file=sys.stderr, flush=True)
                return EXIT_BAD_PARAMETER if isinstance(err, ParameterError) else 1
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            finished = getattr(node, 'finished', None)
            report = BusyReport(node).start()
            try:
                while rclpy.ok() and not (finished is not None and finished.is_set()):
                    try:
                        executor.spin_once(timeout_sec=0.1)
                    except Exception:  # noqa: BLE001
                        if rclpy.ok():
                            raise
                        break          # a signal shut the context down between ok() and the wait
            finally:
                report.stop()
                # a second Ctrl-C (a terminal signals the whole process group, and ros2 launch its
                # children again) must not cut the teardown short: a recorder finishes its bag here
                _ignore_stop_signals()
                code = int(getattr(node, 'exit_code', 0) or 0)
                executor.remove_node(node)
                if code == 0:           # a failure stays a failure, even if its teardown hangs
                    node.teardown_watchdog_s = TEARDOWN_WATCHDOG_S
                node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return code

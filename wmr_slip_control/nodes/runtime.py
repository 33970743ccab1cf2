"""Process entry points shared by the nodes: init, spin, clean shutdown, exit codes.

A parameter problem ends the process with one line on stderr and exit code 2; Ctrl-C (SIGINT)
and SIGTERM end it cleanly with 0 at any moment after :func:`run` has started; a node that
finishes on its own (the plant at the end of its run, the recorder after the stop topic)
completes :attr:`WmrNode.done` with its exit code.

:func:`run_container` is the same for several nodes in one process and one executor, as a
component container holds them (``wmr_bringup --single-process``); there a stop signal is a
request that the caller acts on (:attr:`Container.stop_requested`).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from typing import Any

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from ..params.spec import ParameterError
from . import launcher

SPIN_SLICE = 0.5
"""Seconds per spin call; the loop re-checks for completion between calls."""
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _executor() -> EventsExecutor:
    # About twice the message throughput of SingleThreadedExecutor in the lockstep loop
    # (docs/performance.md); its spin calls need a timeout, hence SPIN_SLICE.
    return EventsExecutor()


EXECUTORS: dict[str, Callable[[], Executor]] = {"events": _executor, "single_threaded": SingleThreadedExecutor}
"""The executors a :class:`Container` can use; ``events`` is the default, measured against
``single_threaded`` with five nodes in docs/performance.md."""


class WmrNode(Node):
    """A node that can end its own process with an exit code."""

    def __init__(self, name: str, **node_options: Any) -> None:
        super().__init__(name, **node_options)
        self.done = Future()
        # A stop signal finishes the node from the signal watcher's thread.
        self._finish_lock = threading.Lock()

    def finish(self, exit_code: int = 0) -> None:
        """End the process after the current callback with ``exit_code``; the first call wins."""
        with self._finish_lock:
            if not self.done.done():
                self.done.set_result(exit_code)

    def close(self) -> None:
        """Release what the node holds before it is destroyed (files, for the recorder)."""


def _leave_to_watcher(_signum: int, _frame: object) -> None:
    """The Python-level handler of the stop signals: it runs in the main thread at whatever
    bytecode that thread is executing, often Python code that the EventsExecutor's C++ calls
    (a message constructor in ``take_message``, a callback), so it must neither raise nor take
    a lock; the watcher thread does the work."""


class _StopSignals:
    """SIGINT and SIGTERM as a request to finish with exit code 0, acted on by a thread of its own.

    Neither Python's default handlers nor rclpy's may stay: Python's raises KeyboardInterrupt
    wherever the main thread is, and when that is a message constructor called from the
    executor's ``take_message`` the C++ side turns it into ``RuntimeError: Unable to convert
    call argument '0'`` (exit 1); rclpy's shuts the context down from its own thread while the
    executor still runs callbacks, which then fail to publish ("publisher's context is
    invalid"). Blocking the signals and taking them with ``sigwait`` is no alternative either:
    threads that numpy starts at import do not block them, so the kernel may deliver them
    there. Instead Python's C-level handler, on whichever thread the signal lands, writes the
    signal number to a wake-up pipe that the watcher reads.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._on_stop: Callable[[], None] | None = None
        self._requested = False
        self._read_fd, write_fd = os.pipe()
        os.set_blocking(write_fd, False)
        signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
        for signum in STOP_SIGNALS:
            signal.signal(signum, _leave_to_watcher)
        # A signal the console script's own handler took while the node module was imported.
        self._requested = bool(launcher.STOPPED_EARLY)
        threading.Thread(target=self._watch, name="stop-signals", daemon=True).start()

    def attach(self, on_stop: Callable[[], None]) -> None:
        """Call ``on_stop`` (from the watcher's thread) on a stop signal, at once if one has
        already arrived."""
        with self._lock:
            self._on_stop = on_stop
            requested = self._requested
        if requested:
            on_stop()

    def ignore(self) -> None:
        """From now on the process only exits with run's code, which a late signal must not turn
        into a kill: interpreter finalisation resets Python-level handlers to the default action,
        but leaves an ignored signal ignored."""
        for signum in STOP_SIGNALS:
            signal.signal(signum, signal.SIG_IGN)

    def _watch(self) -> None:
        while os.read(self._read_fd, 64):
            with self._lock:
                self._requested = True
                on_stop = self._on_stop
            if on_stop is not None:
                on_stop()


def run(factory: Callable[[], WmrNode], args: Sequence[str] | None = None) -> int:
    """Create the node, spin it until it finishes or is stopped, and return the exit code."""
    stop = _StopSignals()
    try:
        return _run(factory, args, stop)
    finally:
        stop.ignore()


def _run(factory: Callable[[], WmrNode], args: Sequence[str] | None, stop: _StopSignals) -> int:
    try:
        rclpy.init(args=list(args) if args is not None else sys.argv,
                   signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:  # rclpy's RCLError: malformed --ros-args
        reason = str(exc).split(", at ")[0]
        print(f"[ERROR] invalid ROS arguments: {reason}", file=sys.stderr)
        return 2
    try:
        # Undone in reverse, each step even if an earlier one raised: the executor stops
        # dispatching before the node releases what it holds (the recorder finishes its bag)
        # and is destroyed, and the context goes last.
        with ExitStack() as cleanup:
            cleanup.callback(rclpy.try_shutdown)
            node = factory()
            cleanup.callback(node.destroy_node)
            cleanup.callback(node.close)
            executor = _executor()
            cleanup.callback(executor.shutdown)
            executor.add_node(node)
            stop.attach(lambda: node.finish(0))
            while not node.done.done():
                executor.spin_until_future_complete(node.done, timeout_sec=SPIN_SLICE)
            return int(node.done.result())
    except ParameterError as exc:
        print(f"[ERROR] {exc}", file=sys.stderr)
        return 2


class Container:
    """Nodes in one process, one context and one executor, as a component container holds them.

    Each node is created with its own ``cli_args`` (``--ros-args --params-file ...``), so it
    resolves exactly the parameters it would get as a process of its own. A node that has
    finished leaves the executor, as if its process had ended.

    The events executor's spin calls do not return at their timeout while callbacks keep it
    busy, as in lockstep, so every change the loop waits for (a node finishing, a stop
    request, a deadline) completes a wake-up future that the executor spins on.
    """

    def __init__(self, executor: str = "events") -> None:
        self.nodes: dict[str, WmrNode] = {}
        self.executor = EXECUTORS[executor]()
        self._stop = threading.Event()
        self._wake_lock = threading.Lock()
        self._wake: Future = Future()

    @property
    def stop_requested(self) -> bool:
        """Whether a stop signal has arrived."""
        return self._stop.is_set()

    def request_stop(self) -> None:
        """Called from the signal watcher's thread."""
        self._stop.set()
        self._wake_up()

    def _wake_up(self, *_ignored: object) -> None:
        with self._wake_lock:
            if not self._wake.done():
                self._wake.set_result(None)

    def add(self, factory: Callable[..., WmrNode], cli_args: Sequence[str]) -> WmrNode:
        """Create a node (a ParameterError propagates) and let the executor dispatch its callbacks."""
        node = factory(cli_args=list(cli_args))
        self.nodes[node.get_name()] = node
        node.done.add_done_callback(self._wake_up)
        self.executor.add_node(node)
        return node

    def spin_until(self, done: Callable[[], bool], timeout: float, stoppable: bool = True) -> bool:
        """Dispatch callbacks until ``done()`` (checked whenever a node finishes), ``timeout`` s,
        or (if ``stoppable``) a stop request; returns ``done()``."""
        deadline = time.monotonic() + timeout
        alarm = threading.Timer(timeout, self._wake_up)
        alarm.daemon = True
        alarm.start()
        try:
            while True:
                with self._wake_lock:
                    if self._wake.done():
                        self._wake = Future()
                    wake = self._wake
                for node in self.nodes.values():
                    if node.done.done() and node in self.executor.get_nodes():
                        self.executor.remove_node(node)
                remaining = deadline - time.monotonic()
                if done() or (stoppable and self.stop_requested) or remaining <= 0:
                    return done()
                self.executor.spin_until_future_complete(wake, timeout_sec=remaining)
        finally:
            alarm.cancel()

    def stop(self, name: str, grace: float) -> None:
        """Finish node ``name`` with exit code 0 the way a stop signal would, give it up to
        ``grace`` s to complete (the recorder finishes its bag in a callback), and remove it."""
        node = self.nodes[name]
        node.finish(0)
        self.spin_until(node.done.done, grace, stoppable=False)
        if node in self.executor.get_nodes():
            self.executor.remove_node(node)

    def exit_codes(self) -> dict[str, int | None]:
        """Each node's exit code; None for one that has not finished."""
        return {name: int(node.done.result()) if node.done.done() else None for name, node in self.nodes.items()}

    def close(self) -> None:
        """Stop dispatching, then release and destroy the nodes, the first created last."""
        self.executor.shutdown()
        for node in reversed(list(self.nodes.values())):
            try:
                node.close()
            finally:
                node.destroy_node()


def run_container(body: Callable[[Container], int], executor: str = "events") -> int:
    """Run ``body`` with a :class:`Container` (with one of :data:`EXECUTORS`) in a fresh rclpy
    context and return its exit code; a ParameterError from any node ends it with one line and
    exit code 2."""
    stop = _StopSignals()
    try:
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        with ExitStack() as cleanup:
            cleanup.callback(rclpy.try_shutdown)
            container = Container(executor)
            cleanup.callback(container.close)
            stop.attach(container.request_stop)
            return body(container)
    except ParameterError as exc:
        print(f"[ERROR] {exc}", file=sys.stderr)
        return 2
    finally:
        stop.ignore()


def main_for(factory: Callable[[], WmrNode]) -> Callable[[], None]:
    """A console-script ``main`` for a node class."""
    def main() -> None:
        sys.exit(run(factory))
    return main

"""Process entry points shared by the nodes: init, spin, clean shutdown, exit codes.

A parameter problem ends the process with one line on stderr and exit code 2; Ctrl-C (SIGINT)
and SIGTERM end it cleanly with 0; a node that finishes on its own (the plant at the end of its
run, the recorder after the stop topic) completes :attr:`WmrNode.done` with its exit code.
"""

from __future__ import annotations

import sys
from typing import Any, Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.task import Future

from ..params.spec import ParameterError

SPIN_SLICE = 0.5
"""Seconds per spin call; the loop re-checks for completion between calls."""


def _executor() -> EventsExecutor:
    # About twice the message throughput of SingleThreadedExecutor in the lockstep loop
    # (docs/performance.md); its spin calls need a timeout, hence SPIN_SLICE.
    return EventsExecutor()


class WmrNode(Node):
    """A node that can end its own process with an exit code."""

    def __init__(self, name: str, **node_options: Any) -> None:
        super().__init__(name, **node_options)
        self.done = Future()

    def finish(self, exit_code: int = 0) -> None:
        """End the process after the current callback with ``exit_code``."""
        if not self.done.done():
            self.done.set_result(exit_code)

    def close(self) -> None:
        """Release what the node holds before it is destroyed (files, for the recorder)."""


def run(factory: Callable[[], WmrNode], args: Sequence[str] | None = None) -> int:
    """Create the node, spin it until it finishes or is stopped, and return the exit code."""
    try:
        rclpy.init(args=list(args) if args is not None else sys.argv)
    except RuntimeError as exc:  # rclpy's RCLError: malformed --ros-args
        reason = str(exc).split(", at ")[0]
        print(f"[ERROR] invalid ROS arguments: {reason}", file=sys.stderr)
        return 2
    node: WmrNode | None = None
    code = 0
    try:
        node = factory()
        executor = _executor()
        executor.add_node(node)
        while not node.done.done():
            executor.spin_until_future_complete(node.done, timeout_sec=SPIN_SLICE)
        if node.done.done():
            code = int(node.done.result())
    except ParameterError as exc:
        print(f"[ERROR] {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def main_for(factory: Callable[[], WmrNode]) -> Callable[[], None]:
    """A console-script ``main`` for a node class."""
    def main() -> None:
        sys.exit(run(factory))
    return main

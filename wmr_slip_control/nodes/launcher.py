"""The nodes' console-script entry points, which take a stop signal from the first instant.

Importing a node module imports rclpy, numpy and the message packages, which takes a few tenths
of a second; a SIGINT or SIGTERM in that time would get Python's default action (a
KeyboardInterrupt traceback, or a kill) before :func:`~.runtime.run` installs its handlers.
These entry points import nothing heavy: they install a handler that only remembers the signal,
then import and run the node, and :func:`~.runtime.run` treats a remembered signal as one that
arrived once the node existed: the node finishes at once, cleanly, with exit code 0.

``python -m wmr_slip_control.nodes.launcher ARGS`` is the child process of ``wmr_bringup
--single-process`` (:func:`~..tools.bringup.compose_main`), with the same early handler.
"""

from __future__ import annotations

import importlib
import signal
import sys
from collections.abc import Callable

STOPPED_EARLY: list[int] = []
"""The stop signals that arrived before the node's run began."""


def _remember(signum: int, _frame: object) -> None:
    STOPPED_EARLY.append(signum)


def _remember_stop_signals() -> None:
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, _remember)


def _entry(module: str) -> Callable[[], None]:
    def main() -> None:
        _remember_stop_signals()
        importlib.import_module(f"wmr_slip_control.nodes.{module}").main()
    return main


def single_process() -> None:
    """Every node of a ``wmr_bringup --single-process`` run in this process."""
    _remember_stop_signals()
    sys.exit(importlib.import_module("wmr_slip_control.tools.bringup").compose_main(sys.argv[1:]))


reference_generator = _entry("reference_generator")
slip_observer = _entry("slip_observer")
tracker = _entry("tracker")
skid_steer_sim = _entry("skid_steer_sim")
bag_recorder = _entry("bag_recorder")


if __name__ == "__main__":
    # Through the package's module rather than this ``__main__`` copy: the runtime reads the
    # package module's STOPPED_EARLY.
    importlib.import_module("wmr_slip_control.nodes.launcher").single_process()

"""``wmr_bringup SCENARIO``: run a scenario with every node as its own process.

Each node is started exactly as ``ros2 run wmr_slip_control <node> --ros-args --params-file
config/<node>.yaml --params-file <scenario>`` would start it (the recorder also gets its output
directory), on loopback-only DDS with a domain id of this run. The tool waits for the plant to
end the run, lets the recorder finish the bag (it stops on ``/sim/done``), stops the other
nodes with SIGINT, and leaves no process behind, also on Ctrl-C. It exits non-zero if any node
failed, and its last line is ``bag: <path>``.

With ``--single-process`` the same five nodes run in one child process and one executor, as a
component container would hold them: each node is created with the same ``--params-file`` list
as its process would get, on the same topics, and the run ends the same way (the recorder
finishes on ``/sim/done``; Ctrl-C stops the nodes downstream first and the recorder last). The
child gets its environment from :func:`~.launch.ros_environment`, like the node processes.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

from ..params.scenario import node_files, scenario_path
from ..params.spec import ParameterError
from .launch import (
    Child,
    LaunchError,
    node_command,
    ros_arguments,
    ros_environment,
    session_domain_id,
    start,
    stop_all,
)

if TYPE_CHECKING:
    from ..nodes.runtime import Container

START_ORDER = ("bag_recorder", "slip_observer", "tracker", "reference_generator", "skid_steer_sim")
"""The recorder first so that it hears everything; the plant last (it waits for the graph)."""
PLANT = "skid_steer_sim"
RECORDER = "bag_recorder"
RECORDER_FINISH_TIMEOUT = 20.0
"""Seconds the recorder may take to close the bag after the plant has ended the run."""
STOP_GRACE = 5.0
"""Seconds a node may take to finish after a stop request."""
NODE_CLASSES = {
    "bag_recorder": "BagRecorder",
    "slip_observer": "SlipObserverNode",
    "tracker": "TrackerNode",
    "reference_generator": "ReferenceGenerator",
    "skid_steer_sim": "SkidSteerSim",
}
"""The node class in ``wmr_slip_control.nodes.<name>`` of each node of a run."""
SINGLE_PROCESS = "single_process"
REPORT_PREFIX = "wmr_bringup: "


def default_output(scenario: Path) -> Path:
    return Path("out") / "runs" / f"{scenario.stem}_{datetime.now():%Y%m%d-%H%M%S}"


def _node_params(name: str, output: Path) -> dict[str, str] | None:
    # "node:name" keeps the value under the node's own section, which no wildcard overrides.
    return {f"{RECORDER}:output": str(output.resolve())} if name == RECORDER else None


def run(scenario: Path, output: Path, domain_id: int, timeout: float, extra: Sequence[Path] = (),
        quiet: bool = False) -> tuple[int, dict[str, int | None]]:
    """Run every node; returns (exit code, return code per node)."""
    env = ros_environment(domain_id)
    sink = None if quiet else sys.stdout
    children: list[Child] = []
    interrupted = False

    def on_signal(signum: int, _frame: object) -> None:
        nonlocal interrupted
        interrupted = True

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        for name in START_ORDER:
            command = node_command(name, node_files(name, scenario, extra), _node_params(name, output))
            children.append(start(name, command, env, sink))
        by_name = {child.name: child for child in children}
        deadline = time.monotonic() + timeout
        failed: list[str] = []
        while not interrupted:
            if by_name[PLANT].returncode is not None:
                break
            # The recorder may finish cleanly before the plant (it stops on /sim/done); any other
            # exit before the end of the run is a failure.
            early = [c.name for c in children if c.name != PLANT and c.returncode is not None
                     and not (c.name == RECORDER and c.returncode == 0)]
            if early:
                failed += early
                break
            if time.monotonic() > deadline:
                print(f"wmr_bringup: the run did not end within {timeout:g} s", file=sys.stderr)
                failed.append("timeout")
                break
            time.sleep(0.05)
        if not interrupted and not failed:
            finish_by = time.monotonic() + RECORDER_FINISH_TIMEOUT
            while by_name[RECORDER].returncode is None and time.monotonic() < finish_by and not interrupted:
                time.sleep(0.05)
        # Nodes downstream first, the recorder last, so that it records their final messages.
        stop_all([c for c in children if c.name != RECORDER] + [by_name[RECORDER]])
    finally:
        stop_all(children, grace=2.0)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    codes = {child.name: child.returncode for child in children}
    bad = [name for name, code in codes.items() if code not in (0, None)]
    if interrupted:
        print("wmr_bringup: interrupted; all nodes stopped", file=sys.stderr)
    for name in bad:
        print(f"wmr_bringup: {name} exited with code {codes[name]}", file=sys.stderr)
        if quiet:
            tail = "".join(next(c for c in children if c.name == name).lines[-10:])
            print(tail, file=sys.stderr, end="")
    ok = not bad and not interrupted and codes[PLANT] == 0
    return (0 if ok else 1), codes


def run_single_process(scenario: Path, output: Path, domain_id: int, timeout: float, extra: Sequence[Path] = (),
                       quiet: bool = False) -> int:
    """Run every node in one child process (:func:`compose`); returns the exit code."""
    command = [sys.executable, "-m", "wmr_slip_control.nodes.launcher", str(scenario), str(output.resolve()),
               "--timeout", repr(timeout), *(arg for path in extra for arg in ("--params-file", str(path)))]
    interrupted = False

    def on_signal(signum: int, _frame: object) -> None:
        nonlocal interrupted
        interrupted = True

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    child: Child | None = None
    try:
        child = start(SINGLE_PROCESS, command, ros_environment(domain_id), None if quiet else sys.stdout)
        # The child ends the run itself, also on its own timeout; this deadline only guards against a hang.
        deadline = time.monotonic() + timeout + RECORDER_FINISH_TIMEOUT + 2 * STOP_GRACE
        while child.returncode is None and not interrupted and time.monotonic() < deadline:
            time.sleep(0.05)
        stop_all([child], grace=RECORDER_FINISH_TIMEOUT + 2 * STOP_GRACE)
    finally:
        if child is not None:
            stop_all([child], grace=2.0)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if child.pump is not None:
        child.pump.join(timeout=5.0)
    code = child.returncode
    # The child's own report lines (a node that failed, a timeout) go to stderr, as in the
    # multi-process run.
    for line in child.lines:
        if line.startswith(REPORT_PREFIX):
            print(line, file=sys.stderr, end="")
    if interrupted:
        print("wmr_bringup: interrupted; all nodes stopped", file=sys.stderr)
    elif code != 0:
        print(f"wmr_bringup: the single process exited with code {code}", file=sys.stderr)
        if quiet:
            print("".join(child.lines[-10:]), file=sys.stderr, end="")
    return 0 if code == 0 and not interrupted else 1


def compose(container: Container, scenario: Path, output: Path, timeout: float, extra: Sequence[Path] = ()) -> int:
    """The nodes of a run in ``container`` (the child of :func:`run_single_process`), run and
    stopped as :func:`run` runs and stops their processes; returns the exit code."""
    for name in START_ORDER:
        module = importlib.import_module(f"..nodes.{name}", __package__)
        container.add(getattr(module, NODE_CLASSES[name]),
                      ros_arguments(node_files(name, scenario, extra), _node_params(name, output)))
    plant, recorder = container.nodes[PLANT], container.nodes[RECORDER]

    def early() -> list[str]:
        # As in run: the recorder may finish cleanly before the plant; any other end is a failure.
        return [name for name, code in container.exit_codes().items()
                if name != PLANT and code is not None and not (name == RECORDER and code == 0)]

    failed: list[str] = []
    ended = container.spin_until(lambda: plant.done.done() or bool(early()), timeout)
    if not ended and not container.stop_requested:
        print(f"{REPORT_PREFIX}the run did not end within {timeout:g} s", file=sys.stderr)
        failed.append("timeout")
    failed += early()
    if plant.done.done() and not failed:
        container.spin_until(recorder.done.done, RECORDER_FINISH_TIMEOUT)
    # Nodes downstream first, the recorder last, so that it records their final messages.
    for name in (*(n for n in START_ORDER if n != RECORDER), RECORDER):
        container.stop(name, STOP_GRACE)
    codes = container.exit_codes()
    for name, code in codes.items():
        if code is None:
            print(f"{REPORT_PREFIX}{name} did not stop within {STOP_GRACE:g} s", file=sys.stderr)
        elif code != 0:
            print(f"{REPORT_PREFIX}{name} exited with code {code}", file=sys.stderr)
    complete = codes[PLANT] == 0 and not container.stop_requested
    return 0 if not failed and all(code == 0 for code in codes.values()) and complete else 1


def compose_main(argv: Sequence[str]) -> int:
    """The child of ``wmr_bringup --single-process``: ``SCENARIO OUTPUT [--timeout S] [--params-file F ...]
    [--executor events|single_threaded]``."""
    from ..nodes.runtime import EXECUTORS, run_container

    parser = argparse.ArgumentParser(prog="wmr_bringup --single-process")
    parser.add_argument("scenario", type=Path)
    parser.add_argument("output", type=Path)
    parser.add_argument("--timeout", type=float, default=900.0)
    parser.add_argument("--params-file", type=Path, action="append", default=[])
    # For benchmarks/bench_ros.py, which measures the choice of executor.
    parser.add_argument("--executor", choices=sorted(EXECUTORS), default="events")
    args = parser.parse_args(argv)
    return run_container(lambda container: compose(container, args.scenario, args.output, args.timeout,
                                                   args.params_file), args.executor)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wmr_bringup", description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", help="scenario name (config/scenarios/<name>.yaml) or path")
    parser.add_argument("--output", type=Path, help="bag directory (default: out/runs/<scenario>_<time>)")
    parser.add_argument("--domain-id", type=int, default=session_domain_id(),
                        help="ROS_DOMAIN_ID of this run (default: from the process id)")
    parser.add_argument("--timeout", type=float, default=900.0, help="wall-clock limit of the run, s")
    parser.add_argument("--params-file", type=Path, action="append", default=[],
                        help="extra params file passed to every node after the scenario")
    parser.add_argument("--quiet", action="store_true", help="do not echo the nodes' output")
    parser.add_argument("--single-process", action="store_true",
                        help="all nodes in one process and one executor, as a component container would run them")
    args = parser.parse_args(argv)
    try:
        scenario = scenario_path(args.scenario)
        for extra in args.params_file:
            if not extra.is_file():
                raise ParameterError(f"params file {extra} does not exist")
    except ParameterError as exc:
        print(f"wmr_bringup: {exc}", file=sys.stderr)
        return 2
    if not 0 <= args.domain_id <= 101:
        print("wmr_bringup: --domain-id must lie in 0..101", file=sys.stderr)
        return 2
    output = args.output or default_output(scenario)
    if output.exists():
        print(f"wmr_bringup: output {output} already exists", file=sys.stderr)
        return 2
    output.parent.mkdir(parents=True, exist_ok=True)
    try:
        if args.single_process:
            code = run_single_process(scenario, output, args.domain_id, args.timeout, args.params_file, args.quiet)
        else:
            code, _codes = run(scenario, output, args.domain_id, args.timeout, args.params_file, args.quiet)
    except LaunchError as exc:
        print(f"wmr_bringup: {exc}", file=sys.stderr)
        return 2
    print(f"bag: {output}")
    return code


if __name__ == "__main__":
    sys.exit(main())

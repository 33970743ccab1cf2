"""Starting the package's executables the way ``ros2 run`` would, on loopback-only DDS.

Used by ``wmr_bringup``, the benchmarks and the end-to-end tests, so that every process this
project starts gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a domain id of its own run.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from ..params.scenario import config_dir

PACKAGE = "wmr_slip_control"


class LaunchError(RuntimeError):
    """An executable that cannot be found or started."""


def session_domain_id() -> int:
    """A DDS domain id for this process's run: 1..100, from the pid, so that concurrent runs on
    one machine (tests, demos, benchmarks) do not hear each other."""
    return 1 + os.getpid() % 100


def loopback_profile() -> Path:
    """The Fast DDS profile that binds every socket to 127.0.0.1 (config/fastdds_localhost.xml)."""
    return config_dir() / "fastdds_localhost.xml"


def ros_environment(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a child process: loopback-only discovery and transports in ``domain_id``."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(loopback_profile())
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def find_executable(name: str) -> Path:
    """``lib/wmr_slip_control/<name>`` of a ROS install (what ``ros2 run`` runs), else the
    console script beside this interpreter or on PATH."""
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        candidate = Path(prefix) / "lib" / PACKAGE / name
        if candidate.is_file():
            return candidate
    beside = Path(sys.executable).parent / name
    if beside.is_file():
        return beside
    found = shutil.which(name)
    if found:
        return Path(found)
    raise LaunchError(f"executable {name!r} not found (is {PACKAGE} installed in this environment?)")


def ros_arguments(params_files: Sequence[Path], params: dict[str, str] | None = None) -> list[str]:
    """``--ros-args --params-file ... [-p name:=value ...]``: a node's command line, or the
    ``cli_args`` of a node created in-process."""
    arguments = ["--ros-args"]
    for path in params_files:
        arguments += ["--params-file", str(path)]
    for key, value in (params or {}).items():
        arguments += ["-p", f"{key}:={value}"]
    return arguments


def node_command(name: str, params_files: Sequence[Path], params: dict[str, str] | None = None) -> list[str]:
    """``<exe> --ros-args --params-file ... [-p name:=value ...]``."""
    return [str(find_executable(name)), *ros_arguments(params_files, params)]


@dataclass
class Child:
    """A started node process whose output is copied, line by line and prefixed, to ``sink``."""

    name: str
    process: subprocess.Popen
    lines: list[str] = field(default_factory=list)
    pump: threading.Thread | None = None

    @property
    def returncode(self) -> int | None:
        return self.process.poll()

    def interrupt(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()


def start(name: str, command: list[str], env: dict[str, str], sink: IO[str] | None) -> Child:
    """Start ``command`` in its own session (so a terminal's Ctrl-C reaches it only through us,
    in the order we choose)."""
    try:
        process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True, bufsize=1, start_new_session=True)
    except OSError as exc:
        raise LaunchError(f"cannot start {name}: {exc}") from exc
    child = Child(name, process)

    def pump() -> None:
        assert process.stdout is not None
        for line in process.stdout:
            child.lines.append(line)
            if sink is not None:
                sink.write(f"[{name}] {line}")
                sink.flush()

    child.pump = threading.Thread(target=pump, name=f"output-{name}", daemon=True)
    child.pump.start()
    return child


def stop_all(children: Sequence[Child], grace: float = 5.0) -> None:
    """SIGINT each running child in order, then SIGKILL whatever is left after ``grace`` s."""
    for child in children:
        child.interrupt()
    deadline = time.monotonic() + grace
    for child in children:
        remaining = max(0.0, deadline - time.monotonic())
        try:
            child.process.wait(timeout=remaining)
        except subprocess.TimeoutExpired:
            child.kill()
            child.process.wait()

"""Scenarios: the params files of a run, read into a core :class:`~..core.simulator.Scenario`.

A scenario file (``config/scenarios/*.yaml``) is an ordinary ROS params file with a section per
node. Node ``X`` of a run gets ``config/X.yaml`` and then the scenario file, exactly the two
``--params-file`` arguments ``wmr_bringup`` passes it, so the offline simulator and the ROS
nodes see the same values.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..core.evaluation import change_windows
from ..core.metrics import Window, join_episodes
from ..core.simulator import Scenario
from ..core.slip import SlipField
from ..core.timebase import seconds_to_ns
from .files import node_overrides
from .schemas import (
    REFERENCE_GENERATOR,
    SKID_STEER_SIM,
    SLIP_OBSERVER,
    TRACKER,
    controller_spec,
    observer_config,
    plant_config,
    slip_field,
    trajectory_spec,
)
from .spec import NodeSchema, ParameterError

PACKAGE = "wmr_slip_control"
SIMULATED_NODES = (REFERENCE_GENERATOR, SLIP_OBSERVER, TRACKER, SKID_STEER_SIM)


def config_dir() -> Path:
    """The package's ``config/``: the source tree's, or ``share/wmr_slip_control/config`` of an
    install (colcon or pip)."""
    source = Path(__file__).resolve().parents[2] / "config"
    if (source / "scenarios").is_dir():
        return source
    for prefix in (Path(sys.prefix), *map(Path, _ament_prefixes())):
        installed = prefix / "share" / PACKAGE / "config"
        if installed.is_dir():
            return installed
    raise ParameterError(f"cannot find the {PACKAGE} config directory (looked beside the sources and in share/)")


def _ament_prefixes() -> list[str]:
    return [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def scenario_path(name_or_path: str) -> Path:
    """A scenario given as a path, or by name (``paper_circle``) from ``config/scenarios``."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml"):
        if not candidate.is_file():
            raise ParameterError(f"scenario file {candidate} does not exist")
        return candidate
    named = config_dir() / "scenarios" / f"{name_or_path}.yaml"
    if not named.is_file():
        available = ", ".join(sorted(p.stem for p in (config_dir() / "scenarios").glob("*.yaml")))
        raise ParameterError(f"unknown scenario {name_or_path!r}; available: {available}")
    return named


def node_files(node: str, scenario: Path | None, extra: Sequence[Path] = ()) -> list[Path]:
    """The ``--params-file`` list of ``node`` in a run of ``scenario`` (or with ``extra`` alone)."""
    return [config_dir() / f"{node}.yaml", *([scenario] if scenario is not None else []), *extra]


ROS_BUILTIN_PARAMETERS = ("use_sim_time", "start_type_description_service")
"""Parameters every rclpy node has; they mean nothing offline."""
QOS_OVERRIDES_PREFIX = "qos_overrides."
"""ROS's standard QoS parameters, which a node declares when it creates its endpoints."""


def node_values(schema: NodeSchema, scenario: Path | None, extra: Sequence[Path] = (),
                values: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The resolved parameters of ``schema.node`` in a run of ``scenario`` (``None``: the package
    default file, then ``extra``), then ``values`` (dotted name -> value, as if from one more file)."""
    files = node_files(schema.node, scenario, extra)
    overrides = {name: value for name, value in node_overrides(files, schema.node).items()
                 if name not in ROS_BUILTIN_PARAMETERS and not name.startswith(QOS_OVERRIDES_PREFIX)}
    overrides.update(values or {})
    source = ", ".join([*map(str, files), *(["in-memory overrides"] if values else [])])
    return schema.resolve(overrides, source=source)


def default_windows(field: SlipField, duration: float) -> tuple[Window, ...]:
    """The windows (:func:`~..core.evaluation.change_windows`) of the changes the slip schedule
    makes within ``duration``. A run's windows follow its true slip (``wmr_paper`` and
    ``wmr_evaluate`` take them from it); these are the same as long as no oil patch adds changes
    that depend on the robot's path."""
    schedule = field.schedule
    changes = [(step.time, step.time) for step in schedule.steps]
    if schedule.perturbation is not None:
        changes.append((schedule.perturbation.start, schedule.perturbation.end))
    return change_windows(0.0, duration, join_episodes(sorted(changes)))


def load_scenario(name_or_path: str, extra: Sequence[Path] = (),
                  overrides: Mapping[str, Mapping[str, Any]] | None = None) -> Scenario:
    """Read a scenario (by name or path) the way a ROS run of it would see its parameters;
    ``overrides`` (node -> dotted name -> value, e.g. a sweep's run) come after every file and
    are checked exactly like a file's values.

    Raises:
        ParameterError: with a one-line message naming the node and parameter at fault.
    """
    path = scenario_path(name_or_path)
    overrides = overrides or {}
    unknown = sorted(set(overrides) - {schema.node for schema in SIMULATED_NODES})
    if unknown:
        raise ParameterError(f"unknown node {unknown[0]!r} in overrides; expected one of "
                             + ", ".join(schema.node for schema in SIMULATED_NODES))
    values = {schema.node: node_values(schema, path, extra, overrides.get(schema.node))
              for schema in SIMULATED_NODES}
    sim = values[SKID_STEER_SIM.node]
    field = slip_field(sim)
    try:
        return Scenario(
            name=path.stem,
            trajectory=trajectory_spec(values[REFERENCE_GENERATOR.node]),
            plant=plant_config(sim),
            slip=field,
            observer=observer_config(values[SLIP_OBSERVER.node]),
            controller=controller_spec(values[TRACKER.node]),
            control_period_ns=seconds_to_ns(sim["control_period"]),
            duration_ns=seconds_to_ns(sim["duration"]),
            windows=default_windows(field, sim["duration"]),
        )
    except ValueError as exc:
        raise ParameterError(f"scenario {path.stem}: {exc}") from exc

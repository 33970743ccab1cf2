"""Sweep specifications: which runs a sweep makes, deterministically from the spec and its seed.

A spec is a YAML file (docs/sweeps.md)::

    base: paper_circle            # a scenario name or file (relative to the spec's directory)
    runs: 40                      # random draws, made once and shared by every grid point
    seed: 11
    overrides:                    # fixed values of every run (optional)
      skid_steer_sim.duration: 25.0  # past the paper circle's slip onset at 20 s
    parameters:                   # node.parameter path -> how it varies
      skid_steer_sim.initial_pose.yaw: {uniform: [1.0, 3.0]}
      tracker.slip_compensation: {values: [true, false]}     # a grid axis
    metric: after_onset.x_e.rmse  # the metric of the summary's ranking and heat map (optional)

Run ``k`` is grid point ``k // runs`` with draw ``k % runs``. The draws depend on the seed and
the spec only, never on how the runs are split into chunks or where they execute. Every value is
checked against the node's parameter schema (:mod:`..params.schemas`), and every run's values
together, before anything runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..core.gains import GAIN_PRESETS
from ..core.simulator import Scenario
from ..params.files import read_params_file
from ..params.scenario import SIMULATED_NODES, load_scenario, node_files, node_values, scenario_path
from ..params.schemas import SCHEMAS
from ..params.spec import ParameterError, ParamSpec
from .backends import is_metric_name

RANDOM_DISTRIBUTIONS = ("uniform", "loguniform", "normal", "lhs")
GRID = "values"
SPEC_KEYS = ("base", "runs", "seed", "overrides", "parameters", "metric")
MAX_RUNS = 10_000_000
NUMERIC_KINDS = ("float", "int", "float_list", "int_list")
GAIN_PREFIX = "gains."


class SpecError(ValueError):
    """A sweep spec that cannot run; the message is one line and names the key at fault."""


@dataclass(frozen=True)
class Axis:
    """One swept parameter.

    Attributes:
        path: ``node.parameter`` as written in the spec.
        distribution: one of :data:`RANDOM_DISTRIBUTIONS` or ``values`` (a grid axis).
        args: ``(low, high)`` for uniform, loguniform and lhs; ``(mean, std)`` for normal; the
            values of a grid axis.
    """

    path: str
    node: str
    name: str
    distribution: str
    args: tuple[Any, ...]

    @property
    def is_grid(self) -> bool:
        return self.distribution == GRID


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, checked spec. ``draws`` holds each random axis's values, one per draw."""

    source: Path
    base: Path
    runs: int
    seed: int
    overrides: dict[str, dict[str, Any]]
    axes: tuple[Axis, ...]
    metric: str | None
    draws: dict[str, list[Any]] = field(repr=False)
    base_lists: dict[str, int] = field(repr=False)

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.is_grid)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.is_grid)

    @property
    def grid_size(self) -> int:
        return math.prod(len(a.args) for a in self.grid_axes)

    @property
    def total(self) -> int:
        return self.grid_size * self.runs

    def grid_point(self, index: int) -> dict[str, Any]:
        """Grid axis path -> value at grid point ``index``; the last axis varies fastest, as in
        :func:`itertools.product`."""
        digits = {}
        for axis in reversed(self.grid_axes):
            index, digit = divmod(index, len(axis.args))
            digits[axis.path] = digit
        # In the spec's order, which the summary's columns follow.
        return {axis.path: axis.args[digits[axis.path]] for axis in self.grid_axes}

    def run_parameters(self, run: int) -> dict[str, Any]:
        """Swept path -> value of run ``run`` (as written: a scalar even for a list parameter)."""
        if not 0 <= run < self.total:
            raise SpecError(f"run {run} does not exist; this sweep has runs 0..{self.total - 1}")
        values = self.grid_point(run // self.runs)
        values.update({a.path: self.draws[a.path][run % self.runs] for a in self.random_axes})
        return {a.path: values[a.path] for a in self.axes}

    def run_overrides(self, run: int) -> dict[str, dict[str, Any]]:
        """node -> parameter -> value of run ``run``: the fixed overrides, then its swept values."""
        merged = {node: dict(values) for node, values in self.overrides.items()}
        for axis in self.axes:
            merged.setdefault(axis.node, {})[axis.name] = self._as_parameter(axis, self.run_parameters(run)[axis.path])
        return merged

    def scenario(self, run: int) -> Scenario:
        """Run ``run`` as a core scenario, named ``<base>_run_<k>``.

        Raises:
            SpecError: the run's values break a check that involves several parameters.
        """
        try:
            scenario = load_scenario(str(self.base), overrides=self.run_overrides(run))
        except ParameterError as exc:
            raise SpecError(f"run {run}: {exc}") from exc
        return dataclasses.replace(scenario, name=f"{self.base.stem}_run_{run}")

    def fingerprint(self) -> str:
        """Changes with anything that changes a run: the spec's values, the base file's text and
        the node defaults' (``config/<node>.yaml``, which the base's values are laid over)."""
        defaults = {schema.node: node_files(schema.node, None)[0].read_text(encoding="utf-8")
                    for schema in SIMULATED_NODES}
        document = {"base": str(self.base), "base_text": self.base.read_text(encoding="utf-8"), "defaults": defaults,
                    "runs": self.runs, "seed": self.seed, "overrides": self.overrides,
                    "axes": [[a.path, a.distribution, list(a.args)] for a in self.axes]}
        return hashlib.sha256(json.dumps(document, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def _as_parameter(self, axis: Axis, value: Any) -> Any:
        # A scalar for a list parameter sets every element of the base scenario's list.
        if axis.path in self.base_lists and not isinstance(value, (list, tuple)):
            return [value] * self.base_lists[axis.path]
        return value


def load_spec(path: Path) -> SweepSpec:
    """Read and check a spec file.

    Raises:
        SpecError: one line naming the file and the key at fault.
    """
    try:
        document = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SpecError(f"cannot read sweep spec {path}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise SpecError(f"sweep spec {path} is not UTF-8 text (byte {exc.start})") from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise SpecError(f"sweep spec {path} is not valid YAML"
                        + (f" (line {mark.line + 1})" if mark is not None else "")) from exc
    try:
        return parse_spec(document, path)
    except (SpecError, ParameterError) as exc:
        raise SpecError(f"sweep spec {path}: {exc}") from exc


def parse_spec(document: Any, source: Path) -> SweepSpec:
    """Check a spec's parsed YAML (``source`` for relative base files and messages)."""
    if not isinstance(document, Mapping):
        raise SpecError("expected a mapping with base, runs, seed and parameters")
    unknown = sorted(set(map(str, document)) - set(SPEC_KEYS))
    if unknown:
        raise SpecError(f"unknown key {unknown[0]!r}; expected {', '.join(SPEC_KEYS)}")
    if "base" not in document or not isinstance(document["base"], str) or not document["base"]:
        raise SpecError("base: expected a scenario name or file")
    base = _base_path(document["base"], source)
    runs = _integer(document, "runs", 1, 1, MAX_RUNS)
    seed = _integer(document, "seed", 0, 0, 2**63 - 1)
    overrides: dict[str, dict[str, Any]] = {}
    for key, value in _mapping(document, "overrides").items():
        node, name, _spec = _parameter(str(key))
        overrides.setdefault(node, {})[name] = value
    raw_axes = _mapping(document, "parameters")
    axes = tuple(_axis(str(key), value) for key, value in raw_axes.items())
    for axis in axes:
        if axis.name in overrides.get(axis.node, {}):
            raise SpecError(f"{axis.path} is both swept and in overrides")
    if runs > 1 and not any(not a.is_grid for a in axes):
        raise SpecError(f"runs: {runs} draws need a random parameter (uniform, loguniform, normal or lhs); "
                        "without one every draw would be the same run")
    _imply_custom_gains(axes, overrides, base)
    # The lists' lengths with the first grid point's whole lists in place: overrides that set
    # lists of another length than the base's agree with the swept ones, not with the base alone.
    first = {node: dict(values) for node, values in overrides.items()}
    for axis in axes:
        if axis.is_grid and isinstance(axis.args[0], list):
            first.setdefault(axis.node, {})[axis.name] = axis.args[0]
    base_values = {schema.node: node_values(schema, base, (), first.get(schema.node)) for schema in SIMULATED_NODES}
    base_lists = {}
    for axis in axes:
        spec = SCHEMAS[axis.node].by_name[axis.name]
        if spec.kind.endswith("_list"):
            base_lists[axis.path] = len(base_values[axis.node][axis.name])
    draws = _draw(axes, runs, seed)
    spec = SweepSpec(source, base, runs, seed, overrides, axes,
                     document.get("metric") if isinstance(document.get("metric"), str) else None, draws, base_lists)
    if "metric" in document and (spec.metric is None or not is_metric_name(spec.metric)):
        raise SpecError(f"metric: {document['metric']!r} is not a metric column; expected a name such as "
                        "after_onset.x_e.rmse (docs/sweeps.md lists them)")
    for axis in axes:
        _check_values(spec, axis)
    # Every value is in range; the checks across parameters (list lengths, a plant that takes no
    # injected slip) need each run's values together. Building every run's scenario costs about
    # a millisecond a run (a tenth of simulating one), so that no sweep stops halfway.
    for run in range(spec.total):
        spec.scenario(run)
    return spec


def _base_path(base: str, source: Path) -> Path:
    beside = source.parent / base
    if Path(base).suffix in (".yaml", ".yml") and not Path(base).is_absolute() and beside.is_file():
        return beside
    try:
        return scenario_path(base)
    except ParameterError as exc:
        raise SpecError(f"base: {exc}") from exc


def _integer(document: Mapping[str, Any], key: str, default: int, low: int, high: int) -> int:
    value = document.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise SpecError(f"{key}: expected an integer in {low}..{high}, got {value!r}")
    return value


def _mapping(document: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    value = document.get(key) or {}
    if not isinstance(value, Mapping):
        raise SpecError(f"{key}: expected a mapping of node.parameter paths")
    return value


def _parameter(path: str) -> tuple[str, str, ParamSpec]:
    node, _, name = path.partition(".")
    nodes = [schema.node for schema in SIMULATED_NODES]
    if node not in nodes or not name:
        raise SpecError(f"{path!r}: expected node.parameter with a node of {', '.join(nodes)}")
    schema = SCHEMAS[node]
    if name not in schema.by_name:
        raise SpecError(f"{path!r}: {node}: {schema.unknown(name)}")
    return node, name, schema.by_name[name]


def _axis(path: str, value: Any) -> Axis:
    node, name, spec = _parameter(path)
    if not isinstance(value, Mapping) or len(value) != 1:
        raise SpecError(f"{path}: expected one of {{values: [...]}}, "
                        + ", ".join(f"{{{d}: [a, b]}}" for d in RANDOM_DISTRIBUTIONS))
    distribution, args = next(iter(value.items()))
    if distribution == GRID:
        if not isinstance(args, list) or not args:
            raise SpecError(f"{path}: values: expected a non-empty list")
        return Axis(path, node, name, GRID, tuple(args))
    if distribution not in RANDOM_DISTRIBUTIONS:
        raise SpecError(f"{path}: unknown distribution {distribution!r}; expected values, "
                        + ", ".join(RANDOM_DISTRIBUTIONS))
    if spec.kind not in NUMERIC_KINDS:
        raise SpecError(f"{path}: {distribution} needs a numeric parameter; {name} is {spec.kind}, use values")
    if (not isinstance(args, list) or len(args) != 2
            or not all(isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a) for a in args)):
        raise SpecError(f"{path}: {distribution}: expected two finite numbers, got {args!r}")
    a, b = float(args[0]), float(args[1])
    if distribution == "normal":
        if spec.kind.startswith("int"):
            raise SpecError(f"{path}: normal needs a float parameter; use uniform or lhs for an integer")
        if not b > 0.0:
            raise SpecError(f"{path}: normal: the standard deviation must be > 0, got {args[1]!r}")
    elif not a < b:
        raise SpecError(f"{path}: {distribution}: expected [low, high] with low < high, got {args!r}")
    elif distribution == "loguniform" and not a > 0.0:
        raise SpecError(f"{path}: loguniform: low must be > 0, got {args[0]!r}")
    if distribution == "loguniform" and spec.kind.startswith("int"):
        raise SpecError(f"{path}: loguniform needs a float parameter")
    if spec.kind.startswith("int") and not (a.is_integer() and b.is_integer()):
        # Rounding bounds such as [0.5, 0.9] would give draws outside them, or none at all.
        raise SpecError(f"{path}: {distribution}: {name} is an integer; expected integer bounds, got {args!r}")
    return Axis(path, node, name, distribution, (a, b))


def _imply_custom_gains(axes: Sequence[Axis], overrides: dict[str, dict[str, Any]], base: Path) -> None:
    """Swept sliding-mode gains only act with ``gains.preset: custom``: a base on a named preset
    gets custom, with the preset's values for the gains that are not swept."""
    if not any(a.node == "tracker" and a.name.startswith(GAIN_PREFIX) and a.name != "gains.preset" for a in axes):
        return
    tracker = overrides.setdefault("tracker", {})
    if "gains.preset" in {a.name for a in axes}:
        raise SpecError("tracker.gains.preset cannot be swept together with single gains")
    preset = tracker.get("gains.preset") or node_values(SCHEMAS["tracker"], base, (), tracker)["gains.preset"]
    if preset in GAIN_PRESETS:
        tracker["gains.preset"] = "custom"
        for name, value in vars(GAIN_PRESETS[preset]).items():
            tracker.setdefault(GAIN_PREFIX + name, value)


def _draw(axes: Sequence[Axis], runs: int, seed: int) -> dict[str, list[Any]]:
    """One value per draw for each random axis, in the spec's order from one generator. The
    ``lhs`` axes together form one Latin hypercube: each splits its range into ``runs`` strata
    and every stratum holds exactly one draw."""
    rng = np.random.default_rng(seed)
    draws: dict[str, list[Any]] = {}
    for axis in axes:
        if axis.is_grid:
            continue
        integer = SCHEMAS[axis.node].by_name[axis.name].kind.startswith("int")
        a, b = axis.args
        if axis.distribution == "lhs":
            unit = (rng.permutation(runs) + rng.random(runs)) / runs
            values = (np.floor(a + unit * (b - a + 1)).clip(a, b) if integer else a + unit * (b - a))
        elif axis.distribution == "uniform":
            values = rng.integers(int(a), int(b), endpoint=True, size=runs) if integer else rng.uniform(a, b, runs)
        elif axis.distribution == "loguniform":
            values = np.exp(rng.uniform(math.log(a), math.log(b), runs))
        else:
            values = rng.normal(a, b, runs)
        draws[axis.path] = [int(v) for v in values] if integer else [float(v) for v in values]
    return draws


def _check_values(spec: SweepSpec, axis: Axis) -> None:
    param = SCHEMAS[axis.node].by_name[axis.name]
    values = list(axis.args) if axis.is_grid else spec.draws[axis.path]
    if axis.path in spec.base_lists and spec.base_lists[axis.path] == 0 and not all(
            isinstance(v, list) for v in values):
        raise SpecError(f"{axis.path}: the base scenario's list is empty, so a single value has nothing to set; "
                        "give whole lists under values")
    for index, value in enumerate(values):
        problem = param.check(param.coerce(spec._as_parameter(axis, value)))
        if problem:
            where = f"value {value!r}" if axis.is_grid else f"draw {index} ({value!r})"
            raise SpecError(f"{axis.path}: {where}: {problem}")


def export_run(spec: SweepSpec, run: int, path: Path) -> Path:
    """Write run ``run`` as a scenario file: the base scenario's sections with the run's values
    in its node sections. ``wmr_bringup`` and :func:`~..params.scenario.load_scenario` take it."""
    overrides = spec.run_overrides(run)
    sections = read_params_file(spec.base)
    for node, values in overrides.items():
        # The node's own section that comes last wins over the others (files.node_overrides).
        own = [name for name in sections if name in (node, "/" + node)]
        sections.setdefault(own[-1] if own else node, {}).update(values)
    document = {name: {"ros__parameters": _nested(values)} for name, values in sections.items()}
    header = [f"# Run {run} of the sweep {spec.source} (base {spec.base.stem}, seed {spec.seed}).",
              "# Swept: " + ", ".join(f"{k} = {v!r}" for k, v in spec.run_parameters(run).items()),
              f"# Rerun: wmr_bringup {path} --output BAG, then wmr_evaluate BAG"]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(header) + "\n" + yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
    return path


def _nested(flat: Mapping[str, Any]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for name, value in flat.items():
        *parents, leaf = name.split(".")
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree

"""Reading ROS 2 params files without ROS, the way ``--params-file`` applies them.

A params file maps node names to ``ros__parameters``; nested mappings are dotted names::

    tracker:
      ros__parameters:
        limits:
          max_wheel_speed: 80.0      # -> "limits.max_wheel_speed"

For one node, the sections that apply are ``/**`` (or ``**``) and the node's own name (with
or without a leading ``/``). As in rcl, values are kept per section name in the order in which
each name first appears (over all files); a later value under the same name replaces an earlier
one; then the matching sections are applied in that order. So a later file wins over an earlier
one, and a wildcard section does not lose to a node section merely for being a wildcard.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from .spec import ParameterError

WILDCARDS = ("/**", "**")


def _flatten(prefix: str, tree: Mapping[str, Any], out: dict[str, Any], source: str) -> None:
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            _flatten(name + ".", value, out, source)
        else:
            out[name] = value


SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's safe loader where PyYAML was built with it: the same documents as the pure-Python
one at a tenth of the cost, which a sweep that loads a scenario per run feels."""


def read_params_file(path: Path) -> dict[str, dict[str, Any]]:
    """Node section name -> flat {dotted name: value} for one file (the caller's own copy).

    A file is parsed once while it stays as it is (same inode, size and modification time): a sweep
    builds a scenario per run from the same node defaults and base scenario, and parsing them
    was nine tenths of building one.

    Raises:
        ParameterError: unreadable file, or not in the params-file layout.
    """
    try:
        status = path.stat()
    except OSError as exc:
        raise ParameterError(f"cannot read params file {path}: {exc.strerror}") from exc
    sections = _parsed_params_file(path, status.st_mtime_ns, status.st_size, status.st_ino)
    return {name: copy.deepcopy(values) for name, values in sections.items()}


@functools.lru_cache(maxsize=64)
def _parsed_params_file(path: Path, _mtime_ns: int, _size: int, _inode: int) -> dict[str, dict[str, Any]]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(f"cannot read params file {path}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ParameterError(f"params file {path} is not UTF-8 text (byte {exc.start})") from exc
    try:
        document = yaml.load(text, Loader=SAFE_LOADER)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ParameterError(f"params file {path} is not valid YAML{where}") from exc
    if document is None:
        return {}
    if not isinstance(document, Mapping):
        raise ParameterError(f"params file {path}: expected node names at the top level")
    sections: dict[str, dict[str, Any]] = {}
    for node, body in document.items():
        if not isinstance(body, Mapping) or "ros__parameters" not in body:
            raise ParameterError(f"params file {path}: section {node!r} has no ros__parameters")
        params = body["ros__parameters"]
        flat: dict[str, Any] = {}
        if params:
            if not isinstance(params, Mapping):
                raise ParameterError(f"params file {path}: {node}.ros__parameters must be a mapping")
            _flatten("", params, flat, str(path))
        sections[str(node)] = flat
    return sections


def node_overrides(paths: Sequence[Path], node: str) -> dict[str, Any]:
    """The parameter values ``--params-file path ...`` would give node ``node``.

    Section names are kept as written: rcl treats ``tracker`` and ``/tracker`` (and ``**`` and
    ``/**``) as different entries, each placed where it first appears.
    """
    sections: dict[str, dict[str, Any]] = {}
    for path in paths:
        for name, values in read_params_file(path).items():
            sections.setdefault(name, {}).update(values)
    matching = (*WILDCARDS, node, "/" + node)
    merged: dict[str, Any] = {}
    for name, values in sections.items():
        if name in matching:
            merged.update(values)
    return merged

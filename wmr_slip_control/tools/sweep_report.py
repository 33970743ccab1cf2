"""A sweep's outputs from its rows: ``results.csv``, ``results.parquet``, ``summary.md`` and figures
(a heat map for a two-axis grid; distributions and worst cases for random draws)."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .backends import Row
from .sweep_spec import SweepSpec

KEY_METRICS = (
    "transient.x_e.adjust_time", "transient.y_e.adjust_time", "transient.theta_e.adjust_time",
    "after_onset.x_e.rmse", "after_onset.y_e.rmse", "after_onset.theta_e.rmse",
    "after_onset.s_L.rmse", "after_onset.s_R.rmse", "whole.x_e.rmse", "whole.theta_e.rmse",
    "chattering_index.left", "chattering_index.right", "saturated_share",
)
"""The summary's metrics, where a run has them: the paper's adjust times, RMSE after the slip
onset, slip-estimate error, chattering and saturation."""
DEFAULT_RANKING = ("after_onset.x_e.rmse", "whole.x_e.rmse")
WORST_CASES = 5


def columns_of(rows: Sequence[Row]) -> list[str]:
    """Every column of ``rows`` in the order it first appears."""
    names: dict[str, None] = {}
    for row in rows:
        names.update(dict.fromkeys(row))
    return list(names)


def ranking_metric(spec: SweepSpec, columns: Sequence[str]) -> str | None:
    if spec.metric is not None:
        return spec.metric
    return next((name for name in DEFAULT_RANKING if name in columns), None)


def _number(value: Any) -> float:
    if value is None or isinstance(value, (str, bool)):
        return math.nan
    return float(value)


def write_outputs(spec: SweepSpec, rows_by_run: Mapping[int, Row], directory: Path, complete: bool) -> list[Path]:
    rows = [rows_by_run[k] for k in sorted(rows_by_run)]
    if not rows:
        return []
    columns = columns_of(rows)
    written = [write_csv(rows, columns, directory / "results.csv"), write_parquet(rows, columns,
                                                                                  directory / "results.parquet")]
    metric = ranking_metric(spec, columns)
    figures = write_figures(spec, rows, metric, directory / "figures")
    summary = directory / "summary.md"
    summary.write_text("\n".join(summary_lines(spec, rows, columns, metric, complete, figures, directory)) + "\n")
    return [*written, summary, *figures]


def write_csv(rows: Sequence[Row], columns: Sequence[str], path: Path) -> Path:
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(columns)
        for row in rows:
            writer.writerow(["" if row.get(c) is None else row[c] for c in columns])
    return path


def write_parquet(rows: Sequence[Row], columns: Sequence[str], path: Path) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {}
    for name in columns:
        values = [row.get(name) for row in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds <= {int, float} and float in kinds:
            values = [None if v is None else float(v) for v in values]
        arrays[name] = pa.array(values)
    pq.write_table(pa.table(arrays), path)
    return path


def summary_lines(spec: SweepSpec, rows: Sequence[Row], columns: Sequence[str], metric: str | None,
                  complete: bool, figures: Sequence[Path], directory: Path) -> list[str]:
    diverged = [r for r in rows if r.get("diverged")]
    lines = [f"# Sweep of {spec.base.stem} ({spec.source})", "",
             f"- runs: {len(rows)} of {spec.total}"
             + ("" if complete else " (incomplete: rerun the command to resume)"),
             "- grid: " + (" x ".join(f"{a.path} ({len(a.args)})" for a in spec.grid_axes) or "none")
             + f"; draws per grid point: {spec.runs}, seed {spec.seed}",
             "- random: " + (", ".join(f"{a.path} {a.distribution}{list(a.args)}" for a in spec.random_axes)
                             or "none"),
             f"- diverged: {len(diverged)}; some command at a limit: {sum(bool(r.get('saturated')) for r in rows)}",
             ""]
    present = [m for m in KEY_METRICS if m in columns]
    if present:
        lines += ["| metric | mean | median | p95 | max | runs |", "|---|---|---|---|---|---|"]
        for name in present:
            values = np.array([_number(r.get(name)) for r in rows if not r.get("diverged")])
            finite = values[np.isfinite(values)]
            if finite.size:
                lines.append(f"| {name} | {finite.mean():.4g} | {np.median(finite):.4g} | "
                             f"{np.percentile(finite, 95):.4g} | {finite.max():.4g} | {finite.size} |")
            else:
                lines.append(f"| {name} | n/s | n/s | n/s | n/s | 0 |")
        lines += ["", "n/s: no run settled (adjust times) or no run has the window."]
    if spec.grid_axes and present:
        shown = list(dict.fromkeys([*([metric] if metric else []), *present[:4], "saturated_share"]))
        shown = [m for m in shown if m in columns]
        lines += ["", "## Per grid point (mean over its draws)", "",
                  "| " + " | ".join(a.path for a in spec.grid_axes) + " | diverged | " + " | ".join(shown) + " |",
                  "|---" * (len(spec.grid_axes) + 1 + len(shown)) + "|"]
        for index in range(spec.grid_size):
            point = {path: _cell(value) for path, value in spec.grid_point(index).items()}
            members = [r for r in rows if all(r.get(path) == value for path, value in point.items())]
            ok = [r for r in members if not r.get("diverged")]
            means = []
            for name in shown:
                finite = [v for v in (_number(r.get(name)) for r in ok) if math.isfinite(v)]
                means.append(f"{np.mean(finite):.4g}" if finite else "n/s")
            lines.append("| " + " | ".join(str(v) for v in spec.grid_point(index).values()) + f" | "
                         f"{len(members) - len(ok)}/{len(members)} | " + " | ".join(means) + " |")
    if metric is not None and metric not in columns:
        lines += ["", f"No run has {metric}: its window does not occur in these runs (after_onset needs a "
                  "slip change before the run ends)."]
    elif diverged and metric is None:
        lines += ["", "## Diverged runs", "", "| run | " + " | ".join(a.path for a in spec.axes) + " | failure |",
                  "|---" * (len(spec.axes) + 2) + "|"]
        lines += [f"| {row['run']} | " + " | ".join(str(row.get(a.path)) for a in spec.axes)
                  + f" | {row.get('failure')} |" for row in diverged[:WORST_CASES]]
    if metric is not None:
        worst = [r for r in rows if r.get("diverged")] + sorted(
            (r for r in rows if not r.get("diverged") and math.isfinite(_number(r.get(metric)))),
            key=lambda r: -_number(r.get(metric)))
        lines += ["", f"## Worst runs by {metric}", "", "| run | " + " | ".join(a.path for a in spec.axes)
                  + f" | {metric} | diverged |", "|---" * (len(spec.axes) + 3) + "|"]
        for row in worst[:WORST_CASES]:
            lines.append(f"| {row['run']} | " + " | ".join(str(row.get(a.path)) for a in spec.axes)
                         + f" | {_number(row.get(metric)):.4g} | {row.get('failure') or 'no'} |")
        if worst:
            lines += ["", f"Look at one: `wmr_sweep {spec.source} --output {directory} --export-run "
                      f"{worst[0]['run']}`, then `wmr_bringup {directory}/runs/run_{worst[0]['run']}.yaml "
                      "--output BAG` and `wmr_evaluate BAG`."]
    if figures:
        lines += ["", "Figures: " + ", ".join(f"[{p.name}](figures/{p.name})" for p in figures)]
    return lines


def write_figures(spec: SweepSpec, rows: Sequence[Row], metric: str | None, directory: Path) -> list[Path]:
    if metric is None:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    written = []
    grid = spec.grid_axes
    if len(grid) == 2:
        a, b = grid
        table = np.full((len(a.args), len(b.args)), np.nan)
        for i, va in enumerate(a.args):
            for j, vb in enumerate(b.args):
                values = [_number(r.get(metric)) for r in rows
                          if r.get(a.path) == _cell(va) and r.get(b.path) == _cell(vb) and not r.get("diverged")]
                finite = [v for v in values if math.isfinite(v)]
                if finite:
                    table[i, j] = float(np.mean(finite))
        fig, ax = plt.subplots(figsize=(6, 4.5))
        image = ax.imshow(table, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(b.args)), [str(v) for v in b.args])
        ax.set_yticks(range(len(a.args)), [str(v) for v in a.args])
        ax.set_xlabel(b.path)
        ax.set_ylabel(a.path)
        fig.colorbar(image, ax=ax, label=metric + (f" (mean of {spec.runs} draws)" if spec.runs > 1 else ""))
        ax.set_title(f"{spec.base.stem}: {metric}")
        written.append(_save(fig, directory / "heatmap.png"))
    if spec.random_axes:
        present = [m for m in KEY_METRICS if any(math.isfinite(_number(r.get(m))) for r in rows)][:6]
        if present:
            fig, axes = plt.subplots(1, len(present), figsize=(3.2 * len(present), 3), squeeze=False)
            for ax, name in zip(axes[0], present):
                values = [v for v in (_number(r.get(name)) for r in rows) if math.isfinite(v)]
                ax.hist(values, bins=min(30, max(5, len(values) // 3)))
                ax.set_title(name, fontsize=8)
            fig.suptitle(f"{spec.base.stem}: distributions over {len(rows)} runs")
            written.append(_save(fig, directory / "distributions.png"))
        fig, axes = plt.subplots(1, len(spec.random_axes), figsize=(max(6.0, 4.0 * len(spec.random_axes)), 3.8),
                                 squeeze=False)
        ok = [r for r in rows if not r.get("diverged") and math.isfinite(_number(r.get(metric)))]
        worst = sorted(ok, key=lambda r: -_number(r.get(metric)))[:WORST_CASES]
        for ax, axis in zip(axes[0], spec.random_axes):
            # Coloured by grid point, so that the draws of each point read as one curve.
            ax.scatter([_number(r.get(axis.path)) for r in ok], [_number(r.get(metric)) for r in ok], s=8,
                       c=[int(r["run"]) // spec.runs for r in ok], cmap="tab10", vmin=0, vmax=9)
            for r in worst:
                ax.annotate(str(r["run"]), (_number(r.get(axis.path)), _number(r.get(metric))), color="red",
                            fontsize=7)
            for r in rows:
                if r.get("diverged"):
                    ax.axvline(_number(r.get(axis.path)), color="red", alpha=0.3)
            ax.set_xlabel(axis.path)
            ax.set_ylabel(metric)
        fig.suptitle("worst cases (labelled: run; colour: grid point; red lines: diverged)", fontsize=9)
        written.append(_save(fig, directory / "worst_cases.png"))
    return written


def _cell(value: Any) -> Any:
    # Grid values as the rows hold them (lists as JSON text, see sweep.with_parameters).
    return json.dumps(value) if isinstance(value, (list, dict)) else value


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)
    return path

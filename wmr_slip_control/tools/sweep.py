"""``wmr_sweep SPEC.yaml --output DIR``: many closed-loop runs of one scenario, their metrics in a table.

The spec (docs/sweeps.md) names a base scenario and the parameters that vary: grid axes, and
random or Latin-hypercube draws shared by every grid point. Each run is simulated offline and
evaluated like ``wmr_evaluate`` evaluates a bag. ``DIR`` gets ``results.csv`` and
``results.parquet`` (one row per run), ``summary.md`` and ``figures/``.

Finished runs are appended to ``DIR/rows.jsonl`` as they come, so an interrupt (Ctrl-C) keeps
them and the same command resumes where it stopped; SIGTERM stops it the same way. ``--export-run
K`` writes run K as a scenario file (``DIR/runs/run_K.yaml``) that ``wmr_bringup`` runs as swept.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TextIO

from .backends import BACKENDS, BackendError, Row, RunItem, chunked, open_backend
from .interrupts import run_interruptible
from .sweep_spec import SpecError, SweepSpec, export_run, load_spec

ROWS_FILE = "rows.jsonl"
STATE_FILE = "sweep.json"
PLAIN_PROGRESS_INTERVAL = 10.0
"""Seconds between progress lines when the output is not a terminal."""
MAX_CHUNK = 256
"""Runs per chunk at most. A chunk is one vectorised batch, whose cost per run falls with its size
(the paper's circle, 40 s: 67 ms a run in chunks of 32, 17 ms in chunks of 256, 1.8 s alone),
and the runs an interrupt can lose."""


class SweepStore:
    """The finished rows of a sweep in ``DIR``, appended one JSON line each as they arrive.

    Raises:
        SpecError: for a directory that is not this spec's sweep (another spec's, rows without
            the state file, rows that are not this sweep's), or that cannot be written.
    """

    def __init__(self, directory: Path, spec: SweepSpec) -> None:
        self.directory = directory
        self.rows: dict[int, Row] = {}
        state = directory / STATE_FILE
        path = directory / ROWS_FILE
        fingerprint = spec.fingerprint()
        try:
            if state.exists():
                if _state_fingerprint(state) != fingerprint:
                    raise SpecError(f"{directory} holds the results of another sweep spec (or an edited base "
                                    "scenario or node defaults); choose a new --output")
            elif path.exists():
                raise SpecError(f"{directory} holds {ROWS_FILE} but no {STATE_FILE}: not a sweep this command "
                                "can resume; choose a new --output")
            directory.mkdir(parents=True, exist_ok=True)
            state.write_text(json.dumps({"spec": str(spec.source), "fingerprint": fingerprint, "runs": spec.total})
                             + "\n")
            if path.exists():
                self.rows = _stored_rows(path, spec.total)
            self._stream = path.open("a", encoding="utf-8")
            if path.stat().st_size and not path.read_bytes().endswith(b"\n"):
                self._stream.write("\n")  # after a torn last line, the next row starts a line of its own
        except OSError as exc:
            raise SpecError(f"cannot use {exc.filename or directory} for the results: {exc.strerror}") from exc

    def add(self, rows: Iterable[Row]) -> None:
        for row in rows:
            self.rows[int(row["run"])] = row
            self._stream.write(json.dumps(row, allow_nan=True) + "\n")
        self._stream.flush()

    def close(self) -> None:
        self._stream.close()


def _state_fingerprint(state: Path) -> object:
    try:
        document = json.loads(state.read_bytes())
    except ValueError:
        raise SpecError(f"{state} is not a sweep's state (not JSON); choose a new --output") from None
    return document.get("fingerprint") if isinstance(document, dict) else None


def _stored_rows(path: Path, total: int) -> dict[int, Row]:
    """The rows of ``path``, each run's last; lines that do not parse are the ones a killed
    sweep was writing (whole lines were appended after them), and are left out."""
    rows: dict[int, Row] = {}
    for number, line in enumerate(path.read_bytes().split(b"\n"), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError:  # JSON or UTF-8 torn by the kill
            continue
        run = row.get("run") if isinstance(row, dict) else None
        if not isinstance(run, int) or isinstance(run, bool) or not 0 <= run < total or "diverged" not in row:
            raise SpecError(f"{path} line {number} is not a row of this sweep (runs 0..{total - 1}); "
                            "choose a new --output")
        rows[run] = row
    return rows


class Progress:
    """Runs done, rate and time left: a tqdm bar on a terminal, else a plain line now and then."""

    def __init__(self, total: int, done: int, stream: TextIO, label: str = "runs") -> None:
        self.total, self.done, self.stream, self.label = total, done, stream, label
        self._start = time.monotonic()
        self._started_at = done
        self._last_line = 0.0
        self._bar = None
        if _terminal_columns(stream) > 0:
            from tqdm import tqdm

            self._bar = tqdm(total=total, initial=done, unit=label[:-1] if label.endswith("s") else label,
                             file=stream)

    def update(self, count: int) -> None:
        self.done += count
        if self._bar is not None:
            self._bar.update(count)
            return
        now = time.monotonic()
        if now - self._last_line >= PLAIN_PROGRESS_INTERVAL or self.done == self.total:
            self._last_line = now
            elapsed = now - self._start
            rate = (self.done - self._started_at) / elapsed if elapsed > 0 else 0.0
            left = f", {(self.total - self.done) / rate:.0f} s left" if rate > 0 else ""
            print(f"{self.done}/{self.total} {self.label} ({rate:.2g} {self.label}/s{left})", file=self.stream,
                  flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _terminal_columns(stream: TextIO) -> int:
    """The width of the terminal ``stream`` writes to; 0 when it is none (a pipe, a file) or has
    no width (a pseudo-terminal nobody sized, as in some CI runners), where a bar cannot be drawn."""
    try:
        return os.get_terminal_size(stream.fileno()).columns if stream.isatty() else 0
    except (OSError, ValueError):
        return 0


def default_chunk_size(todo: int, workers: int) -> int:
    """Several chunks per worker (an interrupt loses only the chunks in progress), at most :data:`MAX_CHUNK`."""
    return max(1, min(MAX_CHUNK, todo // (workers * 4) or 1))


def run_items(spec: SweepSpec, runs: Iterable[int]) -> Iterator[RunItem]:
    for run in runs:
        yield run, spec.scenario(run)


def with_parameters(spec: SweepSpec, row: Row) -> Row:
    """``row`` with its grid point, draw and swept values, the columns before the metrics."""
    run = int(row["run"])
    values = {path: json.dumps(v) if isinstance(v, (list, dict)) else v for path, v in spec.run_parameters(run).items()}
    return {"run": run, "draw": run % spec.runs, **values, **{k: v for k, v in row.items() if k != "run"}}


def execute(spec: SweepSpec, store: SweepStore, backend_name: str, workers: int | None, address: str | None,
            chunk_size: int | None, stream: TextIO) -> bool:
    """Run what ``store`` lacks; False when interrupted (the finished rows are in the store)."""
    todo = [run for run in range(spec.total) if run not in store.rows]
    if not todo:
        return True
    try:
        backend = open_backend(backend_name, workers, address)
    except KeyboardInterrupt:
        return False
    progress = Progress(spec.total, spec.total - len(todo), stream)
    try:
        size = chunk_size or default_chunk_size(len(todo), backend.workers)
        for rows in backend.imap(chunked(run_items(spec, todo), size)):
            store.add(with_parameters(spec, row) for row in rows)
            progress.update(len(rows))
    except KeyboardInterrupt:
        return False
    finally:
        progress.close()
        backend.close()
    return True


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="wmr_sweep", description=__doc__.split("\n\n")[0])
    p.add_argument("spec", type=Path, help="sweep spec YAML (docs/sweeps.md)")
    p.add_argument("--output", type=Path, required=True, help="results directory; an existing one is resumed")
    p.add_argument("--backend", choices=BACKENDS, default="local")
    p.add_argument("--address", help="Ray cluster address (ray backend; default: a local instance on loopback)")
    p.add_argument("--workers", type=int, help="processes, or a local Ray instance's CPUs (default: the CPU "
                   "count); with --address, caps the chunks in flight (default: the cluster's CPUs)")
    p.add_argument("--chunk-size", type=int, help="runs per task (default: from the run and worker counts)")
    p.add_argument("--export-run", type=int, metavar="K", help="write run K as DIR/runs/run_K.yaml and exit")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    # An interrupt during the runs is execute's (the tables are written from the finished runs);
    # one outside them (reading the spec, writing the tables) leaves the stored rows whole.
    return run_interruptible("wmr_sweep", "the same command resumes", lambda: _sweep(parser().parse_args(argv)))


def _sweep(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1 or args.chunk_size is not None and args.chunk_size < 1:
        print("wmr_sweep: --workers and --chunk-size must be at least 1", file=sys.stderr)
        return 2
    if args.address and args.backend != "ray":
        print("wmr_sweep: --address needs --backend ray", file=sys.stderr)
        return 2
    try:
        spec = load_spec(args.spec)
        if args.export_run is not None:
            path = export_run(spec, args.export_run, args.output / "runs" / f"run_{args.export_run}.yaml")
            print(f"scenario: {path}")
            return 0
        store = SweepStore(args.output, spec)
    except SpecError as exc:
        print(f"wmr_sweep: {exc}", file=sys.stderr)
        return 2
    resumed = len(store.rows)
    if resumed:
        print(f"wmr_sweep: resuming, {resumed} of {spec.total} runs already in {args.output}", file=sys.stderr)
    try:
        finished = execute(spec, store, args.backend, args.workers, args.address, args.chunk_size, sys.stderr)
    except (BackendError, SpecError) as exc:
        print(f"wmr_sweep: {exc}", file=sys.stderr)
        finished = None
    finally:
        store.close()
    from .sweep_report import write_outputs

    for path in write_outputs(spec, store.rows, args.output, complete=bool(finished)):
        print(f"{path.suffix[1:] or 'file'}: {path}")
    if spec.metric is not None and store.rows and not any(spec.metric in row for row in store.rows.values()):
        print(f"wmr_sweep: no run has the metric {spec.metric} (its window does not occur in these runs)",
              file=sys.stderr)
    if finished is None:
        return 2
    if not finished:
        print(f"wmr_sweep: interrupted after {len(store.rows)} of {spec.total} runs; the same command resumes",
              file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The sweep backends on this machine: Ray's overhead against ``--backend process``, in one run.

Run: ``.venv/bin/python benchmarks/bench_sweep.py [RUNS]`` (default 128 runs of the paper's circle
cut to 4 s, 100 Hz control, 1 kHz plant sub-steps); or ``make bench``.

The same scenarios (built once, outside the timing) go through each backend with 2 workers, in
chunks of 8 and of 64 runs (each chunk one vectorised batch). Start-up (spawning the pool,
starting the local Ray instance on loopback) is timed apart from the runs. The baseline is
``--backend local``: the chunks of 64 one after the other in this process. Ratios are printed
beside the seconds.
"""

from __future__ import annotations

import dataclasses
import sys
import time

from wmr_slip_control.core.simulator import Scenario
from wmr_slip_control.params.scenario import scenario_path
from wmr_slip_control.tools.backends import chunked, open_backend
from wmr_slip_control.tools.sweep_spec import parse_spec

WORKERS = 2
LOCAL_CHUNK = 64


def scenarios(runs: int) -> list[Scenario]:
    spec = parse_spec({"base": "paper_circle", "runs": runs, "seed": 1,
                       "overrides": {"skid_steer_sim.duration": 4.0, "skid_steer_sim.slip.step_times": [2.0],
                                     "skid_steer_sim.slip.perturbation.amplitude": 0.0},
                       "parameters": {"skid_steer_sim.initial_pose.yaw": {"uniform": [1.0, 3.0]}}},
                      scenario_path("paper_circle"))
    return [spec.scenario(k) for k in range(spec.total)]


def timed(backend_name: str, items: list[tuple[int, Scenario]], chunk: int) -> tuple[float, float]:
    """(start-up s, runs s) of one backend. Start-up includes a first short run on each worker,
    since pools and Ray start their worker processes on the first task."""
    start = time.perf_counter()
    backend = open_backend(backend_name, WORKERS)
    warm_up = dataclasses.replace(items[0][1], duration_ns=items[0][1].control_period_ns)
    for _rows in backend.imap([[(-1 - k, warm_up)] for k in range(backend.workers)]):
        pass
    ready = time.perf_counter()
    try:
        rows = [row for chunk_rows in backend.imap(chunked(items, chunk)) for row in chunk_rows]
    finally:
        backend.close()
    assert len(rows) == len(items)
    return ready - start, time.perf_counter() - ready


def main() -> None:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 128
    items = list(enumerate(scenarios(runs)))
    _, local = timed("local", items, LOCAL_CHUNK)
    print(f"{runs} runs of 4 s, local (one process, chunks of {LOCAL_CHUNK}): {local:.2f} s, "
          f"{local / runs * 1e3:.0f} ms per run")
    print("| backend | chunk | start-up [s] | runs [s] | runs / local | runs / process (same chunk) |")
    print("|---|---|---|---|---|---|")
    for chunk in (8, LOCAL_CHUNK):
        results = {name: timed(name, items, chunk) for name in ("process", "ray")}
        for name, (startup, duration) in results.items():
            print(f"| {name} | {chunk} | {startup:.2f} | {duration:.2f} | {duration / local:.2f} | "
                  f"{duration / results['process'][1]:.2f} |")
        tasks = -(-runs // chunk)
        extra = (results["ray"][1] - results["process"][1]) / tasks
        print(f"chunk {chunk}: Ray costs {extra * 1e3:+.1f} ms per task against the process pool "
              f"({tasks} tasks); start-up {results['ray'][0] - results['process'][0]:+.2f} s")


if __name__ == "__main__":
    main()

"""Evaluating a 40 s run from its bag, beside just reading and deserialising the same bag.

Run: ``.venv/bin/python benchmarks/bench_evaluate.py [BAG]`` (default: bags/paper_circle, the
reference recording of the paper's circle, 40 s at 100 Hz); or ``make bench``.

Both figures are the best of three in the same process; the baseline is ``rosbags``'
``AnyReader`` iterating over every message of the bag and deserialising it.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from rosbags.highlevel import AnyReader

from wmr_slip_control.tools.evaluate import main as evaluate

REPO = Path(__file__).resolve().parents[1]


def best_of(fn, repeats: int = 3) -> float:
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def read_everything(bag: Path) -> int:
    count = 0
    with AnyReader([bag]) as reader:
        for connection, _t, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
    return count


def main() -> None:
    bag = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "bags" / "paper_circle"
    if not bag.exists():
        raise SystemExit(f"{bag} does not exist; record it with `make bags` or pass a bag")
    count = read_everything(bag)
    baseline = best_of(lambda: read_everything(bag))

    def run_evaluation() -> None:
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):
            if evaluate([str(bag)]) != 0:
                raise SystemExit("wmr_evaluate failed")

    evaluation = best_of(run_evaluation)
    print(f"bag: {bag} ({count} messages)")
    print(f"rosbags read + deserialise every message: {baseline:.2f} s")
    print(f"wmr_evaluate (read, deserialise the evaluated topics, metrics, tables): {evaluation:.2f} s")
    print(f"ratio: {evaluation / baseline:.2f} (aim: <= 2)")


if __name__ == "__main__":
    main()

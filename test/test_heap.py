"""The C heap's trimming for the batch simulator (core/heap.py): page faults, not seconds.

Each case runs in a fresh interpreter, since the setting and glibc's own adaptation of it last
for the process. Without the setting the first batch of 1,000 runs in a process takes about 600
page faults per control step (95,000 more for 2 s than for 0.5 s of simulated time, measured
with ``MALLOC_TRIM_THRESHOLD_=131072``, glibc's default); with it, about 900 in all, whatever
the steps.
"""

import os
import platform
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc",
                                reason="mallopt is glibc's")

FIRST_BATCH = """
import dataclasses, resource, sys
from wmr_slip_control.core.batch import simulate_batch
from wmr_slip_control.core.heap import retain_freed_heap
from wmr_slip_control.params.scenario import load_scenario
scenario = dataclasses.replace(load_scenario("paper_circle"), duration_ns=int(float(sys.argv[1]) * 1e9))
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
simulate_batch([scenario] * 1000, evaluate=False)
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before, retain_freed_heap())
"""


def first_batch(seconds: float, **env: str) -> tuple[int, str]:
    """Page faults of a fresh process's first batch of 1,000 runs, and whether the setting applied."""
    inherited = {name: value for name, value in os.environ.items() if name != "MALLOC_TRIM_THRESHOLD_"}
    done = subprocess.run([sys.executable, "-c", FIRST_BATCH, str(seconds)], capture_output=True, text=True,
                          env={**inherited, **env}, timeout=600, check=True)
    faults, applied = done.stdout.split()
    return int(faults), applied


def test_the_first_batch_of_a_process_does_not_fault_pages_every_step():
    short, short_applied = first_batch(0.5)
    long, long_applied = first_batch(2.0)
    assert short_applied == long_applied == "True"
    # 150 more steps: about 95,000 more faults without the setting.
    assert long - short < 2000, (short, long)


def test_a_users_own_threshold_is_left_as_it_is():
    _faults, applied = first_batch(0.1, MALLOC_TRIM_THRESHOLD_=str(256 << 20))
    assert applied == "False"

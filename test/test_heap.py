"""The C heap's trimming for the batch simulator (core/heap.py): page faults, not seconds.

Each case runs in a fresh interpreter, since the setting and glibc's own adaptation of it last
for the process. Without the setting the first batch of 1,000 runs in a process takes about 525
page faults per control step (about 80,000 more for 2 s than for 0.5 s of simulated time); with it,
about 900 in all, whatever the steps.
"""

import os
import platform
import subprocess
import sys

import pytest

from wmr_slip_control.core.heap import TRIM_VARIABLE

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
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
# The batch made the one call that does the work; this one returns its result.
print(faults, retain_freed_heap.cache_info().misses, retain_freed_heap())
"""

SETTING_ONLY = "from wmr_slip_control.core.heap import retain_freed_heap; print(retain_freed_heap())"


def fresh_process(code: str, *args: str, **env: str) -> list[str]:
    """What ``code`` prints in a fresh interpreter whose environment has no threshold but ``env``'s."""
    inherited = {name: value for name, value in os.environ.items() if name != TRIM_VARIABLE}
    done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          env={**inherited, **env}, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout.split()


def test_the_first_batch_of_a_process_does_not_fault_pages_every_step():
    (short, short_calls, short_applied), (long, long_calls, long_applied) = (
        fresh_process(FIRST_BATCH, seconds) for seconds in ("0.5", "2.0"))
    assert short_calls == long_calls == "1" and short_applied == long_applied == "True"
    # 150 more steps: about 80,000 more faults without the setting.
    assert int(long) - int(short) < 2000, (short, long)


@pytest.mark.parametrize("env", [{TRIM_VARIABLE: str(256 << 20)},
                                 {"GLIBC_TUNABLES": f"glibc.malloc.trim_threshold={256 << 20}"}])
def test_a_users_own_threshold_is_left_as_it_is(env):
    assert fresh_process(SETTING_ONLY, **env) == ["False"]

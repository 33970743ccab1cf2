"""The C heap's trimming, set once per process for the batch simulator.

A batch step allocates and frees about 2 MB of numpy temporaries for 1,000 runs. glibc returns
freed memory at the top of its heap to the kernel once more than ``M_TRIM_THRESHOLD`` (128 KiB
at first) is free there, so every step gave those pages back and faulted them in again: the
first batch of 1,000 ``paper_circle`` runs in a process took 525 page faults a step and 5.7 s of
system time in 16.9 s, and the same batch run again took 8.5 s (glibc had raised its threshold
by then). With up to :data:`TRIM_THRESHOLD` kept free at the top, the first batch took 9.0 s and
1,200-1,400 page faults in all (docs/performance.md, "The first batch of a process").

The setting is the process's: it keeps up to :data:`TRIM_THRESHOLD` of freed memory resident,
and, as any ``mallopt`` of glibc's thresholds does, it ends glibc's own adaptation of them, so
blocks of 128 KiB and more are mapped afresh each time (raising that threshold too changed the
first batch's time by 1.5 %, within its noise).
"""

from __future__ import annotations

import ctypes
import functools
import os

TRIM_THRESHOLD = 64 << 20
"""Bytes of freed memory the process keeps at the top of its heap (glibc's ``M_TRIM_THRESHOLD``)."""

TRIM_VARIABLE = "MALLOC_TRIM_THRESHOLD_"
"""The environment variable by which a user sets glibc's threshold at start; then it is theirs."""

_TUNABLE = "glibc.malloc.trim_threshold"
"""The same setting as a glibc tunable (in ``GLIBC_TUNABLES``)."""

_M_TRIM_THRESHOLD = -1
"""The ``mallopt`` parameter number, from glibc's ``malloc.h``."""


def _glibc() -> bool:
    try:
        return bool(os.confstr("CS_GNU_LIBC_VERSION"))
    except (AttributeError, ValueError, OSError):
        return False


@functools.cache
def retain_freed_heap() -> bool:
    """Set glibc's trim threshold to :data:`TRIM_THRESHOLD`, once per process; whether it is set.

    False without glibc (macOS, Windows, musl) and when the user has set the threshold
    (``MALLOC_TRIM_THRESHOLD_``, or ``glibc.malloc.trim_threshold`` in ``GLIBC_TUNABLES``):
    glibc has applied theirs at start, and it stays.
    """
    if TRIM_VARIABLE in os.environ or _TUNABLE in os.environ.get("GLIBC_TUNABLES", "") or not _glibc():
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))

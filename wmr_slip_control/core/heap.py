"""The C heap's trimming, set once per process for the batch simulator.

A batch step allocates and frees about 2 MB of numpy temporaries for 1,000 runs. glibc returns
freed memory at the top of its heap to the kernel once more than ``M_TRIM_THRESHOLD`` (128 KiB
at first) is free there, so every step gave those pages back and faulted them in again: the
first batch of 1,000 ``paper_circle`` runs in a process took 525 page faults a step and 5.7 s of
system time in 16.9 s, and the same batch run again took 8.5 s (glibc had raised its threshold
by then). With up to :data:`TRIM_THRESHOLD` kept free at the top, the first batch took 9.0 s and
1,100 page faults in all (docs/performance.md, "The first batch of a process").
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os

TRIM_THRESHOLD = 64 << 20
"""Bytes of freed memory the process keeps at the top of its heap (glibc's ``M_TRIM_THRESHOLD``)."""

_M_TRIM_THRESHOLD = -1
"""The ``mallopt`` parameter number, from glibc's ``malloc.h``."""

_USER_SETTING = "MALLOC_TRIM_THRESHOLD_"
"""The environment variable by which a user sets glibc's threshold at start; then it is theirs."""


@functools.cache
def retain_freed_heap() -> bool:
    """Set glibc's trim threshold to :data:`TRIM_THRESHOLD`, once per process; whether it is set.

    False without glibc (macOS, Windows, musl) and when ``MALLOC_TRIM_THRESHOLD_`` is in the
    environment, whose value glibc has already applied: the batch is then as fast as on its
    second run in a process, or as the user's setting makes it.
    """
    if _USER_SETTING in os.environ:
        return False
    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))

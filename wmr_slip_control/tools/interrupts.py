"""How the offline tools stop on Ctrl-C and SIGTERM: as one ``KeyboardInterrupt``, so that each
tool keeps its finished work and says so in one line instead of a traceback (SIGTERM's default
would kill the process with nothing written)."""

from __future__ import annotations

import contextlib
import signal
import sys
from collections.abc import Callable, Iterator


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (a kill, a scheduler's stop) raises ``KeyboardInterrupt`` inside the block, as Ctrl-C does."""
    def interrupted(_signum: int, _frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupted)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_interruptible(prog: str, resumes: str, body: Callable[[], int]) -> int:
    """``body()``'s exit status; on Ctrl-C or SIGTERM, ``prog: interrupted; <resumes>`` and 130."""
    try:
        with sigterm_as_interrupt():
            return body()
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; {resumes}", file=sys.stderr)
        return 130

"""SIGINT and SIGTERM held while a node process starts (see :mod:`.startup` for why).

No imports beyond the standard library: the console scripts and ``run`` hold the signals before
anything starts a thread.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable, Iterator

__all__ = ["HELD", "hold_signals", "release_signals", "signals_held"]

HELD = (signal.SIGINT, signal.SIGTERM)


def hold_signals() -> None:
    """Block SIGINT and SIGTERM in this thread (and the threads it starts from now on)."""
    signal.pthread_sigmask(signal.SIG_BLOCK, HELD)


def release_signals() -> None:
    """Unblock SIGINT and SIGTERM in this thread: one that came meanwhile is delivered now."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, HELD)


@contextlib.contextmanager
def signals_held() -> Iterator[Callable[[], None]]:
    """Hold SIGINT and SIGTERM for the block; it gets :func:`release_signals` to call before
    spinning (it is called at the end of the block in any case)."""
    hold_signals()
    try:
        yield release_signals
    finally:
        release_signals()

"""A one-line progress bar on stderr over a bag's log time (no dependency)."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """``replay [#####     ]  50.0 %   80.0 x real time``, redrawn at most 5 times a second."""

    def __init__(self, enabled: bool, t0_ns: int, t1_ns: int) -> None:
        self.enabled = enabled
        self.t0, self.span = t0_ns, max(1, t1_ns - t0_ns)
        self.last = 0.0
        self.start = time.monotonic()

    def update(self, t_ns: int) -> None:
        now = time.monotonic()
        if not self.enabled or (now - self.last < 0.2 and self.last > 0.0):
            return
        self.last = now
        frac = min(1.0, max(0.0, (t_ns - self.t0) / self.span))
        bar = "#" * int(frac * 30)
        rate = (t_ns - self.t0) * 1e-9 / max(now - self.start, 1e-9)
        sys.stderr.write(f"\rreplay [{bar:<30}] {100 * frac:5.1f} %  {rate:6.1f} x real time")
        sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            self.last = 0.0
            self.update(self.t0 + self.span)
            sys.stderr.write("\n")
            sys.stderr.flush()

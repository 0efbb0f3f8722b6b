"""A one-line progress bar on stderr for ``solver run`` (time, steps, dt, ETA), only on a terminal."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, duration: float, enabled: bool):
        self.duration = duration
        self.enabled = enabled and sys.stderr.isatty()
        self.start = time.perf_counter()
        self.last = 0.0
        self.shown = False

    def update(self, t: float, steps: int, dt: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter() - self.start
        if now < 2.0 or now - self.last < 0.25:
            return
        self.last = now
        frac = min(t / self.duration, 1.0)
        eta = f"ETA {now * (1.0 - frac) / frac:.0f}s" if frac > 0.0 else "ETA -"
        bar = "#" * int(30 * frac)
        sys.stderr.write(
            f"\r[{bar:<30}] t={t:.4g}/{self.duration:g} s  steps={steps}  dt={dt:.2e}  {now:.0f}s  {eta} "
        )
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")

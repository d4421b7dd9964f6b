"""A one-line progress report on stderr: simulated time, its rate and the wall time."""

from __future__ import annotations

import sys
import time


class Progress:
    """Callable of the simulated time; redraws at most ten times a second, only on a terminal."""

    def __init__(self, t_end: float, stream=None, enabled: bool | None = None) -> None:
        self.t_end = t_end
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.start = time.perf_counter()
        self.last = 0.0
        self.t = 0.0

    def __call__(self, t: float) -> None:
        self.t = max(self.t, t)
        now = time.perf_counter()
        if not self.enabled or now - self.last < 0.1:
            return
        self.last = now
        wall = now - self.start
        frac = min(self.t / self.t_end, 1.0) if self.t_end > 0 else 1.0
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r[{bar:<30}] t = {self.t:8.2f} s  {self.t / max(wall, 1e-9):6.2f} s/s  "
                          f"{wall:6.1f} s wall")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()

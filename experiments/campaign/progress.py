"""Progress of a campaign: a bar with rate and ETA on a terminal, plain lines otherwise.

On a TTY the bar redraws in place (``\\r``) at most 10 times a second; in CI
or a log file one line is printed per 10 % (and at the end), so logs stay short.
"""
from __future__ import annotations

import sys
import time


def _eta(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "?"
    s = int(round(seconds))
    return f"{s // 60}:{s % 60:02d}" if s >= 60 else f"{s} s"


class Progress:
    def __init__(self, total: int, stream=None, tty: bool | None = None, width: int = 30) -> None:
        self.total = int(total)
        self.done = 0
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.width = width
        self.t0 = time.perf_counter()
        self._last_draw = 0.0
        self._next_line = 0.1

    @property
    def rate(self) -> float:
        el = time.perf_counter() - self.t0
        return self.done / el if el > 0 else 0.0

    def text(self) -> str:
        rate = self.rate
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        return f"{self.done}/{self.total} flights, {rate:.1f} flights/s, ETA {_eta(left)}"

    def update(self, n: int = 1) -> None:
        self.done += n
        now = time.perf_counter()
        finished = self.done >= self.total
        if self.tty:
            if finished or now - self._last_draw >= 0.1:
                frac = self.done / self.total if self.total else 1.0
                fill = int(round(frac * self.width))
                self.stream.write(f"\r[{'#' * fill}{'.' * (self.width - fill)}] {frac * 100:5.1f} % {self.text()}  ")
                self.stream.flush()
                self._last_draw = now
        elif finished or self.done >= self._next_line * self.total:
            self.stream.write(f"campaign: {self.text()}\n")
            self.stream.flush()
            while self._next_line * self.total <= self.done and self._next_line < 1.0:
                self._next_line += 0.1

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()

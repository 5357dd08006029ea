"""A one-line progress report for long runs (rate, fraction done, time left), on stderr."""

from __future__ import annotations

import sys
import time


def _num(value: float) -> str:
    """Whole numbers from 100 up, three significant digits below (a rate of 0.85 sim s/s)."""
    return f'{value:.0f}' if abs(value) >= 100 else f'{value:.3g}'


class Progress:
    """Call `update(done)` often; it redraws at most every ``interval`` s, and `close()` ends the line.

    Parameters
    ----------
    label : prefix of the line; total : the amount of work (in ``unit``s).
    """

    def __init__(self, label: str, total: float, unit: str = 'steps', interval: float = 0.5,
                 stream=None, extra=None):
        self.label, self.total, self.unit, self.interval = label, float(total), unit, interval
        self.stream = stream if stream is not None else sys.stderr
        self.tty = hasattr(self.stream, 'isatty') and self.stream.isatty()
        if not self.tty:                     # a log file: fewer lines, each on its own
            self.interval = max(interval, 5.0)
        self.extra = extra          # callable returning extra text, e.g. the sim's real-time factor
        self.start = self._last = time.monotonic()
        self.done = 0.0

    def update(self, done: float, force: bool = False) -> None:
        self.done = done
        now = time.monotonic()
        if force or now - self._last >= self.interval:
            self._last = now
            self.stream.write('\r' + self.line(now) if self.tty else self.line(now).rstrip() + '\n')
            self.stream.flush()

    def line(self, now: float | None = None) -> str:
        elapsed = max((now or time.monotonic()) - self.start, 1e-9)
        rate = self.done / elapsed
        left = (self.total - self.done) / rate if rate > 0 else float('inf')
        pct = 100.0 * self.done / self.total if self.total else 100.0
        extra = f'  {self.extra()}' if self.extra else ''
        return (f'[{self.label}] {pct:5.1f}%  {_num(self.done)}/{_num(self.total)} {self.unit}  '
                f'{_num(rate)} {self.unit}/s  {left:.0f} s left{extra}   ')

    def close(self) -> None:
        self.update(self.done, force=True)
        if self.tty:
            self.stream.write('\n')
        self.stream.flush()

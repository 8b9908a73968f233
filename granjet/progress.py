"""Progress of a long run: a bar on a terminal, plain lines in a batch log.

Under a terminal, :func:`bar` is a tqdm bar. When stderr is not a terminal (a batch job's
log, a sweep's per-point log) a redrawn bar would write hundreds of lines, so
:class:`LogProgress` writes one plain line when the run has advanced another
``every_percent`` or ``every_seconds`` have passed, whichever comes first, and one at the
end. Both take ``update(n)``, ``set_postfix_str(text)`` and ``close()``.
"""

from __future__ import annotations

import sys
import time
from tqdm import tqdm


class LogProgress:
    """Plain progress lines for a log (see the module)."""

    def __init__(self, total: int, initial: int = 0, desc: str = "", file=None,
                 every_percent: float = 5.0, every_seconds: float = 60.0,
                 clock=time.monotonic):
        self.total, self.n, self.desc = max(1, int(total)), int(initial), desc
        self.file = file if file is not None else sys.stderr
        self.every_steps = self.total * every_percent / 100.0
        self.every_seconds = every_seconds
        self.clock = clock
        self.t0 = self._last_t = clock()
        self.n0 = self._last_n = self.n
        self.postfix = ""

    def set_postfix_str(self, text: str) -> None:
        self.postfix = text

    def update(self, n: int) -> None:
        self.n += int(n)
        now = self.clock()
        if (self.n - self._last_n >= self.every_steps
                or now - self._last_t >= self.every_seconds):
            self._line(now)

    def _line(self, now) -> None:
        rate = (self.n - self.n0) / max(now - self.t0, 1e-9)
        left = (self.total - self.n) / rate if rate > 0 else float("nan")
        eta = f", {left / 60:.1f} min left" if left == left else ""
        post = f", {self.postfix}" if self.postfix else ""
        print(f"{self.desc}: {100.0 * self.n / self.total:5.1f} % ({self.n}/{self.total} "
              f"steps, {rate:.0f} steps/s{eta}{post})", file=self.file, flush=True)
        self._last_t, self._last_n = now, self.n

    def close(self) -> None:
        if self.n != self._last_n:
            self._line(self.clock())


def bar(total: int, initial: int, desc: str, file=None):
    """A tqdm bar if ``file`` (default stderr) is a terminal, else :class:`LogProgress`."""
    file = file if file is not None else sys.stderr
    if not file.isatty():
        return LogProgress(total, initial, desc, file=file)
    return tqdm(total=total, initial=initial, unit="step", unit_scale=True,
                dynamic_ncols=True, desc=desc, file=file, mininterval=1.0)

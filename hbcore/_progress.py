"""A minimal progress bar the caller can turn off; silent when stderr is not a terminal."""

import sys
import time


class ProgressBar:
    """``with ProgressBar(total, enabled=True, label='fig5') as bar: bar.update()``.

    ``enabled=None`` means: on only when ``sys.stderr`` is a terminal (so logs, CI and pipes
    stay clean).  A callable ``enabled`` is called as ``enabled(done, total)`` instead.
    """

    def __init__(self, total, enabled=None, label=""):
        self.total = max(int(total), 1)
        self.label = label
        self.done = 0
        self._callback = enabled if callable(enabled) else None
        if enabled is None:
            enabled = bool(getattr(sys.stderr, "isatty", lambda: False)())
        self.enabled = bool(enabled) and self._callback is None
        self._t0 = time.perf_counter()
        self._last = 0.0

    def update(self, n=1):
        self.done += n
        if self._callback is not None:
            self._callback(self.done, self.total)
            return
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last < 0.1 and self.done < self.total:
            return
        self._draw(now)

    def _draw(self, now):
        self._last = now
        frac = self.done / self.total
        width = 30
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        sys.stderr.write(f"\r{self.label} [{bar}] {self.done}/{self.total} {now - self._t0:6.1f}s")
        sys.stderr.flush()

    def __enter__(self):
        if self.enabled:  # drawn at the start, so a long first stage shows that work began
            self._draw(time.perf_counter())
        return self

    def __exit__(self, *exc):
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()
        return False

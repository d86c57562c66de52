"""Layer: foundation.  A progress bar the caller can turn off: a redrawn bar on a terminal, plain lines in a log."""

import sys
import time

#: ``enabled`` value for line-per-sub-task output (a log file, CI); ``hbcore run`` passes it when
#: stderr is not a terminal.
LOG = "log"

#: In log mode, a line at least this often while the work advances without new sub-tasks (s).
LOG_EVERY = 10.0


def _clock(seconds):
    seconds = max(float(seconds), 0.0)
    if seconds < 60:
        return f"{seconds:.1f} s"
    m, s = divmod(int(round(seconds)), 60)
    return f"{m} min {s:02d} s" if m < 60 else f"{m // 60} h {m % 60:02d} min"


class ProgressBar:
    """``with ProgressBar(total, enabled=True, label='fig5') as bar: bar.task('α = 0.4'); bar.update()``.

    ``total`` counts units of work of similar cost (a sweep, a time-domain point, a map row);
    :meth:`update` advances by ``n`` units and :meth:`task` names the sub-task now running.

    ``enabled``:

    * ``None``: a bar on ``sys.stderr`` only when it is a terminal (so pipes stay clean);
    * ``True``: the bar (redrawn in place: label, bar, done/total, elapsed, ETA, sub-task);
    * ``'log'``: one line per sub-task on stderr (label, sub-task, done/total, elapsed, ETA),
      a line every :data:`LOG_EVERY` s while the work advances without a new sub-task, and a
      closing line: what a log file or CI shows while a long scene runs;
    * ``False``: nothing;
    * a callable: called as ``enabled(done, total)`` instead of drawing.
    """

    def __init__(self, total, enabled=None, label=""):
        self.total = max(int(total), 1)
        self.label = label
        self.done = 0
        self.current = ""
        self._callback = enabled if callable(enabled) else None
        if enabled is None:
            enabled = bool(getattr(sys.stderr, "isatty", lambda: False)())
        self.log = enabled == LOG and self._callback is None
        self.enabled = bool(enabled) and self._callback is None and not self.log
        self._t0 = time.perf_counter()
        self._last = 0.0
        self._last_line = self._t0
        self._width = 0

    # ------------------------------------------------------------------ state
    def elapsed(self):
        """Seconds since the bar was made."""
        return time.perf_counter() - self._t0

    def eta(self, elapsed=None):
        """Estimated seconds left from the mean pace so far (``None`` before any unit is done)."""
        if self.done <= 0:
            return None
        elapsed = self.elapsed() if elapsed is None else elapsed
        return elapsed * max(self.total - self.done, 0) / self.done

    def _status(self):
        elapsed = self.elapsed()
        eta = self.eta(elapsed)
        return f"{self.done}/{self.total}, {_clock(elapsed)}" + ("" if eta is None else f", ETA {_clock(eta)}")

    # ------------------------------------------------------------------ use
    def task(self, name):
        """Name the sub-task that starts now (shown on the bar; one line of its own in log mode)."""
        self.current = str(name)
        if self.log:
            self._line(f"{self.current} [{self._status()}]")
        elif self.enabled:
            self._draw(time.perf_counter())

    def update(self, n=1):
        """``n`` more units done."""
        self.done += n
        if self._callback is not None:
            self._callback(self.done, self.total)
            return
        now = time.perf_counter()
        if self.log:
            if now - self._last_line >= LOG_EVERY and self.done < self.total:
                self._line(f"{self.current + ' ' if self.current else ''}[{self._status()}]")
            return
        if not self.enabled:
            return
        if now - self._last < 0.1 and self.done < self.total:
            return
        self._draw(now)

    # ------------------------------------------------------------------ output
    def _line(self, text):
        self._last_line = time.perf_counter()
        sys.stderr.write(f"{self.label}: {text}\n" if self.label else f"{text}\n")
        sys.stderr.flush()

    def _draw(self, now):
        self._last = now
        frac = min(self.done / self.total, 1.0)
        width = 30
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        eta = self.eta(now - self._t0)
        text = (f"\r{self.label} [{bar}] {self.done}/{self.total} {_clock(now - self._t0)}"
                + ("" if eta is None or self.done >= self.total else f" ETA {_clock(eta)}")
                + (f"  {self.current}" if self.current else ""))
        pad = max(self._width - len(text), 0)
        self._width = len(text)
        sys.stderr.write(text + " " * pad)
        sys.stderr.flush()

    def __enter__(self):
        if self.enabled:  # drawn at the start, so a long first stage shows that work began
            self._draw(time.perf_counter())
        return self

    def __exit__(self, *exc):
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()
        elif self.log:
            how = "done" if exc[0] is None else "stopped"
            self._line(f"{how} [{self.done}/{self.total}] in {_clock(self.elapsed())}")
        return False

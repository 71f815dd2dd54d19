"""A text progress bar on stderr for the long stages of a run."""
import sys
import time


class Progress:
    """``label [#####.....]  45 %  12.3 s``, redrawn in place on a terminal.

    On a non-terminal stream (a CI log) only the finished line is written, so
    logs stay short.

    Parameters
    ----------
    label : str
        The stage.
    enabled : bool
        False: print nothing.
    stream : file
        Default ``sys.stderr``.
    """

    def __init__(self, label, enabled=True, stream=None, width=30):
        self.label, self.enabled, self.width = label, bool(enabled), width
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self._last = -1.0

    def update(self, fraction):
        """Show ``fraction`` (0-1) done (at most every 1 %)."""
        if not (self.enabled and self.tty):
            return
        fraction = min(max(float(fraction), 0.0), 1.0)
        if fraction - self._last < 0.01 and fraction < 1.0:
            return
        self._last = fraction
        n = int(round(fraction * self.width))
        self.stream.write(f"\r{self.label:<12} [{'#' * n}{'.' * (self.width - n)}] {100 * fraction:5.1f} %"
                          f"  {time.perf_counter() - self.t0:6.1f} s")
        self.stream.flush()

    def done(self, note=""):
        """Finish the stage's line."""
        if not self.enabled:
            return
        line = f"{self.label:<12} done in {time.perf_counter() - self.t0:6.1f} s  {note}"
        self.stream.write(("\r" + line + " " * 20 + "\n") if self.tty else line + "\n")
        self.stream.flush()

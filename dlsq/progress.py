"""Progress of a qualification on stderr: live on a terminal, throttled lines for long runs.

On a terminal one line is rewritten in place (``[3/16] DLS-FRQ-001  40000/100000 samples``).
Elsewhere (CI logs, pipes) nothing is printed for a short run; once a run has taken longer than
:data:`QUIET_S` seconds a plain line is printed at most every :data:`EVERY_S` seconds, so a long
``--samples`` run shows it is alive without flooding the log.
"""
from __future__ import annotations

import sys
import time

__all__ = ["Progress", "QUIET_S", "EVERY_S"]

#: A non-terminal run prints nothing during its first QUIET_S seconds.
QUIET_S = 10.0
#: ... and afterwards at most one line every EVERY_S seconds.
EVERY_S = 5.0


class Progress:
    """Callbacks for :func:`verification.engine.qualify`: ``requirement(i, n, id)`` and
    ``chunk(id, done, total)``."""

    def __init__(self, stream=None, *, tty: bool | None = None, clock=time.monotonic):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else tty
        self.clock = clock
        self.t0 = clock()
        self.last = None
        self.where = (0, 0, "")

    def _emit(self, text: str, final: bool = False) -> None:
        if self.tty:
            self.stream.write(f"\r{text:<60}" + ("\n" if final else ""))
            self.stream.flush()
            return
        now = self.clock()
        if now - self.t0 < QUIET_S or (self.last is not None and now - self.last < EVERY_S):
            return
        self.last = now
        self.stream.write(f"dlsq: {text.strip()} ({now - self.t0:.0f} s)\n")
        self.stream.flush()

    def requirement(self, i: int, n: int, rid: str) -> None:
        self.where = (i, n, rid)
        self._emit(f"[{i}/{n}] {rid:<20}", final=self.tty and i == n)

    def step(self, label: str, done: int, total: int) -> None:
        """A long computation that is not a requirement (e.g. ``calibrate``'s generations)."""
        self._emit(f"{label} {done}/{total}", final=self.tty and done >= total)

    def chunk(self, rid: str, done: int, total: int) -> None:
        """A chunk of ``rid`` done; in a parallel run (``--jobs``) it is called in the worker, which
        does not know the run's count of finished requirements: the line then names ``rid`` alone."""
        i, n, _ = self.where
        head = f"[{i}/{n}] " if n else ""
        self._emit(f"{head}{rid:<20} {done}/{total} samples", final=self.tty and n > 0 and i == n and done == total)

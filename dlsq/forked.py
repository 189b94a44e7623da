"""Work done by a forked child while this process goes on: ``Forked(fn)`` ... ``.result()``.

``Forked(fn)`` forks at once; the child computes ``fn()`` on its copy of this process's memory
(nothing is pickled on the way in) and sends the pickled result back through a pipe.
``result()`` waits for it.  Where fork is not available, other threads run in this process, or
the child fails (``fn`` raised, it was killed, its result does not unpickle), ``result()`` calls
``fn()`` in this process instead, so the value -- or the exception -- is the one ``fn()`` gives
here.  ``cancel()`` ends a child whose result is no longer wanted.  Used for the serial end of
``dlsq qualify``: results.json is encoded while the report renders, and the report's
per-requirement figures are drawn while its shared figures are.
"""
from __future__ import annotations

import os
import pickle
import threading
from typing import Any, Callable

__all__ = ["Forked"]


class Forked:
    def __init__(self, fn: Callable[[], Any]):
        self._fn = fn
        self.pid: int | None = None
        self._read: int | None = None
        if threading.active_count() > 1:
            # a fork copies other threads' locks (the import lock, a logging handler's) held: the
            # child could wait on them forever, so a threaded host computes here
            return
        try:
            read_end, write_end = os.pipe()
            pid = os.fork()
        except (AttributeError, OSError):
            return
        if pid == 0:                              # the child: compute, send, leave without cleanup
            code = 1
            try:
                os.close(read_end)
                view = memoryview(pickle.dumps(fn(), protocol=pickle.HIGHEST_PROTOCOL))
                while view:
                    view = view[os.write(write_end, view):]
                code = 0
            finally:
                os._exit(code)
        os.close(write_end)
        self.pid, self._read = pid, read_end

    def result(self):
        """``fn()``'s value, from the child if it delivered it, else computed here."""
        if self.pid is not None:
            chunks = []
            with os.fdopen(self._read, "rb") as pipe:
                while chunk := pipe.read(1 << 20):
                    chunks.append(chunk)
            _, status = os.waitpid(self.pid, 0)
            self.pid = None
            if status == 0:
                try:
                    return pickle.loads(b"".join(chunks))
                except Exception:  # a result that does not travel: computed here instead
                    pass
        return self._fn()

    def cancel(self) -> None:
        """The result is not wanted: end the child (it may be blocked writing) and reap it."""
        if self.pid is None:
            return
        os.close(self._read)                      # its next write fails: it leaves
        os.waitpid(self.pid, 0)
        self.pid = None

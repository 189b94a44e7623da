"""Per-run cache of sample-dependent intermediate results shared by the checks.

Within one :func:`dlsq.verification.engine.qualify` run several requirements evaluate the same
samples (the shipped set draws ``random: 2000, seed: 1`` for every frequency-domain requirement,
and ``--samples``/``--seed`` make every analysis scope draw the same points).  Every one of those
checks needs the closed-loop poles of each loop (``verification.metrics.evaluate``'s stability
gate: an unstable or marginal loop invalidates every metric), and both step checks need the same
modal step response.  :func:`shared` computes such a quantity once per (kind, owner, input arrays)
and hands the same read-only result to every later caller in the run.

The key is the owner object's identity (a rig, or None; the entry keeps a reference to it, so the
identity cannot be reused while the entry lives) and the SHA-256 of the input arrays' bytes, shapes
and dtypes (the loop coefficients, or the samples): a result is reused only for bit-identical
inputs.  Outside
:func:`run_cache` nothing is cached (every call computes).  Entries are evicted least recently used
beyond ``max_bytes`` (default 256 MB), so the cache bounds its own memory; the engine's chunking
keeps each entry to one chunk of samples.
"""
from __future__ import annotations

import contextlib
import contextvars
import hashlib
from collections import OrderedDict
from typing import Any, Callable

import numpy as np

__all__ = ["run_cache", "shared", "RunCache", "DEFAULT_MAX_BYTES"]

DEFAULT_MAX_BYTES = 256 * 1024 ** 2


class RunCache:
    """LRU map (kind, rig identity, sample digest) -> (rig, value, bytes); counts hits and misses."""

    def __init__(self, max_bytes: int = DEFAULT_MAX_BYTES):
        self.max_bytes = int(max_bytes)
        self.entries: OrderedDict = OrderedDict()
        self.bytes = 0
        self.hits = 0
        self.misses = 0

    @staticmethod
    def key(kind: str, owner, arrays) -> tuple:
        h = hashlib.sha256()
        for a in arrays:
            if a is None:
                h.update(b"none;")
                continue
            x = np.ascontiguousarray(a)
            h.update(f"{x.shape}{x.dtype.str};".encode())
            h.update(x.tobytes())
        return (kind, id(owner), h.digest())

    def get(self, key):
        entry = self.entries.get(key)
        if entry is None:
            self.misses += 1
            return None
        self.entries.move_to_end(key)
        self.hits += 1
        return entry

    def put(self, key, rig, value, nbytes: int) -> None:
        if nbytes > self.max_bytes:
            return
        self.entries[key] = (rig, value, nbytes)
        self.bytes += nbytes
        while self.bytes > self.max_bytes and self.entries:
            _, (_, _, b) = self.entries.popitem(last=False)
            self.bytes -= b


_ACTIVE: contextvars.ContextVar[RunCache | None] = contextvars.ContextVar("dlsq_run_cache", default=None)


@contextlib.contextmanager
def run_cache(max_bytes: int = DEFAULT_MAX_BYTES):
    """Activate a cache for the block (a nested call keeps the outer one); yields the cache."""
    outer = _ACTIVE.get()
    if outer is not None:
        yield outer
        return
    cache = RunCache(max_bytes)
    token = _ACTIVE.set(cache)
    try:
        yield cache
    finally:
        _ACTIVE.reset(token)


def _freeze(value) -> int:
    """Make the arrays of ``value`` read-only (shared results must not be changed in place);
    return their total size in bytes."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
        return value.nbytes
    if isinstance(value, (tuple, list)):
        return sum(_freeze(v) for v in value)
    if isinstance(value, dict):
        return sum(_freeze(v) for v in value.values())
    if hasattr(value, "__dataclass_fields__"):
        return sum(_freeze(getattr(value, f)) for f in value.__dataclass_fields__)
    return 0


def shared(kind: str, owner, arrays, compute: Callable[[], Any]):
    """``compute()``, or the result of the same ``kind`` for the same ``owner`` object (a rig, or
    None) and bit-identical ``arrays`` (a sample array, or a tuple of coefficient arrays) computed
    earlier in the active :func:`run_cache` (no cache active: always ``compute()``)."""
    cache = _ACTIVE.get()
    if cache is None:
        return compute()
    if isinstance(arrays, np.ndarray):
        arrays = (arrays,)
    key = RunCache.key(kind, owner, arrays)
    entry = cache.get(key)
    if entry is not None:
        return entry[1]
    value = compute()
    cache.put(key, owner, value, _freeze(value))
    return value

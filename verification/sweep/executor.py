"""Executors of a sweep: a local process pool, or Dask distributed.

Both run :func:`dlsq.verification.sweep.run_variant` once per variant and call
``on_done(summary, done, total)`` as each variant finishes (the CLI prints progress on stderr).  A
variant that raises is recorded with :func:`~dlsq.verification.sweep.error_summary` and the others go
on.

Memory per worker is bounded:

* ``local``: a :class:`concurrent.futures.ProcessPoolExecutor` (``forkserver`` start, all cores by
  default) whose workers each run one variant and are then replaced (``max_tasks_per_child=1``, so
  nothing accumulates), with an address-space limit (``RLIMIT_AS``) of ``memory_bytes`` set in each
  worker: a variant that needs more gets a ``MemoryError``, recorded as that variant's error.
* ``dask``: ``dask.distributed.Client(address)`` on an existing scheduler, or a ``LocalCluster``
  (``n_workers`` processes, one thread each, ``memory_limit=memory_bytes`` per worker, no
  dashboard) started and closed by the tool.  Dask's nanny restarts a worker that exceeds its limit.

BLAS is pinned to one thread per worker (``OPENBLAS_NUM_THREADS`` and friends, as Dask's nanny
does): the parallelism is across variants, and N workers x N BLAS threads would oversubscribe.
"""
from __future__ import annotations

import os
import time
import traceback
from dataclasses import dataclass
from typing import Callable

from dlsq.models.errors import InputError

from dlsq.verification.sweep import VariantSpec, error_summary, run_variant

__all__ = ["Executor", "parse_executor", "run_variants", "DEFAULT_MEMORY_BYTES", "THREAD_VARS"]

#: Default memory bound of one worker (bytes).
DEFAULT_MEMORY_BYTES = 4 * 1024 ** 3
#: Environment variables that pin a worker's BLAS/OpenMP to one thread.
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class Executor:
    kind: str                     # "local" | "dask"
    address: str | None = None    # dask scheduler address (tcp://HOST:PORT), None: LocalCluster
    workers: int | None = None
    memory_bytes: int = DEFAULT_MEMORY_BYTES

    def describe(self) -> dict:
        """The sweep.json ``executor`` record."""
        if self.kind == "local":
            return {"kind": "local", "pool": "concurrent.futures.ProcessPoolExecutor (forkserver)",
                    "workers": self.workers, "memory_limit_bytes": self.memory_bytes}
        started = "dask.distributed.LocalCluster (started and closed by dlsq)"
        return {"kind": "dask", "address": self.address,
                "cluster": "existing scheduler" if self.address else started,
                "workers": self.workers, "memory_limit_bytes": None if self.address else self.memory_bytes}


def parse_executor(text: str, workers: int | None, memory_bytes: int = DEFAULT_MEMORY_BYTES) -> Executor:
    """``local`` | ``dask`` | ``dask://HOST:PORT`` -> :class:`Executor` (``InputError`` otherwise)."""
    n = workers or os.cpu_count() or 1
    if text == "local":
        return Executor("local", None, n, memory_bytes)
    if text == "dask" or text.startswith("dask://"):
        try:
            import dask.distributed  # noqa: F401  (optional extra: fail before any computation)
        except ImportError:
            raise InputError.single("--executor", None, "--executor", "Dask is not installed", text,
                                    "pip install 'dlsq[dask]', or --executor local") from None
        if text == "dask":
            return Executor("dask", None, n, memory_bytes)
        hostport = text[len("dask://"):]
        host, _, port = hostport.rpartition(":")
        if not host or not port.isdigit():
            raise InputError.single("--executor", None, "--executor", "bad Dask scheduler address", text,
                                    "dask://HOST:PORT, e.g. dask://127.0.0.1:8786")
        return Executor("dask", f"tcp://{host}:{port}", workers, memory_bytes)
    raise InputError.single("--executor", None, "--executor", "unknown executor", text,
                            "local, dask or dask://HOST:PORT")


#: Seconds to wait for an existing Dask scheduler (``dask://HOST:PORT``) to accept a connection.
CONNECT_TIMEOUT_S = 5.0


def check_reachable(ex: Executor, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """An existing Dask scheduler accepts a TCP connection within ``timeout_s``; otherwise
    ``InputError`` (exit 2, one line) before any computation."""
    if ex.kind != "dask" or ex.address is None:
        return
    import socket

    host, _, port = ex.address[len("tcp://"):].rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except (OSError, OverflowError, ValueError) as exc:
        why = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        raise InputError.single("--executor", None, "--executor",
                                f"cannot reach the Dask scheduler at {ex.address} ({why})",
                                f"dask://{host}:{port}",
                                "a running scheduler (`dask scheduler --port PORT`), or --executor local "
                                "or dask") from None


def _describe_error(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".strip()


def _limited_worker(memory_bytes: int) -> None:
    """Pool initializer: bound the worker's address space."""
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = memory_bytes if hard == resource.RLIM_INFINITY else min(memory_bytes, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))


def run_guarded(spec: VariantSpec) -> dict:
    """:func:`run_variant`, with any exception turned into the variant's error record."""
    t0 = time.perf_counter()
    try:
        return run_variant(spec)
    except MemoryError:
        return error_summary(spec, "MemoryError: the variant exceeded the worker's memory limit",
                             time.perf_counter() - t0)
    except Exception as exc:  # one broken variant must not stop the sweep
        tail = traceback.format_exc(limit=-2).strip().splitlines()[-3:]
        return error_summary(spec, _describe_error(exc) + " [" + " | ".join(s.strip() for s in tail[:-1]) + "]",
                             time.perf_counter() - t0)


class _PinnedThreads:
    """Set the THREAD_VARS (unless the user set them) while the workers are started."""

    def __enter__(self):
        self.saved = {k: os.environ.get(k) for k in THREAD_VARS}
        for k in THREAD_VARS:
            os.environ.setdefault(k, "1")
        return self

    def __exit__(self, *exc):
        for k, v in self.saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _run_local(specs, ex: Executor, on_done) -> list[dict]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["dlsq.verification.sweep.executor"])
    out = []
    with _PinnedThreads(), ProcessPoolExecutor(max_workers=min(ex.workers, len(specs)), mp_context=ctx,
                                               max_tasks_per_child=1, initializer=_limited_worker,
                                               initargs=(ex.memory_bytes,)) as pool:
        futures = {pool.submit(run_guarded, s): s for s in specs}
        for fut in as_completed(futures):
            try:
                res = fut.result()
            except Exception as exc:   # the worker process died (killed, crashed)
                res = error_summary(futures[fut], f"worker failed: {_describe_error(exc)}")
            out.append(res)
            on_done(res, len(out), len(specs))
    return out


def _run_dask(specs, ex: Executor, on_done) -> list[dict]:
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    with _PinnedThreads():
        if ex.address is None:
            cluster = LocalCluster(n_workers=min(ex.workers, len(specs)), threads_per_worker=1, processes=True,
                                   memory_limit=ex.memory_bytes, dashboard_address=None)
            client = Client(cluster)
        else:
            try:
                client = Client(ex.address, timeout=f"{CONNECT_TIMEOUT_S:g}s")
            except (OSError, TimeoutError) as exc:   # gone since check_reachable: exit 2, one line
                raise InputError.single("--executor", None, "--executor",
                                        f"cannot connect to the Dask scheduler at {ex.address} "
                                        f"({_describe_error(exc)})", ex.address,
                                        "a running scheduler, or --executor local or dask") from None
    out = []
    try:
        futures = client.map(run_guarded, specs, pure=False, key=[f"dlsq-variant-{s.index}" for s in specs])
        by_key = {f.key: s for f, s in zip(futures, specs)}
        for fut in as_completed(futures):
            try:
                res = fut.result()
            except Exception as exc:   # worker lost / killed over its memory limit
                res = error_summary(by_key[fut.key], f"dask task failed: {_describe_error(exc)}")
            out.append(res)
            on_done(res, len(out), len(specs))
            fut.release()
    finally:
        client.close()
        if cluster is not None:
            import logging

            nanny = logging.getLogger("distributed.nanny")
            level = nanny.level
            nanny.setLevel(logging.ERROR)     # "still alive after 4 s, killing" at shutdown is routine
            try:
                cluster.close()
            finally:
                nanny.setLevel(level)
    return out


def run_variants(specs, ex: Executor, on_done: Callable[[dict, int, int], None] | None = None) -> list[dict]:
    """Qualify every variant on the executor; the summaries in variant order."""
    on_done = on_done or (lambda res, i, n: None)
    specs = list(specs)
    if not specs:
        return []
    run = _run_local if ex.kind == "local" else _run_dask
    out = run(specs, ex, on_done)
    return sorted(out, key=lambda r: r["index"])

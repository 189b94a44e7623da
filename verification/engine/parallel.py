"""Independent parts of a qualification run on several cores (forked worker processes).

A qualification's parts are independent of each other: every requirement's evaluation (sampling,
certificate, search), the report's rig-only evidence (QFT bounds, the integrated simulation's time
histories) and the consistency analysis read the rig and the requirement set and write nothing
shared.  :func:`run` evaluates such parts in ``jobs`` worker processes forked from the calling
process, so the workers start at once with everything already imported and loaded, and returns the
results in the order of the parts: the record is the same bytes whatever the number of jobs or the
order in which the parts finish (``tests/test_parallel.py`` compares whole records).

Only an index crosses into a worker (the parts and the function are inherited through the fork);
the results come back pickled.  An exception raised by a part is captured in the worker and
re-raised by :meth:`Done.value` in the calling process, where the sequential code would have seen
it.  Where ``fork`` is not available (Windows, some macOS configurations), or with ``jobs=1``,
the parts run one after another in the calling process.

Each worker has its own copy of the per-run cache (:mod:`verification.cache`), so two workers may
compute the same closed-loop poles; the values are bit-identical either way.  Peak memory is that
of ``jobs`` parts at once.
"""
from __future__ import annotations

import gc
import multiprocessing as _mp
import os
import pickle
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from dlsq.verification import evidence
from dlsq.verification.engine import requirement

__all__ = ["run", "Done", "WorkerLost", "available_jobs", "fork_available", "evaluate"]

_WORK: tuple | None = None       # (function, parts) of the run in progress: inherited by the fork


class WorkerLost(RuntimeError):
    """A worker process ended before returning its part (killed by a signal, e.g. out of memory)."""


def available_jobs() -> int:
    """The cores this process may run on (its CPU affinity where the OS reports it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def fork_available() -> bool:
    return "fork" in _mp.get_all_start_methods()


@dataclass(frozen=True)
class Done:
    """A part's result, or the exception it raised."""
    result: Any = None
    error: BaseException | None = None

    def value(self):
        if self.error is not None:
            raise self.error
        return self.result


def _capture(fn, part) -> Done:
    try:
        return Done(fn(part))
    except Exception as exc:      # re-raised in the calling process by Done.value()
        try:
            pickle.dumps(exc)
        except Exception:
            exc = RuntimeError(f"{type(exc).__name__}: {exc}")
        return Done(error=exc)


def _one_blas_thread() -> None:
    """Worker start: one BLAS thread per worker.  ``jobs`` workers already fill the cores, and
    OpenBLAS's own threads (two per process on a 2-core machine, spinning while they wait) would
    compete with the other worker: measured, the per-sample CPU cost of a two-worker run rose
    by half.  ``threadpoolctl`` sets the libraries already loaded, the variables those loaded later."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)


def _in_worker(i: int) -> Done:
    fn, parts = _WORK
    return _capture(fn, parts[i])


def run(fn: Callable, parts: Sequence, jobs: int, on_done: Callable[[int, Done], None] | None = None,
        idle: Callable[[], Any] | None = None) -> list[Done]:
    """``[Done(fn(part)) for part in parts]``, computed by up to ``jobs`` forked workers.

    ``on_done(i, done)`` is called in the calling process as each part finishes (in completion
    order).  The parts are handed out in the order given: put the longest first.  ``idle()`` is
    called once in the calling process after the workers have started, while they compute: work
    the caller needs afterwards and may do early (an optimisation only: it is not called when the
    parts run in this process, and what it raises is ignored, the caller's own later call meeting
    the error)."""
    global _WORK
    jobs = int(jobs)
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1. Found: {jobs}")
    out: list[Done | None] = [None] * len(parts)

    def sequential() -> list:
        for i, part in enumerate(parts):
            out[i] = _capture(fn, part)
            if on_done is not None:
                on_done(i, out[i])
        return out

    # a run inside a part (a worker's own nested run) stays in its process
    if jobs == 1 or len(parts) <= 1 or not fork_available() or _WORK is not None:
        return sequential()
    _WORK = (fn, tuple(parts))
    try:
        try:
            # the fork context forks every worker up front, before the executor starts its threads
            pool = ProcessPoolExecutor(max_workers=min(jobs, len(parts)), mp_context=_mp.get_context("fork"),
                                       initializer=_one_blas_thread)
        except (OSError, ImportError, NotImplementedError) as exc:     # e.g. no working /dev/shm semaphores
            warnings.warn(f"worker processes not available ({type(exc).__name__}: {exc}): the {len(parts)} "
                          "parts run one after another in this process", RuntimeWarning, stacklevel=2)
            return sequential()
        with pool as ex:
            # every object alive now is inherited by the workers: frozen at the fork (gc.freeze's
            # documented use), their collections skip them and leave their pages shared; the
            # fork context forks every worker at the first submit, so this process unfreezes after it
            freeze = gc.get_freeze_count() == 0
            if freeze:
                gc.freeze()
            try:
                futures = {ex.submit(_in_worker, i): i for i in range(len(parts))}
            finally:
                if freeze:
                    gc.unfreeze()
            if idle is not None:
                try:
                    idle()
                except Exception:  # an early start only: the caller redoes it and meets the error
                    pass
            try:
                for f in as_completed(futures):
                    i = futures[f]
                    out[i] = f.result()
                    if on_done is not None:
                        on_done(i, out[i])
            except BrokenProcessPool as exc:
                raise WorkerLost(f"a worker process ended before returning its part ({exc}; killed by a "
                                 "signal, e.g. out of memory?); rerun with --jobs 1 to evaluate in one "
                                 "process") from exc
    finally:
        _WORK = None
    return out


#: Parts that share a cache or scipy's heavy imports are evaluated together, in one worker: the
#: simulation requirements (the simulations of their scope, ``checks.simulation``) with the
#: report's integrated-simulation evidence; the QFT design requirements with the report's QFT
#: evidence and the consistency analysis, which evaluates the QFT design check too (the templates,
#: ``models.qft_templates``); and the requirements that will run a worst-case search because their
#: check has no certificate procedure (``scipy.optimize``).  scipy.integrate imports scipy.optimize
#: and scipy.spatial (the templates' k-d tree) with scipy's linalg, sparse and special: ~0.3-0.5 s
#: of CPU that a second worker would spend again.  Key: check kind, "producer:<evidence key>",
#: "analyse" or "search".
_SHARED = {"simulation": "scipy", "producer:integrated_simulation": "scipy", "design": "scipy",
           "producer:qft": "scipy", "analyse": "scipy", "search": "scipy"}
#: scheduling order, longest first, so that the last parts handed out are the shortest and the
#: workers finish together (the results do not depend on it): the shared group, the certified
#: time-domain requirements, the rig-only evidence, then the frequency checks by their measured
#: cost on the paper's rig (sampling and certificate: tracking envelope ~0.55 s of CPU, phase
#: margin ~0.35, M-circle ~0.2, gain margin ~0.15, steady-state error and stability ~0.03), the
#: consistency analysis, the rest
_ORDER = {"scipy": 0, "time": 1, "producer": 2, "tracking_envelope": 3, "phase_margin": 4, "m_circle_peak": 5,
          "gain_margin": 6, "analyse": 7, "bandwidth": 7}
_LAST = 8


def _searches(req, kind: str) -> bool:
    """Will the requirement's evaluation run the worst-case search whatever its certificate? (Its
    check has no certificate procedure; a certificate that is refused at run time also leads to a
    search, which then imports scipy.optimize in whichever worker it runs.)"""
    from dlsq.verification.certify import CERTIFIABLE

    return (kind not in ("simulation", "design") and bool(getattr(req.verification.scope, "worst_case_search", False))
            and req.verification.check not in CERTIFIABLE)


def _kind(req) -> str:
    from dlsq.verification.catalog import get_check

    try:
        return get_check(req.verification.check).kind
    except Exception:              # an unknown check: evaluate_requirement records the error
        return ""


def parts_of(reqs, rig, collect_evidence: bool, default_collect: bool) -> list[tuple]:
    """The parts of a qualification, longest first: tuples of items ("requirement", req),
    ("producer", key, name, function of the rig), ("evidence",) (``evidence.rig_evidence``) or
    ("analyse",)."""
    groups: dict = {}              # shared key or unique id -> (order, [items])

    def add(key: str, order: int, item) -> None:
        groups.setdefault(key, (order, []))[1].append(item)

    for k, req in enumerate(reqs):
        if req.verification.method == "decomposition":
            continue
        kind = _kind(req)
        shared = _SHARED.get("search" if _searches(req, kind) else kind)
        order = _ORDER.get(shared or req.verification.check, _ORDER.get(kind, _LAST))
        add(shared or f"requirement {k}", order, ("requirement", req))
    if collect_evidence and default_collect:
        for key, (name, producer) in evidence.default_producers(rig).items():
            shared = _SHARED.get(f"producer:{key}")
            add(shared or f"producer {key}", _ORDER.get(shared, _ORDER["producer"]), ("producer", key, name, producer))
    if collect_evidence:
        if default_collect:
            add("evidence", _ORDER["producer"], ("evidence",))
        shared = _SHARED.get("analyse")
        add(shared or "analyse", _ORDER.get(shared, _ORDER["analyse"]), ("analyse",))
    ordered = sorted(groups.values(), key=lambda g: g[0])        # stable: first seen first within a class
    return [tuple(items) for _, items in ordered]


def evaluate(rig, reqs, jobs, progress, chunk_progress, collect_evidence, default_collect, analyse,
             idle=None, **kw) -> tuple[dict, dict]:
    """The requirements' outcomes, and the evidence producers / consistency analysis as computed
    by ``jobs`` workers: ``{"producers": {key: (name, function returning the worker's result)},
    "analyse": Done}`` (producers in ``evidence.default_producers`` order)."""
    parts = parts_of(reqs, rig, collect_evidence, default_collect)
    n = len(reqs)
    finished = [0]

    def item(it):
        if it[0] == "requirement":
            req = it[1]
            step = None if chunk_progress is None else (lambda d, t, rid=req.id: chunk_progress(rid, d, t))
            return requirement.evaluate_requirement(rig, req, progress=step, **kw)
        if it[0] == "producer":
            return it[3](rig)
        if it[0] == "evidence":
            effective = tuple(requirement.effective_requirement(r, kw.get("samples"), kw.get("seed")) for r in reqs)
            return evidence.rig_evidence(rig, effective)
        return list(analyse(rig, reqs))

    def work(part):                # each item's own result or exception
        return [_capture(item, it) for it in part]

    def done(i, d):
        for it in parts[i]:
            if it[0] == "requirement" and progress is not None:
                finished[0] += 1
                progress(finished[0], n, it[1].id)

    results = run(work, parts, jobs, done, idle)
    outcomes, early, produced = {}, {}, {}
    for part, d in zip(parts, results):
        for it, one in zip(part, d.value()):
            if it[0] == "requirement":
                outcomes[it[1].id] = one.value()
            elif it[0] == "producer":
                # evidence.collect records a producer's failure as a note, as if it had raised there
                produced[it[1]] = (it[2], lambda _rig, one=one: one.value())
            elif it[0] == "evidence":
                early["evidence"] = one       # Done: evidence.collect's ``base`` (or what it raised)
            else:
                early["analyse"] = one
    if collect_evidence and default_collect:
        early["producers"] = {key: produced[key] for key in evidence.default_producers(rig) if key in produced}
    for req in reqs:                  # decomposition requirements: progress as in the sequential run
        if req.verification.method == "decomposition" and progress is not None:
            finished[0] += 1
            progress(finished[0], n, req.id)
    return outcomes, early

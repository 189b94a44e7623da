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

import multiprocessing as _mp
import os
import pickle
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from dlsq.verification import evidence
from dlsq.verification.engine import requirement

__all__ = ["run", "Done", "available_jobs", "fork_available", "evaluate"]

_WORK: tuple | None = None       # (function, parts) of the run in progress: inherited by the fork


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


def _in_worker(i: int) -> Done:
    fn, parts = _WORK
    return _capture(fn, parts[i])


def run(fn: Callable, parts: Sequence, jobs: int, on_done: Callable[[int, Done], None] | None = None) -> list[Done]:
    """``[Done(fn(part)) for part in parts]``, computed by up to ``jobs`` forked workers.

    ``on_done(i, done)`` is called in the calling process as each part finishes (in completion
    order).  The parts are handed out in the order given: put the longest first."""
    global _WORK
    jobs = int(jobs)
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1. Found: {jobs}")
    out: list[Done | None] = [None] * len(parts)
    if jobs == 1 or len(parts) <= 1 or not fork_available():
        for i, part in enumerate(parts):
            out[i] = _capture(fn, part)
            if on_done is not None:
                on_done(i, out[i])
        return out
    if _WORK is not None:
        raise RuntimeError("verification.engine.parallel.run is not reentrant")
    _WORK = (fn, tuple(parts))
    try:
        # the fork context forks every worker up front, before the executor starts its threads
        with ProcessPoolExecutor(max_workers=min(jobs, len(parts)), mp_context=_mp.get_context("fork")) as ex:
            futures = {ex.submit(_in_worker, i): i for i in range(len(parts))}
            for f in as_completed(futures):
                i = futures[f]
                out[i] = f.result()
                if on_done is not None:
                    on_done(i, out[i])
    finally:
        _WORK = None
    return out


#: scheduling order of the parallel parts (longest first; the results do not depend on it): the
#: certified time-domain requirements, the simulation requirements (one part: they share the
#: simulations), the rig-only evidence, the tracking envelope, the consistency analysis, the rest
_PART_ORDER = {"time": 0, "simulation": 1, "producer": 2, "tracking_envelope": 3, "analyse": 4}


def _parallel_parts(reqs, collect_evidence: bool, default_collect: bool, rig) -> list[tuple]:
    """(order, kind, payload) parts of a parallel run (see :func:`_evaluate_parallel`)."""
    from dlsq.verification.catalog import get_check

    parts, sims = [], []
    for req in reqs:
        if req.verification.method == "decomposition":
            continue
        try:
            kind = get_check(req.verification.check).kind
        except Exception:          # an unknown check: evaluate_requirement records the error
            kind = ""
        if kind == "simulation":
            sims.append(req)
            continue
        key = req.verification.check if req.verification.check in _PART_ORDER else kind
        parts.append((_PART_ORDER.get(key, 5), "requirements", (req,)))
    if sims:
        parts.append((_PART_ORDER["simulation"], "requirements", tuple(sims)))
    if collect_evidence and default_collect:
        for key, (name, producer) in evidence.default_producers(rig).items():
            parts.append((_PART_ORDER["producer"], "producer", (key, name, producer)))
    if collect_evidence:
        parts.append((_PART_ORDER["analyse"], "analyse", None))
    return sorted(parts, key=lambda p: p[0])      # stable: the set's order within a class


def evaluate(rig, reqs, jobs, progress, chunk_progress, collect_evidence, default_collect, analyse,
                       **kw) -> tuple[dict, dict]:
    """The requirements' outcomes, and the evidence producers / consistency analysis as computed
    by ``jobs`` workers: ``{"producers": {key: (name, function returning the worker's result)},
    "analyse": Done}``."""
    parts = _parallel_parts(reqs, collect_evidence, default_collect, rig)
    n = len(reqs)
    finished = [0]

    def work(part):
        _, kind, payload = part
        if kind == "requirements":
            out = []
            for req in payload:
                step = None if chunk_progress is None else (lambda d, t, rid=req.id: chunk_progress(rid, d, t))
                out.append(requirement.evaluate_requirement(rig, req, progress=step, **kw))
            return out
        if kind == "producer":
            return payload[2](rig)
        return list(analyse(rig, reqs))

    def done(i, d):
        _, kind, payload = parts[i]
        if kind == "requirements" and progress is not None:
            for req in payload:
                finished[0] += 1
                progress(finished[0], n, req.id)

    results = run(work, parts, jobs, done)
    outcomes, early, producers = {}, {}, {}
    for (_, kind, payload), d in zip(parts, results):
        if kind == "requirements":
            for req, o in zip(payload, d.value()):
                outcomes[req.id] = o
        elif kind == "producer":
            # evidence.collect records a producer's failure as a note, as if it had raised there
            producers[payload[0]] = (payload[1], lambda _rig, d=d: d.value())
        else:
            early["analyse"] = d
    if collect_evidence and default_collect:
        early["producers"] = producers
    for req in reqs:                  # decomposition requirements: progress as in the sequential run
        if req.verification.method == "decomposition" and progress is not None:
            finished[0] += 1
            progress(finished[0], n, req.id)
    return outcomes, early

"""Parallel qualification (verification.engine.parallel): the same record for any number of jobs."""
from __future__ import annotations

import os

import pytest

from dlsq.models import load_rig
from dlsq.verification.engine import parallel, qualify
from dlsq.verification.requirements import SHIPPED_REQUIREMENTS_DIR, load_requirements

needs_fork = pytest.mark.skipif(not parallel.fork_available(), reason="no fork start method on this platform")


def _square(x):
    if x == 3:
        raise ValueError("three is refused")
    return x * x, os.getpid()


class _Unpicklable(Exception):
    def __reduce__(self):
        raise TypeError("not picklable")


def _raise_unpicklable(x):
    raise _Unpicklable(f"part {x}")


@pytest.mark.parametrize("jobs", [1, 2, 3])
def test_results_in_part_order_and_errors_reraised(jobs):
    seen = []
    out = parallel.run(_square, list(range(6)), jobs, lambda i, d: seen.append(i))
    assert sorted(seen) == list(range(6))
    for i, d in enumerate(out):
        if i == 3:
            with pytest.raises(ValueError, match="three is refused"):
                d.value()
        else:
            assert d.value()[0] == i * i


@needs_fork
def test_parts_run_in_forked_workers():
    pids = {d.value()[1] for d in parallel.run(_square, [0, 1, 2, 4, 5], 2)}
    assert os.getpid() not in pids
    assert all(d.value()[1] == os.getpid() for d in parallel.run(_square, [0, 1], 1))


@needs_fork
def test_unpicklable_exception_becomes_runtime_error_with_its_text():
    (d,) = parallel.run(_raise_unpicklable, [7], 2)[:1]
    with pytest.raises(RuntimeError, match=r"_Unpicklable: part 7"):
        d.value()


def test_jobs_below_one_is_an_error():
    with pytest.raises(ValueError, match="jobs must be at least 1"):
        parallel.run(_square, [1], 0)


def _stable(record: dict):
    """The record without what legitimately differs between two runs (clock times)."""
    if isinstance(record, dict):
        return {k: _stable(v) for k, v in record.items() if k not in ("duration_s", "started_at", "finished_at")}
    if isinstance(record, list):
        return [_stable(v) for v in record]
    return record


@pytest.mark.slow
@needs_fork
def test_qualify_record_is_the_same_for_one_and_two_jobs():
    """Every verdict, worst value, certificate, evidence and consistency finding: same JSON."""
    rig, reqs = load_rig(), load_requirements(SHIPPED_REQUIREMENTS_DIR)
    progress = []
    one = qualify(rig, reqs, samples=40, seed=3, jobs=1).to_json()
    two = qualify(rig, reqs, samples=40, seed=3, jobs=2,
                  progress=lambda i, n, rid: progress.append((i, n, rid))).to_json()
    assert _stable(one) == _stable(two)
    assert [p[0] for p in progress] == list(range(1, len(reqs) + 1))
    assert sorted(p[2] for p in progress) == sorted(r.id for r in reqs)
    assert any(r.get("certificate") for r in two["requirements"])       # certificates were compared too
    assert two["evidence"].get("integrated_simulation") and two["consistency"] is not None


def test_qualify_rejects_jobs_below_one():
    with pytest.raises(ValueError, match="jobs must be at least 1"):
        qualify(load_rig(), load_requirements(SHIPPED_REQUIREMENTS_DIR), jobs=0)


def test_chunk_progress_in_a_worker_names_the_requirement_without_a_stale_count():
    import io

    from dlsq.progress import Progress

    out = io.StringIO()
    Progress(out, tty=True).chunk("DLS-FRQ-006", 5000, 10200)       # a worker's copy: no requirement seen
    assert "DLS-FRQ-006" in out.getvalue() and "5000/10200 samples" in out.getvalue()
    assert "[0/0]" not in out.getvalue()


def test_parts_cover_every_requirement_once_and_keep_cache_sharers_together():
    from dlsq.verification.engine.parallel import parts_of

    rig, reqs = load_rig(), load_requirements(SHIPPED_REQUIREMENTS_DIR)
    parts = parts_of(reqs, rig, True, True)
    ids = [it[1].id for p in parts for it in p if it[0] == "requirement"]
    expected = [r.id for r in reqs if r.verification.method != "decomposition"]
    assert sorted(ids) == sorted(expected) and len(ids) == len(set(ids))
    sims = [p for p in parts if any(it[0] == "requirement" and it[1].id.startswith("DLS-SIM") for it in p)]
    assert len(sims) == 1                                   # the simulation requirements share one part
    (qft,) = [p for p in parts if any(it[0] == "producer" and it[1] == "qft" for it in p)]
    assert any(it[0] == "requirement" and it[1].verification.check == "qft_nominal_design" for it in qft)
    assert any(it[0] == "analyse" for it in qft)           # evaluates the QFT design check too
    assert sum(it[0] == "analyse" for p in parts for it in p) == 1
    # the integrated-simulation evidence runs with the simulation requirements, and with them the QFT
    # group (scipy imported once); the bandwidth is certified, so it is not searched there
    assert any(it[0] == "producer" and it[1] == "integrated_simulation" for it in sims[0])
    assert sims[0] is qft and not any(it[0] == "requirement" and it[1].verification.check == "bandwidth" for it in qft)
    assert not any(it[0] == "requirement" and it[1].verification.check in ("overshoot", "gain_margin") for it in qft)
    assert sum(it[0] == "evidence" for p in parts for it in p) == 1      # the rig-only figure data
    bare = parts_of(reqs, rig, False, True)                 # no evidence: requirements only
    assert all(it[0] == "requirement" for p in bare for it in p)


def _nested(x):
    return [d.value() for d in parallel.run(_square, [x, x + 1], 2)]


@needs_fork
def test_a_run_inside_a_part_stays_in_its_worker():
    out = [d.value() for d in parallel.run(_nested, [0, 4], 2)]
    assert [[v for v, _ in r] for r in out] == [[0, 1], [16, 25]]
    assert all(len({pid for _, pid in r}) == 1 for r in out)        # each nested run in one process


def test_no_worker_processes_falls_back_to_one_process_with_a_warning(monkeypatch):
    def refuse(*a, **k):
        raise OSError("no semaphores")

    monkeypatch.setattr(parallel, "ProcessPoolExecutor", refuse)
    monkeypatch.setattr(parallel, "fork_available", lambda: True)
    with pytest.warns(RuntimeWarning, match="no semaphores"):
        out = parallel.run(_square, [1, 2], 2)
    assert [d.value() for d in out] == [(1, os.getpid()), (4, os.getpid())]


def _die(x):
    os._exit(9)          # a worker killed mid-part (as by the OOM killer)


@needs_fork
def test_a_worker_that_dies_is_a_clear_error_not_a_hang():
    with pytest.raises(parallel.WorkerLost, match="rerun with --jobs 1"):
        parallel.run(_die, [1, 2], 2)


@needs_fork
def test_cli_exit_3_and_nothing_written_when_a_worker_dies(tmp_path, monkeypatch, capsys):
    from dlsq.cli import main

    monkeypatch.setattr(parallel, "_in_worker", _die)
    out = tmp_path / "out"
    assert main(["qualify", "--jobs", "2", "--out", str(out)]) == 3
    assert "worker process ended" in capsys.readouterr().err
    assert not out.exists()


def _refuse_idle():
    raise RuntimeError("an early start that fails")


@needs_fork
def test_idle_runs_once_in_the_caller_while_workers_compute_and_cannot_break_the_run():
    calls = []
    out = parallel.run(_square, [0, 1, 2], 2, idle=lambda: calls.append(os.getpid()))
    assert calls == [os.getpid()] and [d.value()[0] for d in out] == [0, 1, 4]
    out = parallel.run(_square, [0, 1], 2, idle=_refuse_idle)        # ignored: the caller redoes the work
    assert [d.value()[0] for d in out] == [0, 1]
    parallel.run(_square, [0, 1], 1, idle=lambda: calls.append("sequential"))
    assert "sequential" not in calls                                # nothing runs alongside one process


def _frozen_in_worker(x):
    import gc

    return gc.get_freeze_count() > 0, os.getpid()


@needs_fork
def test_workers_inherit_frozen_objects_and_the_callers_gc_state_is_restored():
    """The objects alive at the fork are frozen for the workers (their collections skip them);
    the calling process unfreezes after the fork, and a caller's own freeze is left alone."""
    import gc

    assert gc.get_freeze_count() == 0
    out = parallel.run(_frozen_in_worker, [0, 1], 2)
    assert all(d.value()[0] for d in out) and all(d.value()[1] != os.getpid() for d in out)
    assert gc.get_freeze_count() == 0
    gc.freeze()
    try:
        parallel.run(_square, [0, 1], 2)
        assert gc.get_freeze_count() > 0            # not unfrozen by the run
    finally:
        gc.unfreeze()


@pytest.mark.slow
def test_fresh_processes_give_the_same_record_for_one_and_two_jobs(tmp_path):
    """Each run in its own interpreter, as a user runs them: the calling process's BLAS (and scipy's
    own OpenBLAS, loaded on first use) must compute with one thread as the workers do -- with its
    default threads the simulation's worst values differed by ~1e-9 (qualify's _one_blas_thread)."""
    import json
    import shutil
    import subprocess
    import sys

    reqs = tmp_path / "reqs"
    reqs.mkdir()
    for rid in ("DLS-SYS-001", "DLS-SIM-002", "DLS-SIM-004", "DLS-FRQ-003"):
        shutil.copy(SHIPPED_REQUIREMENTS_DIR / f"{rid}.yaml", reqs / f"{rid}.yaml")
    records = []
    for jobs in ("1", "2"):
        out = tmp_path / f"out-{jobs}"
        r = subprocess.run([sys.executable, "-m", "dlsq", "qualify", "--requirements", str(reqs), "--samples", "20",
                            "--jobs", jobs, "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=600,
                           env={k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")})
        assert r.returncode in (0, 1), r.stderr
        records.append(_stable(json.loads((out / "results.json").read_text())))
    assert records[0]["requirements"] == records[1]["requirements"]
    assert records[0]["evidence"] == records[1]["evidence"]

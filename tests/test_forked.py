"""dlsq.forked.Forked: a result computed by a forked child, or here when the child cannot deliver it."""
from __future__ import annotations

import os

import pytest

from dlsq.forked import Forked


def test_the_child_computes_on_its_copy_and_the_result_comes_back():
    big = list(range(200_000))                       # more than a pipe holds at once
    job = Forked(lambda: (os.getpid(), sum(big), big[-3:]))
    pid, total, tail = job.result()
    assert pid != os.getpid() and total == sum(big) and tail == big[-3:]


def test_a_failing_child_means_the_call_here_and_its_own_error():
    calls = []

    def fn():
        calls.append(os.getpid())
        raise ValueError("refused")

    job = Forked(fn)
    with pytest.raises(ValueError, match="refused"):
        job.result()
    assert calls == [os.getpid()]                    # the child's attempt died with it; this one is here


def test_without_fork_the_result_is_computed_here(monkeypatch):
    monkeypatch.delattr("os.fork")
    job = Forked(lambda: os.getpid())
    assert job.pid is None and job.result() == os.getpid()


def test_an_unpicklable_result_is_computed_here():
    job = Forked(lambda: (lambda: 1))                 # a lambda does not pickle: the child fails
    assert job.result()() == 1


def test_cancel_reaps_a_child_blocked_on_a_full_pipe():
    job = Forked(lambda: b"x" * (4 << 20))
    pid = job.pid
    job.cancel()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)


def test_a_process_with_other_threads_computes_here():
    import threading

    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        job = Forked(lambda: os.getpid())
        assert job.pid is None and job.result() == os.getpid()
    finally:
        stop.set()
        t.join()

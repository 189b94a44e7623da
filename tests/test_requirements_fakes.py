"""Small temporary checks and stand-ins shared by the requirement, engine, CLI and plugin tests.

Import the fixtures (``from test_requirements_fakes import ...``).  Fake checks are put into the
registry with ``monkeypatch`` so they disappear after each test (the registry meta-test must only
see the real checks).  The fake metric is an analytic function of the sample, so every expected
verdict and worst case below is computed by hand from the box of Eq. 7.
"""
from __future__ import annotations

import sys
import textwrap
import types
from pathlib import Path

import numpy as np
import pytest

from dlsq.verification import registry
from dlsq.verification.registry import CheckSpec, Metric, Option

__all__ = ["fake_checks", "stub_slow", "write_req", "good_doc", "FLOW_GAIN_RANGE"]

#: Eq. 7 flow-gain range, in^3/s/mA (the default rig).
FLOW_GAIN_RANGE = (1.8308, 2.2376)


def _t_metric(rig, samples, *, target, options):
    """Fake metric: 10 x flow gain (so 18.308 .. 22.376 'Hz' on the default rig)."""
    x = np.asarray(samples, dtype=float)
    return Metric(values=10.0 * x[:, 0], valid=np.ones(len(x), bool), at_rad_s=100.0 * x[:, 2])


def _t_invalid(rig, samples, *, target, options):
    """Fake metric: 10 x flow gain, undefined (invalid) where the damping is below 0.6."""
    x = np.asarray(samples, dtype=float)
    valid = x[:, 2] >= 0.6
    reasons = tuple(None if ok else "fake: undefined below zeta 0.6" for ok in valid)
    return Metric(values=np.where(valid, 10.0 * x[:, 0], np.nan), valid=valid, reasons=reasons)


def _t_boom(rig, samples, *, target, options):
    """Fake metric that always raises."""
    raise RuntimeError("fake check exploded")


_FAKES = {
    "t_metric": dict(func=_t_metric, unit="Hz", targets=("closed_loop", "open_loop"), options={
        "drop_db": Option(float, 3.0, "a float option"),
        "mode": Option(str, "a", "a choice option", choices=("a", "b")),
        "points": Option(int, 10, "an int option"),
        "flag": Option(bool, False, "a bool option")}),
    "t_invalid": dict(func=_t_invalid, unit="Hz", targets=("closed_loop",), options={}),
    "t_boom": dict(func=_t_boom, unit="dB", targets=("closed_loop",), options={}),
}


@pytest.fixture
def fake_checks(monkeypatch):
    """Register the fake checks for one test."""
    registry.all_checks()          # load the built-in checks first, so they are not loaded mid-test
    for name, d in _FAKES.items():
        spec = CheckSpec(name, d["func"], d["unit"], d["targets"], "frequency", d["options"], d["func"].__doc__)
        monkeypatch.setitem(registry._REGISTRY, name, spec)
    return sorted(_FAKES)


@pytest.fixture
def stub_slow(monkeypatch):
    """Replace the evidence/consistency producers (other helpers' plot data, seconds per run) and
    give a deterministic worst-case search (returns its first start) when the real one is absent."""
    ev = types.ModuleType("dlsq.verification.evidence")
    ev.collect = lambda rig, requirements, outcomes: {"stub": True}
    monkeypatch.setitem(sys.modules, "dlsq.verification.evidence", ev)
    co = types.ModuleType("dlsq.verification.consistency")
    co.analyse = lambda rig, requirements: []
    monkeypatch.setitem(sys.modules, "dlsq.verification.consistency", co)
    wc = types.ModuleType("dlsq.verification.worst_case")
    calls = []

    def search(spec, rig, *, target, options, sense, starts):
        calls.append(dict(spec=spec.name, target=target, sense=sense, starts=np.array(starts)))
        return types.SimpleNamespace(sample=np.array(starts)[0], evaluations=5)

    wc.search = search
    wc.calls = calls
    monkeypatch.setitem(sys.modules, "dlsq.verification.worst_case", wc)
    return types.SimpleNamespace(evidence=ev, consistency=co, worst_case=wc)


def good_doc(rid="DLS-TST-001", **over) -> str:
    """A valid requirement document on the fake check (YAML text)."""
    d = dict(title="A test requirement", check="t_metric", of="closed_loop", op=">=", value=20, unit="Hz",
             derived="[]", extra="", scope="{nominal: true, vertices: true, random: 0, seed: 1}", method="analysis")
    d.update(over)
    return textwrap.dedent(f"""\
        id: {rid}
        title: {d['title']}
        text: The thing shall do it.
        source: test
        derived_from: {d['derived']}
        verification:
          method: {d['method']}
          check: {d['check']}
          of: {d['of']}
          criterion: {{op: "{d['op']}", value: {d['value']}, unit: {d['unit']}}}
          scope: {d['scope']}
        """) + d["extra"]


def write_req(folder: Path, name: str, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(text, encoding="utf-8")
    return p

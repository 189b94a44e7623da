"""Shared fixtures of the project's tests."""
from __future__ import annotations

import os
import types

import numpy as np
import pytest
from hypothesis import settings

from dlsq.verification import catalog, consistency, evidence, registry, worst_case
from dlsq.verification.registry import CheckSpec
from fakes import FAKES

# In CI (CI=true, as .ci/run is run) Hypothesis draws the same examples every run, so a verdict on a
# submission does not depend on the luck of the draw; a developer's run explores new examples
# each time (and replays any failure from the local example database).
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
    settings.load_profile("ci")


@pytest.fixture
def fake_checks(monkeypatch):
    """Register the fake checks for one test."""
    catalog.all_checks()          # load the built-in checks first, so they are not loaded mid-test
    for name, d in FAKES.items():
        spec = CheckSpec(name, d["func"], d["unit"], d["targets"], "frequency", d["options"], d["func"].__doc__)
        monkeypatch.setitem(registry._REGISTRY, name, spec)
    return sorted(FAKES)


@pytest.fixture
def stub_slow(monkeypatch):
    """Replace the evidence/consistency producers (plot data, seconds per run) and
    give a deterministic worst-case search (returns its first start)."""
    monkeypatch.setattr(evidence, "collect", lambda rig, requirements, outcomes, **kw: {"stub": True})
    monkeypatch.setattr(consistency, "analyse", lambda rig, requirements: [])
    calls = []

    def search(spec, rig, *, target, options, sense, starts):
        calls.append(dict(spec=spec.name, target=target, sense=sense, starts=np.array(starts)))
        return types.SimpleNamespace(sample=np.array(starts)[0], evaluations=5)

    monkeypatch.setattr(worst_case, "search", search)
    search.calls = calls
    return types.SimpleNamespace(evidence=evidence, consistency=consistency, worst_case=worst_case)

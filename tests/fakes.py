"""Small temporary checks and stand-ins shared by the requirement, engine, CLI and plugin tests.

The fixtures built on them (``fake_checks``, ``stub_slow``) live in ``conftest.py``.  Fake checks are
put into the registry with ``monkeypatch`` so they disappear after each test (the registry meta-test
must only see the real checks).  The fake metric is an analytic function of the sample, so every expected
verdict and worst case below is computed by hand from the box of Eq. 7.
"""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
from dlsq.verification.registry import Metric, Option

__all__ = ["FAKES", "write_req", "good_doc", "FLOW_GAIN_RANGE", "PINNED_REQUIREMENTS"]

#: The tests' own copy of the shipped Nam & Hong (2002) requirement set.  Tests that depend on
#: particular requirements (IDs, links, pinned verdicts) read this copy, never ``requirements/``,
#: so a user who adds, changes or removes requirements there (README, "Adding a requirement")
#: keeps the project's own tests green.  Updating it: README, "Pinned expected verdicts".
PINNED_REQUIREMENTS = Path(__file__).resolve().parent / "data" / "pinned-requirements"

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


FAKES = {
    "t_metric": dict(func=_t_metric, unit="Hz", targets=("closed_loop", "open_loop"), options={
        "drop_db": Option(float, 3.0, "a float option"),
        "mode": Option(str, "a", "a choice option", choices=("a", "b")),
        "points": Option(int, 10, "an int option"),
        "flag": Option(bool, False, "a bool option")}),
    "t_invalid": dict(func=_t_invalid, unit="Hz", targets=("closed_loop",), options={}),
    "t_boom": dict(func=_t_boom, unit="dB", targets=("closed_loop",), options={}),
}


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

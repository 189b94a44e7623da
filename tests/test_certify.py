"""Certificates (verification.certify) against independent references, and their refusals.

Reference for a worst value: the registered check (grid scan + bisection / golden section on the
factor-wise response, no value sets) on a dense grid over the box, polished by the bounded
Nelder-Mead search of ``verification.worst_case`` from the grid's three worst points.  A
certificate must bracket it: reference <= upper (sup metrics; >= lower for the margins) to
rounding, and the attained end within the search's resolution of it; width <= the tolerance.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dlsq import models
from dlsq.models.loop import Loops
from dlsq.verification import engine, worst_case
from dlsq.verification.certify import DEFAULT_TOLERANCE, certify
from dlsq.verification.catalog import get_check
from dlsq.verification.requirements import Criterion

#: The widened box with an interior worst case (tests/test_worst_case.py): on the "on the bound"
#: calibration, where the whole widened box is stable (on the default calibration omega_n up to
#: 110 Hz destabilises the loop, which the stability certificate refuses; tested below).
WIDE = ["servo_valve.natural_frequency=[40, 110]"]
WIDE_RIG = "nam-hong-2002-on-bound"
CERTIFIED = [("stability", "closed_loop", "max"), ("gain_margin", "open_loop", "min"),
             ("phase_margin", "open_loop", "min"), ("m_circle_peak", "complementary", "max"),
             ("tracking_envelope", "closed_loop", "max"), ("steady_state_error", "closed_loop", "max")]


def _grid(n0, n1, n2):
    axes = [np.linspace(0, 1, n) for n in (n0, n1, n2)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _reference(rig, name, target, sense, grid=(3, 15, 3)):
    check = get_check(name)
    x = rig.box.from_unit_cube(_grid(*grid))
    m = check(rig, x, target=target)
    assert m.valid.all()
    order = np.argsort(m.values if sense == "min" else -m.values)
    res = worst_case.search(check, rig, target=target, options={}, sense=sense, starts=x[order[:3]])
    grid_worst = m.values[order[0]]
    return min(grid_worst, res.value) if sense == "min" else max(grid_worst, res.value)


@pytest.fixture(scope="module", params=["paper box", "omega_n 40-110 Hz"])
def rig(request):
    if request.param == "paper box":
        return models.load_rig()
    return models.load_rig(WIDE_RIG, overrides=WIDE)


@pytest.mark.slow
@pytest.mark.parametrize("name,target,sense", CERTIFIED)
def test_certificate_brackets_dense_grid_plus_polish(rig, name, target, sense):
    cert = certify(rig, get_check(name), target=target)
    assert cert.certified, cert.reason
    assert cert.upper - cert.lower <= DEFAULT_TOLERANCE + 1e-12
    ref = _reference(rig, name, target, sense)
    # the proof: no point of the box is worse than the proved end (1e-9: rounding of the check)
    if sense == "max":
        assert ref <= cert.upper + 1e-9
        assert cert.lower <= ref + 1e-3          # the attained end: no worse than the reference's
    else:
        assert ref >= cert.lower - 1e-9
        assert cert.upper >= ref - 1e-3
    # and the attained end is a real value of the check at the recorded sample
    if cert.worst_sample is not None and name in ("stability", "m_circle_peak", "tracking_envelope"):
        attained = get_check(name)(rig, np.array([cert.worst_sample]), target=target).values[0]
        end = cert.lower if sense == "max" else cert.upper
        assert attained >= end - 1e-3 if sense == "max" else attained <= end + 1e-3


def test_interior_worst_case_of_the_widened_box_is_bracketed():
    # tests/test_worst_case.py: on omega_n 40-110 Hz the tracking excursion's worst case lies
    # inside the omega_n range (~93 Hz, edge Kq+/z-), >= 1 dB above every vertex.
    rig = models.load_rig(WIDE_RIG, overrides=WIDE)
    check = get_check("tracking_envelope")
    cert = certify(rig, check, target="closed_loop")
    vertex_worst = check(rig, rig.box.vertices(), target="closed_loop").values.max()
    assert cert.certified and cert.lower > vertex_worst + 1.0
    # independent line search along omega_n on the edge (1001 points)
    line = np.repeat(rig.box.high_array[None, :], 1001, axis=0)
    line[:, 2] = rig.box.low_array[2]
    line[:, 1] = np.linspace(rig.box.low_array[1], rig.box.high_array[1], 1001)
    ref = check(rig, line, target="closed_loop").values.max()
    assert cert.lower - 1e-3 <= ref <= cert.upper + 1e-9
    assert 41.0 < cert.worst_sample[1] / (2 * np.pi) < 109.0
    assert cert.cells > 1                           # the box was subdivided to get there


def test_verdict_is_decided_by_the_proved_side():
    rig = models.load_rig()
    check = get_check("m_circle_peak")
    cert = certify(rig, check, target="complementary")
    mid = 0.5 * (cert.lower + cert.upper)
    # a limit inside the interval: refined once (5x finer), then still straddling -> fail
    crit = Criterion(op="<=", value=mid, unit="dB")
    straddle = certify(rig, check, target="complementary", criterion=crit, refine=0)
    assert straddle.certified and straddle.verdict == "fail" and "straddles" in straddle.reason
    refined = certify(rig, check, target="complementary", criterion=crit)
    assert refined.tolerance == pytest.approx(DEFAULT_TOLERANCE / 5)
    assert refined.upper - refined.lower <= DEFAULT_TOLERANCE / 5 + 1e-12
    assert refined.lower <= cert.upper and refined.upper >= cert.lower      # both contain the worst value
    assert refined.lower >= cert.lower - 1e-12      # the attained end only gets worse with refinement
    # a limit below the attained end: every value of the proved interval violates it (no straddle)
    below = certify(rig, check, target="complementary",
                    criterion=Criterion(op="<=", value=cert.lower - 0.001, unit="dB"))
    assert below.certified and below.verdict == "fail" and "every value in the proved interval" in below.reason
    above = certify(rig, check, target="complementary",
                    criterion=Criterion(op="<=", value=cert.upper + 0.01, unit="dB"))
    assert above.verdict == "pass"


def test_engine_fails_a_requirement_whose_samples_pass_but_whose_certificate_straddles():
    rig = models.load_rig()
    from dlsq.verification.requirements import default_requirements_dir, load_requirements

    reqs = {r.id: r for r in load_requirements(default_requirements_dir()[0])}
    base = reqs["DLS-FRQ-005"]
    sampled = engine.evaluate_requirement(rig, base, samples=100, certify=False).worst_case.value
    limit = sampled + 1e-6      # above every sample, closer to the worst than any proof resolves
    crit = Criterion(op="<=", value=limit, unit="dB")
    req = base.model_copy(update={"verification": base.verification.model_copy(update={"criterion": crit})})
    plain = engine.evaluate_requirement(rig, req, samples=100, certify=False)
    assert plain.verdict == "pass"
    out = engine.evaluate_requirement(rig, req, samples=100)
    assert out.verdict == "fail" and out.certified
    assert "straddles" in out.message
    js = out.to_json()
    assert js["certified"] is True
    assert set(js["certificate"]) >= {"method", "lower", "upper", "tolerance", "cells"}
    assert js["certificate"]["lower"] <= js["certificate"]["upper"]


# ---------------------------------------------------------------------------------------------
# refusals: the machinery must say "not certified", never pass what it cannot cover


def test_refuses_frequency_metrics_of_a_box_it_cannot_prove_stable():
    rig = models.load_rig(overrides=["servo_valve.natural_frequency=[40, 150]"])   # unstable corners
    stab = certify(rig, get_check("stability"), target="closed_loop",
                   criterion=Criterion(op="<", value=0, unit="rad/s"))
    assert stab.certified and stab.lower > 0 and stab.verdict == "fail"
    for name, target in (("m_circle_peak", "complementary"), ("gain_margin", "open_loop"),
                         ("phase_margin", "open_loop"), ("tracking_envelope", "closed_loop")):
        cert = certify(rig, get_check(name), target=target)
        assert not cert.certified and cert.lower is None
        assert "stability" in cert.reason


@dataclasses.dataclass(frozen=True)
class _LaggedValveRig(models.Rig):
    """A valve with an extra lag whose corner tracks its natural frequency, 1/(s/w_n + 1): the
    parameters no longer enter affinely after the change of variables."""

    def loops(self, samples):
        lp = super().loops(samples)
        wn = np.asarray(samples, float)[:, 1:2]
        lag = np.hstack([1.0 / wn, np.ones_like(wn)])
        from dlsq.models.tf import polyadd_batch, polymul_batch

        den = polymul_batch(lp.open_den, lag)
        return Loops(lp.plant_num, polymul_batch(lp.plant_den, lag), lp.open_num, den, lp.closed_num,
                     lp.closed_den, lp.sens_num, lp.sens_den, polyadd_batch(den, lp.open_num))


def test_refuses_a_rig_whose_parameters_do_not_enter_affinely():
    base = models.load_rig()
    rig = _LaggedValveRig(**{f.name: getattr(base, f.name) for f in dataclasses.fields(base)})
    for name, target in (("stability", "closed_loop"), ("m_circle_peak", "complementary")):
        cert = certify(rig, get_check(name), target=target)
        assert not cert.certified and cert.lower is None and cert.upper is None
        assert "affinely" in cert.reason or "divisible" in cert.reason


def test_refuses_when_the_node_budget_is_spent():
    rig = models.load_rig()
    cert = certify(rig, get_check("m_circle_peak"), target="complementary", tolerance=1e-6, max_nodes=3000)
    assert not cert.certified and "budget" in cert.reason
    # what it does report is still a proved interval, only too wide
    ref = _reference(rig, "m_circle_peak", "complementary", "max", grid=(3, 5, 3))
    assert cert.lower <= ref + 1e-3 and ref <= cert.upper + 1e-9


def test_simulation_and_unknown_checks_are_not_certified():
    # overshoot and settling_time are certified (tests/test_certify_timedomain.py), the bandwidth too
    # (tests/test_certify_bandwidth.py); the aircraft-integrated simulation is not
    rig = models.load_rig()
    sim = get_check("nz_command_settling")
    cert = certify(rig, sim, target=sim.targets[0])
    assert not cert.certified and "simulation" in cert.reason

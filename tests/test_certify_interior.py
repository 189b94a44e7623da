"""Time-domain certificates on boxes whose worst case is NOT at a vertex, against a reference that
shares no code with the metric kernel (verification.metrics) nor with the certificate.

Reference (this file only): the rig's closed-loop polynomials (``rig.loops``) are factored with
numpy (zeros, poles, gain) and the unit-step response is written in closed form by partial fractions,
y(t) = T(0) + sum_i r_i / p_i exp(p_i t) with r_i the residue of T at the simple pole p_i.  The
overshoot is the maximum of y on a dense time grid (20000 points up to where the modal tail
bound is below 1e-10 |T(0)|), polished by scipy's bounded Brent search on the closed form; the settling time is the
last crossing of the band on that grid, polished by brentq, after checking that the modal tail
cannot leave the band later.  The worst over the box is a dense parameter grid polished by bounded
Nelder-Mead from its best points.  The closed form itself is checked against scipy.signal.step.

Boxes (all proved stable; see the ids):
* the paper rig with the valve damping widened to 0.1-1.0: the worst overshoot (~10.6 %) lies
  INSIDE the flow-gain range (K_qi ~ 2.16 of 1.83-2.24) at zeta = 0.1;
* the paper box widened 1.5x and 2x about its centre in every valve parameter;
* the lead-compensated rig, same 1.5x box.
Asserted: certified: true, lower <= reference <= upper, width <= 0.1 pp; settling time: the certified
upper bound >= the reference worst settling time and <= 1.10x it (``timedomain.SETTLING_RTOL``).
Refusals on widened boxes (a spent budget, a box not proved stable) are recorded as refusals by the
engine: certified false, no certificate verdict, never a certified pass.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize
import scipy.signal

from dlsq import models
from dlsq.verification import engine
from dlsq.verification.catalog import get_check
from dlsq.verification.certify import certify, timedomain
from dlsq.verification.requirements import default_requirements_dir, load_requirements

OVERSHOOT = {"reference": "final_value"}
SETTLING = {"band_percent": 2.0}


def _widened(factor):
    """The paper box, every valve range scaled by ``factor`` about its centre (rig units)."""
    out = []
    for key, lo, hi in (("flow_gain", 1.8308, 2.2376), ("natural_frequency", 40.0, 75.0), ("damping", 0.5, 1.0)):
        c, h = 0.5 * (lo + hi), 0.5 * (hi - lo) * factor
        out.append(f"servo_valve.{key}=[{c - h:.6g}, {c + h:.6g}]")
    return out


BOXES = {
    "paper rig, zeta 0.1-1 (interior K_qi)": ("nam-hong-2002", ["servo_valve.damping=[0.1, 1.0]"]),
    "paper box x1.5": ("nam-hong-2002", _widened(1.5)),
    "paper box x2": ("nam-hong-2002", _widened(2.0)),
    "lead rig, box x1.5": ("nam-hong-2002-lead", _widened(1.5)),
}


class Modal:
    """Closed-form step response of T = num/den (simple poles) by partial fractions."""

    def __init__(self, num, den):
        num, den = np.trim_zeros(np.asarray(num, float), "f"), np.trim_zeros(np.asarray(den, float), "f")
        self.z, self.p = np.roots(num), np.roots(den)
        self.k = num[0] / den[0]
        self.t0 = float(np.polyval(num, 0.0) / np.polyval(den, 0.0))
        p = self.p
        res = np.array([self.k * np.prod(pi - self.z) / np.prod(np.delete(pi - p, i)) for i, pi in enumerate(p)])
        self.c = res / p                      # y(t) = T(0) + sum c_i exp(p_i t)
        assert np.all(p.real < 0)
        self.slow = float(-p.real.max())

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        return self.t0 + (np.exp(np.outer(t, self.p)) @ self.c).real

    def tail(self, t):
        """Upper bound of |y(t') - T(0)| for every t' >= t."""
        return float(np.sum(np.abs(self.c) * np.exp(self.p.real * t)))


def _modal(rig, x):
    lp = rig.loops(np.atleast_2d(x))
    return Modal(lp.closed_num[0], lp.closed_den[0])


def _grid_t(m):
    """Up to where the modal tail bound is below 1e-10 |T(0)| (at least 14 slowest time constants)."""
    t_end = 14.0 / m.slow
    while m.tail(t_end) >= 1e-10 * abs(m.t0):
        t_end *= 1.25
    return np.linspace(0.0, t_end, 20000)


def overshoot_ref(m):
    t = _grid_t(m)
    y = m(t)
    s = np.sign(m.t0)
    k = int(np.argmax(s * y))
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, t.size - 1)]
    r = scipy.optimize.minimize_scalar(lambda u: -s * m(u)[0], bounds=(lo, hi), method="bounded",
                                       options={"xatol": 1e-13})
    peak = max(s * y[k], -r.fun)
    assert m.tail(t[-1]) < 1e-9 * abs(m.t0)          # nothing later can exceed the grid's peak
    return 100.0 * max(0.0, peak - abs(m.t0)) / abs(m.t0)


def settling_ref(m, band=0.02):
    t = _grid_t(m)
    lim = band * abs(m.t0)
    out = np.abs(m(t) - m.t0) > lim
    assert m.tail(t[-1]) < lim                       # the response stays in the band after the grid
    if not out.any():
        return 0.0
    i = int(np.flatnonzero(out)[-1])
    if i == t.size - 1:
        raise AssertionError("response outside the band at the end of the grid")
    return float(scipy.optimize.brentq(lambda u: abs(m(u)[0] - m.t0) - lim, t[i], t[i + 1], xtol=1e-14))


def worst(rig, fn, grid=(7, 9, 7), starts=3):
    """Dense parameter grid + bounded Nelder-Mead polish: (value, parameters)."""
    box = rig.box

    def f(u):
        return -fn(_modal(rig, box.from_unit_cube(np.clip(np.asarray(u, float), 0, 1)[None, :])[0]))

    axes = [np.linspace(0, 1, n) for n in grid]
    u = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    vals = np.array([-f(ui) for ui in u])
    best, best_u = float(vals.max()), u[int(np.argmax(vals))]
    for k in np.argsort(-vals)[:starts]:
        r = scipy.optimize.minimize(f, u[k], method="Nelder-Mead", bounds=[(0, 1)] * 3,
                                    options={"xatol": 1e-6, "fatol": 1e-9, "maxfev": 400})
        if -r.fun > best:
            best, best_u = float(-r.fun), np.clip(r.x, 0, 1)
    return best, box.from_unit_cube(best_u[None, :])[0]


@pytest.fixture(scope="module", params=list(BOXES), ids=list(BOXES))
def case(request):
    name, ov = BOXES[request.param]
    return request.param, models.load_rig(name, overrides=ov)


def test_closed_form_matches_scipy_step():
    rig = models.load_rig(*BOXES["paper box x1.5"])
    x = rig.box.nominal_mid()
    m = _modal(rig, x)
    lp = rig.loops(x[None, :])
    t = np.linspace(0.0, 0.1, 2001)
    _, y = scipy.signal.step((np.trim_zeros(lp.closed_num[0], "f"), np.trim_zeros(lp.closed_den[0], "f")), T=t)
    assert np.max(np.abs(m(t) - y)) <= 1e-6 * abs(m.t0)


@pytest.mark.slow
def test_overshoot_certificate_brackets_the_independent_worst(case):
    label, rig = case
    ref, x_ref = worst(rig, overshoot_ref)
    if "interior" in label:
        lo, hi = rig.box.low_array, rig.box.high_array
        # the worst lies strictly inside the flow-gain range (not at a vertex of the box)
        assert lo[0] + 0.1 * (hi[0] - lo[0]) < x_ref[0] < hi[0] - 0.1 * (hi[0] - lo[0]), x_ref
    cert = certify(rig, get_check("overshoot"), target="closed_loop", options=OVERSHOOT)
    assert cert.certified, cert.reason
    assert cert.upper - cert.lower <= 0.1 + 1e-12
    # the reference is an attained value (<= the true worst <= upper); lower is attained too, so it
    # cannot lie above the true worst, which the polished reference approximates to ~1e-6 pp
    assert cert.lower - 1e-4 <= ref <= cert.upper, (cert.lower, ref, cert.upper)


@pytest.mark.slow
def test_settling_time_certificate_bounds_the_independent_worst(case):
    _, rig = case
    ref, _ = worst(rig, settling_ref)
    cert = certify(rig, get_check("settling_time"), target="closed_loop", options=SETTLING)
    assert cert.certified, cert.reason
    # 1e-9 s: the kernel's and the reference's root finders agree to ~1e-16 s; the upper end is the
    # goal 1.1 x an attained value, so it may sit that close to 1.1 x the reference
    assert ref <= cert.upper <= 1.10 * ref + 1e-9, (ref, cert.lower, cert.upper)
    assert cert.lower <= ref * (1 + 1e-6)


def _requirement(rid):
    return next(r for r in load_requirements(default_requirements_dir()[0]) if r.id == rid)


def test_a_spent_budget_on_a_widened_box_is_a_refusal_not_a_certified_pass(monkeypatch):
    # the informative settling-time requirement passes on its samples; with the step-metric budget
    # cut to 20,000 nodes its certificate cannot complete: recorded as refused, never as certified
    monkeypatch.setattr(timedomain, "MAX_NODES", 20_000)
    rig = models.load_rig(*BOXES["paper box x1.5"])
    out = engine.evaluate_requirement(rig, _requirement("DLS-TIM-002"))
    assert not out.certified
    c = out.certificate
    assert c["verdict"] is None and "budget" in c["reason"]


def test_a_box_not_proved_stable_is_a_refusal_and_does_not_pass():
    # the paper box widened 2.5x about its centre reaches omega_n ~ 13 Hz and zeta ~ 0.13: unstable members
    rig = models.load_rig("nam-hong-2002", overrides=_widened(2.5))
    out = engine.evaluate_requirement(rig, _requirement("DLS-TIM-001"))
    assert not out.certified and out.certificate["verdict"] is None
    assert "stab" in out.certificate["reason"]
    assert out.verdict != "pass"


def _m_peak_ref(rig, x):
    """sup over w of 20 log10 |L/(1+L)| from the rig's open-loop polynomials: a log grid, then a bounded
    Brent polish around the best point (the M-circle quantity of the complementary sensitivity)."""
    lp = rig.loops(np.atleast_2d(x))
    num, den = lp.open_num[0], lp.open_den[0]

    def mag(w):
        s = 1j * np.atleast_1d(w)
        ln = np.polyval(num, s)
        return np.abs(ln / (np.polyval(den, s) + ln))

    w = np.concatenate([[0.0], np.geomspace(1e-2, 1e6, 6000)])
    m = mag(w)
    k = int(np.argmax(m))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
    r = scipy.optimize.minimize_scalar(lambda u: -mag(u)[0], bounds=(lo, hi), method="bounded",
                                       options={"xatol": 1e-10})
    return 20.0 * np.log10(max(m[k], -r.fun))


@pytest.mark.slow
def test_frequency_certificates_complete_on_the_widened_lead_box():
    # the paper box x1.5 on the lead rig: the loop passes close to -1 (M-circle peak ~15 dB); these
    # certificates needed ~490,000 and ~560,000 nodes (the budget was 300,000: refused before)
    rig = models.load_rig(*BOXES["lead rig, box x1.5"])
    cert = certify(rig, get_check("m_circle_peak"), target="complementary", options={})
    assert cert.certified, cert.reason
    assert cert.upper - cert.lower <= 0.05 + 1e-9
    box = rig.box

    def f(u):
        return -_m_peak_ref(rig, box.from_unit_cube(np.clip(np.asarray(u, float), 0, 1)[None, :])[0])

    axes = [np.linspace(0, 1, n) for n in (5, 7, 5)]
    u = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    vals = np.array([-f(ui) for ui in u])
    ref = float(vals.max())
    for k in np.argsort(-vals)[:2]:
        r = scipy.optimize.minimize(f, u[k], method="Nelder-Mead", bounds=[(0, 1)] * 3,
                                    options={"xatol": 1e-6, "fatol": 1e-9, "maxfev": 300})
        ref = max(ref, float(-r.fun))
    assert cert.lower - 1e-6 <= ref <= cert.upper, (cert.lower, ref, cert.upper)
    track = certify(rig, get_check("tracking_envelope"), target="closed_loop", options={})
    assert track.certified, track.reason

"""The bandwidth certificate (verification.certify.bandwidth) against an independent reference, and
its refusals.

Reference (this file only, no code of the metric kernel nor of the certificate): the rig's own
closed-loop polynomials (``rig.loops``), |T(jw)| = |num_T(jw)| / |den_T(jw)| by numpy's polyval,
|T(0)| from the constant coefficients; the bandwidth of a member is the first sign change from
above to below of log|T(jw)| - log(|T(0)| 10^(-drop_db/20)) on a log grid of 6000 points over
0.5 rad/s - 20 krad/s (relative spacing 1.8e-3: a dip narrower than that is not seen, which no
box below has), polished by brentq (xtol 1e-13 rad/s, rtol 1e-15).  The worst over a box is a 9 x 9 x 9 grid
(vertices included) polished by bounded Nelder-Mead from its three best points.

Asserted: certified, width <= 0.05 Hz, lower <= reference worst (the proof; 1e-9 for rounding),
the reference worst <= upper + 1e-6 (the attained end is no better than the true worst), and the
upper end is the reference's bandwidth at the certificate's worst sample to 1e-6 relative (the
end is attained there).
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from dlsq import models
from dlsq.verification import engine
from dlsq.verification.catalog import get_check
from dlsq.verification.certify import DEFAULT_TOLERANCE, certify
from dlsq.verification.requirements import default_requirements_dir, load_requirements

W = np.geomspace(0.5, 2e4, 6000)
BW = get_check("bandwidth")


def _poly(rig, x):
    lp = rig.loops(np.atleast_2d(np.asarray(x, float)))
    return [(np.trim_zeros(lp.closed_num[i], "f"), np.trim_zeros(lp.closed_den[i], "f"))
            for i in range(lp.closed_num.shape[0])]


def _log_excess(n, d, drop_db):
    """w -> log|T(jw)| - log(level), the level |T(0)| 10^(-drop_db/20)."""
    lev = abs(np.polyval(n, 0.0) / np.polyval(d, 0.0)) * 10.0 ** (-drop_db / 20.0)
    def g(w):
        s = 1j * np.asarray(w)
        return np.log(np.abs(np.polyval(n, s))) - np.log(np.abs(np.polyval(d, s))) - np.log(lev)
    return g


def ref_bandwidth(rig, x, drop_db=3.0) -> np.ndarray:
    out = []
    for n, d in _poly(rig, x):
        g = _log_excess(n, d, drop_db)
        v = g(W)
        k = np.flatnonzero((v[:-1] >= 0) & (v[1:] < 0))
        out.append(np.inf if not k.size else
                   scipy.optimize.brentq(g, W[k[0]], W[k[0] + 1], xtol=1e-13, rtol=1e-15) / (2 * np.pi))
    return np.array(out)


def ref_worst(rig, drop_db=3.0, n=9):
    axes = [np.linspace(0, 1, n)] * 3
    u = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    x = rig.box.from_unit_cube(u)
    v = ref_bandwidth(rig, x, drop_db)
    lo, hi = rig.box.low_array, rig.box.high_array
    best = float(v.min())
    for j in np.argsort(v)[:3]:
        f = lambda y: float(ref_bandwidth(rig, lo + np.clip(y, 0, 1) * (hi - lo), drop_db)[0])  # noqa: E731
        r = scipy.optimize.minimize(f, u[j], method="Nelder-Mead",
                                    options={"xatol": 1e-7, "fatol": 1e-10, "maxiter": 300})
        best = min(best, float(r.fun))
    return best


def _widened(factor):
    out = []
    for key, lo, hi in (("flow_gain", 1.8308, 2.2376), ("natural_frequency", 40.0, 75.0), ("damping", 0.5, 1.0)):
        c, h = 0.5 * (lo + hi), 0.5 * (hi - lo) * factor
        out.append(f"servo_valve.{key}=[{c - h:.6g}, {c + h:.6g}]")
    return out


#: (rig, overrides, drop_db).  Every box is proved stable.
BOXES = {
    "paper box": ("nam-hong-2002", [], 3.0),
    "lead rig": ("nam-hong-2002-lead", [], 3.0),
    "on-bound calibration": ("nam-hong-2002-on-bound", [], 3.0),
    "on-bound calibration, lead controller": ("nam-hong-2002-on-bound-lead", [], 3.0),
    # valve resonance at 25-45 Hz with zeta 0.05-0.2: the worst member (K_qi-, 25 Hz, zeta 0.2) has a
    # closed-loop pole pair at 40.8 Hz with damping 0.096; |T| stays above the level over that
    # resonance and the -3 dB point (52.85 Hz) lies on its falling flank
    "lightly damped valve resonance": ("nam-hong-2002", ["servo_valve.natural_frequency=[25, 45]",
                                                         "servo_valve.damping=[0.05, 0.2]"], 3.0),
    # |T| dips below the level in a valley before a resonant peak: the bandwidth is in the valley
    "on-bound calibration, zeta 0.1-0.3 (a valley)": ("nam-hong-2002-on-bound",
                                                      ["servo_valve.damping=[0.1, 0.3]"], 3.0),
    "lead rig, paper box x1.5": ("nam-hong-2002-lead", _widened(1.5), 3.0),
    "paper box x1.5, drop 1 dB": ("nam-hong-2002", _widened(1.5), 1.0),
    "paper box, drop 10 dB": ("nam-hong-2002", [], 10.0),
}


def _rig(name, overrides):
    return models.load_rig(name, overrides=overrides) if overrides else models.load_rig(name)


@pytest.mark.slow
@pytest.mark.check("bandwidth")
@pytest.mark.parametrize("box", list(BOXES))
def test_bandwidth_certificate_brackets_the_independent_worst(box):
    name, overrides, drop = BOXES[box]
    rig = _rig(name, overrides)
    cert = certify(rig, BW, target="closed_loop", options={"drop_db": drop})
    assert cert.certified, cert.reason
    assert cert.upper - cert.lower <= DEFAULT_TOLERANCE + 1e-12
    ref = ref_worst(rig, drop)
    assert cert.lower <= ref + 1e-9 * ref, (cert.lower, ref)
    assert ref <= cert.upper + 1e-6 * ref, (cert.upper, ref)
    at = ref_bandwidth(rig, cert.worst_sample, drop)[0]
    assert at == pytest.approx(cert.upper, rel=1e-6)
    ws = np.asarray(cert.worst_sample)
    assert np.all(rig.box.low_array <= ws) and np.all(ws <= rig.box.high_array)
    assert cert.band_rad_s[0] == 0.0 and cert.band_rad_s[1] >= 2 * np.pi * cert.upper * (1 - 1e-12)


@pytest.mark.check("bandwidth")
def test_an_interior_worst_bandwidth_is_bracketed():
    # For every w, |T|/|T(0)| is least at an end of the K_qi and of the zeta range (docs/certificates.md,
    # "Where the worst case lies"); an interior worst needs an interior maximum of |1 + 1/L| in 1/w_n,
    # possible only where the fixed part K has phase lead (Im K(jw) > 0: 370-1500 rad/s on the paper
    # rig).  With the level 10 dB down the crossing lies there (~498 rad/s), and a valve of 3-50 kHz
    # with zeta 0.05-0.1 (stable; slower valves with this damping are not) has its worst bandwidth
    # at w_n ~ 4.1 kHz, 0.0014 Hz below the best vertex: a tolerance of 0.001 Hz resolves it.
    rig = models.load_rig(overrides=["servo_valve.natural_frequency=[3000, 50000]",
                                     "servo_valve.damping=[0.05, 0.1]"])
    cert = certify(rig, BW, target="closed_loop", options={"drop_db": 10.0}, tolerance=0.001)
    assert cert.certified, cert.reason
    assert cert.upper - cert.lower <= 0.001 + 1e-12
    ref = ref_worst(rig, 10.0)
    vertex = ref_bandwidth(rig, rig.box.vertices(), 10.0).min()
    assert ref < vertex - 1e-3                         # the reference's worst is interior
    assert cert.lower <= ref + 1e-9 * ref and ref <= cert.upper + 1e-6 * ref
    assert cert.upper < vertex                         # and so is the certificate's attained end
    u = (np.asarray(cert.worst_sample) - rig.box.low_array) / (rig.box.high_array - rig.box.low_array)
    assert 0.005 < u[1] < 0.2
    assert ref_bandwidth(rig, cert.worst_sample, 10.0)[0] == pytest.approx(cert.upper, rel=1e-6)


@pytest.mark.slow
@pytest.mark.check("bandwidth")
def test_random_sub_boxes_and_levels_are_never_wrong():
    # seeded random boxes inside the paper box widened 1.5x, random drop_db in [1, 6] dB: each
    # certificate is certified or refused with a reason; a certified one brackets the reference
    rng = np.random.default_rng(3)
    base = _rig("nam-hong-2002", _widened(1.5)).box
    lo0, hi0 = base.low_array, base.high_array
    for _ in range(5):
        a, b = np.sort(rng.random((2, 3)), axis=0)
        b = np.maximum(b, a + 0.05)
        lo, hi = lo0 + a * (hi0 - lo0), lo0 + np.minimum(b, 1.0) * (hi0 - lo0)
        ov = [f"servo_valve.flow_gain=[{lo[0]:.6g}, {hi[0]:.6g}]",
              f"servo_valve.natural_frequency=[{lo[1] / (2 * np.pi):.6g}, {hi[1] / (2 * np.pi):.6g}]",
              f"servo_valve.damping=[{lo[2]:.6g}, {hi[2]:.6g}]"]
        rig = _rig("nam-hong-2002", ov)
        drop = float(rng.uniform(1.0, 6.0))
        cert = certify(rig, BW, target="closed_loop", options={"drop_db": drop})
        assert cert.reason
        if not cert.certified:
            continue
        ref = ref_worst(rig, drop, n=5)
        assert cert.lower <= ref + 1e-9 * ref and ref <= cert.upper + 1e-6 * ref
        assert cert.upper - cert.lower <= DEFAULT_TOLERANCE + 1e-12


@pytest.mark.check("bandwidth")
@pytest.mark.parametrize("rigname", ["nam-hong-2002", "nam-hong-2002-lead"])
def test_node_bound_is_below_every_member_and_frequency_of_the_node(rigname):
    # the node bound of |T|/|T(0)| against the reference's own |T(jw)|/|T(0)| from the rig's
    # polynomials at 125 parameter points x 41 frequencies of each node (corners included), for
    # random cells of 1e-3 to 1 of the box and segments of 1e-4 to 0.3 relative width
    from dlsq.verification.certify import bandwidth as bwc
    from dlsq.verification.certify.bnb import Nodes
    from dlsq.verification.certify.structure import loop_structure

    rig = models.load_rig(rigname)
    st = loop_structure(rig)
    g0, g0_err = bwc._g0(st)
    _, f0_hi = bwc._f0(st)
    rng = np.random.default_rng(7)
    lo, hi = rig.box.low_array, rig.box.high_array
    n = 60
    size = 10.0 ** rng.uniform(-3, 0, (n, 3))
    a = rng.random((n, 3)) * (1 - size)
    cells = np.stack([lo + a * (hi - lo), lo + (a + size) * (hi - lo)], axis=2)
    w1 = 10.0 ** rng.uniform(0, 3.5, n)
    w2 = w1 * (1 + 10.0 ** rng.uniform(-4, np.log10(0.3), n))
    lb, *_ = bwc.node_lower_bound(st, Nodes(cells, w1, w2), g0, g0_err, f0_hi)
    grid = np.stack(np.meshgrid(*[np.linspace(0, 1, 5)] * 3, indexing="ij"), -1).reshape(-1, 3)
    tight = []
    for i in range(n):
        x = cells[i, :, 0] + grid * (cells[i, :, 1] - cells[i, :, 0])
        w = np.linspace(w1[i], w2[i], 41)
        h = []
        for num, den in _poly(rig, x):
            t0 = abs(np.polyval(num, 0.0) / np.polyval(den, 0.0))
            h.append(np.abs(np.polyval(num, 1j * w) / np.polyval(den, 1j * w)) / t0)
        hmin = float(np.min(h))
        assert lb[i] <= hmin * (1 + 1e-12), (i, lb[i], hmin)
        tight.append(lb[i] / hmin)
    assert np.median(tight) > 0.5                       # a bound, and not a vacuous one


# ---------------------------------------------------------------------------------------------
# tangency: |T| that comes to the level without falling below it is not the bandwidth


def _lead_valley():
    """The lead rig's deepest valley of |T|/|T(0)| (vertex K_qi-, w_n+, zeta-: the valley deepens
    with lower K_qi, lower zeta and higher w_n): (rig, vertex, w_valley rad/s, log depth)."""
    rig = models.load_rig("nam-hong-2002-lead")
    x = rig.box.vertices()[2]
    (n, d), = _poly(rig, x)
    g = _log_excess(n, d, 0.0)
    r = scipy.optimize.minimize_scalar(g, bracket=(80.0, 130.0, 200.0), tol=1e-12)
    return rig, x, float(r.x), float(r.fun)


@pytest.mark.check("bandwidth")
def test_a_level_touched_below_the_worst_bandwidth_is_refused():
    # the level 1e-9 (relative) below the bottom of the deepest valley: no member falls below it
    # there, the worst bandwidth is the roll-off crossing (~49 Hz), but |T| comes within 1e-9 of
    # the level at ~23.8 Hz: no bound resolves that, the budget runs out -> refused, with what it
    # did prove (a lower end below the touch, an attained end at the roll-off)
    rig, x, wv, depth = _lead_valley()
    drop = -20.0 * (depth - 1e-9) / np.log(10.0)
    cert = certify(rig, BW, target="closed_loop", options={"drop_db": drop}, max_nodes=150_000)
    assert not cert.certified and "budget" in cert.reason and "tangency" in cert.reason
    ref = ref_worst(rig, drop, n=5)
    assert ref > 40.0                                  # the valley does not count: the roll-off does
    assert cert.lower <= wv / (2 * np.pi) and cert.lower <= ref and ref <= cert.upper + 1e-6 * ref
    # in the engine: a refused certificate leaves the verdict to sampling and search
    assert cert.verdict is None


@pytest.mark.check("bandwidth")
def test_a_dip_of_1e_9_below_the_level_is_the_bandwidth():
    # the level 1e-9 above the valley bottom: the vertex falls below it over ~0.02 rad/s around the
    # valley, so its bandwidth is there (~23.81 Hz), not at the roll-off.  The reference's 6000-point
    # grid cannot see so narrow a dip; brentq on the valley's falling side finds the crossing.
    rig, x, wv, depth = _lead_valley()
    drop = -20.0 * (depth + 1e-9) / np.log(10.0)
    (n, d), = _poly(rig, x)
    g = _log_excess(n, d, drop)
    assert g(wv) < 0 < g(wv - 1.0)
    crossing = scipy.optimize.brentq(g, wv - 1.0, wv, xtol=1e-12) / (2 * np.pi)
    cert = certify(rig, BW, target="closed_loop", options={"drop_db": drop})
    if cert.certified:                                 # never a wrong bracket
        assert cert.lower <= crossing + 1e-9 and cert.upper - cert.lower <= DEFAULT_TOLERANCE + 1e-12
        assert crossing <= cert.upper + 1e-6
    else:
        assert cert.reason


# ---------------------------------------------------------------------------------------------
# refusals


@pytest.mark.check("bandwidth")
def test_a_budget_too_small_is_refused_with_a_proved_but_wide_interval():
    rig = models.load_rig()
    # 1000 nodes: enough for the stability proof that comes first, not for the bandwidth (~3,000)
    cert = certify(rig, BW, target="closed_loop", max_nodes=1000)
    assert not cert.certified and "budget (1000)" in cert.reason and cert.verdict is None
    assert cert.upper - cert.lower > DEFAULT_TOLERANCE
    ref = ref_worst(rig, n=3)
    assert cert.lower <= ref + 1e-9 and ref <= cert.upper + 1e-6


@pytest.mark.check("bandwidth")
def test_a_box_not_proved_stable_is_refused():
    rig = models.load_rig(overrides=["servo_valve.natural_frequency=[40, 150]"])
    cert = certify(rig, BW, target="closed_loop")
    assert not cert.certified and cert.lower is None and "stability" in cert.reason


# ---------------------------------------------------------------------------------------------
# in the qualification


@pytest.mark.check("bandwidth")
def test_dls_frq_001_is_certified_and_fails_on_the_proved_side():
    rig = models.load_rig()
    reqs = {r.id: r for r in load_requirements(default_requirements_dir()[0])}
    out = engine.evaluate_requirement(rig, reqs["DLS-FRQ-001"])
    js = out.to_json()
    assert js["certified"] is True and out.verdict == "fail"
    c = js["certificate"]
    assert set(c) >= {"method", "lower", "upper", "tolerance", "cells", "nodes", "band_rad_s", "verdict", "reason"}
    assert c["verdict"] == "fail" and "every value in the proved interval violates" in c["reason"]
    assert c["upper"] - c["lower"] <= DEFAULT_TOLERANCE + 1e-12 and c["upper"] < 35.0
    ref = ref_worst(rig, n=5)
    assert c["lower"] <= ref <= c["upper"] + 1e-6
    # the sampled worst value agrees with the proof (check_consistent) and is the attained end's member
    assert out.worst_case.value >= c["lower"]


@pytest.mark.check("bandwidth")
def test_the_proved_lower_end_decides_and_a_straddle_is_refined():
    from dlsq.verification.requirements import Criterion

    rig = models.load_rig()
    cert = certify(rig, BW, target="closed_loop")
    ok = certify(rig, BW, target="closed_loop", criterion=Criterion(op=">=", value=cert.lower - 0.01, unit="Hz"))
    assert ok.certified and ok.verdict == "pass"
    bad = certify(rig, BW, target="closed_loop", criterion=Criterion(op=">=", value=cert.upper + 0.01, unit="Hz"))
    assert bad.certified and bad.verdict == "fail" and "every value in the proved interval" in bad.reason
    mid = 0.5 * (cert.lower + cert.upper)
    refined = certify(rig, BW, target="closed_loop", criterion=Criterion(op=">=", value=mid, unit="Hz"))
    assert refined.certified and refined.tolerance == pytest.approx(DEFAULT_TOLERANCE / 5)
    assert refined.upper - refined.lower <= DEFAULT_TOLERANCE / 5 + 1e-12
    assert refined.lower >= cert.lower - 1e-12 and refined.upper <= cert.upper + 1e-12
    if refined.lower < mid:                              # still straddling: fails, with that reason
        assert refined.verdict == "fail" and "straddles" in refined.reason

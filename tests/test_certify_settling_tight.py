"""The settling-time certificate to 10 %: the proved upper end within 1.10x of the true worst.

Reference (independent of the metric kernel and of the certificate): the closed-form partial-fraction
step response of ``tests/test_certify_interior.py`` (``Modal``, checked there against
scipy.signal.step), its last crossing of the 2 % band polished by brentq (``settling_ref``), over a
7x9x7 parameter grid polished by bounded Nelder-Mead (``worst``).  The reference is also evaluated at
the certificate's worst sample, which must reproduce the certified lower end (it is attained).

Boxes: the default rig and the lead rig as shipped; a small box about the vertex Kq-/wn+/zeta- of the
paper box, where the response only grazes the band (the sag peaks 3.4e-6 |T(0)| outside it at
t = 0.0315 s: the settling time there is 0.0317 s, at a neighbouring point 0.018 s); the quarter of the
paper box that holds that vertex and the opposite quarter.

The cell bound itself (``timedomain._centre_bounds``: t_s,p <= max(t*, t_s,c(b - exp(sigma t*)
E_cell/min|T_p(0)|)) for every t*): on cells at the grazing vertex (2 %, 5 % and 10 % of each valve
range) and a random cell, for t* below, at and above the worst settling time, the reference settling
time of the cell's 8 corners and 4 random members never exceeds the cell's bound.

The error bound on the settling line (0.8 of the proved abscissa, nearer the poles than the
-40 rad/s line of tests/test_certify_timedomain.py): sup_t |y_p(t) - k y_c(t)| exp(-sigma t) from
the closed-form modal sums (each term c exp((p - sigma) t), so nothing is amplified) at the 8 corners
and 3 random members of cells at the grazing vertex and a random cell is at most E_cell, and E_cell
is within 10x of it (not vacuous).

Asserted (stated tolerances): certified; lower = the reference at the worst sample to 1e-9 s;
lower <= W <= upper <= 1.10 W, W = max(the grid-and-polish worst, the reference at the worst
sample) (1e-9 s of slack on each side for the two root finders).
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from dlsq import models
from dlsq.verification.catalog import get_check
from dlsq.verification.certify import certify, timedomain

from dlsq.verification.certify.stability import spectral_abscissa
from dlsq.verification.certify.structure import loop_structure

from test_certify_interior import _modal, settling_ref, worst
from test_certify_timedomain import _setup

SETTLING = {"band_percent": 2.0}

BOXES = {
    "default rig": ("nam-hong-2002", []),
    "lead rig": ("nam-hong-2002-lead", []),
    "grazing vertex Kq-/wn+/zeta-, small box": ("nam-hong-2002", [
        "servo_valve.flow_gain=[1.8308, 1.86]", "servo_valve.natural_frequency=[73, 75]",
        "servo_valve.damping=[0.5, 0.52]"]),
    "paper box, quarter at the grazing vertex": ("nam-hong-2002", [
        "servo_valve.flow_gain=[1.8308, 2.0342]", "servo_valve.natural_frequency=[57.5, 75]",
        "servo_valve.damping=[0.5, 0.75]"]),
    "paper box, opposite quarter": ("nam-hong-2002", [
        "servo_valve.flow_gain=[2.0342, 2.2376]", "servo_valve.natural_frequency=[40, 57.5]",
        "servo_valve.damping=[0.75, 1.0]"]),
}


@pytest.fixture(scope="module", params=list(BOXES), ids=list(BOXES))
def rig(request):
    name, ov = BOXES[request.param]
    return models.load_rig(name, overrides=ov)


def test_settling_goal_is_ten_percent():
    assert timedomain.SETTLING_RTOL == 0.1


@pytest.mark.slow
def test_settling_certificate_within_ten_percent_of_the_independent_worst(rig):
    cert = certify(rig, get_check("settling_time"), target="closed_loop", options=SETTLING)
    assert cert.certified, cert.reason
    at_sample = settling_ref(_modal(rig, cert.worst_sample))
    assert cert.lower == pytest.approx(at_sample, abs=1e-9)
    ref, _ = worst(rig, settling_ref)
    w = max(ref, at_sample)
    assert cert.lower <= w + 1e-9
    assert w <= cert.upper + 1e-9
    assert cert.upper <= 1.10 * w + 1e-9


def test_cell_bound_dominates_the_reference_at_every_member_for_any_t_star():
    rig = models.load_rig()
    spec = get_check("settling_time")
    st = loop_structure(rig)
    sigma = timedomain.settling_line(st, spectral_abscissa(st, rig, tol=0.05, max_nodes=300_000).upper)
    assert sigma < 0
    _, g0, tail, segs, _ = _setup(rig, sigma)
    _, f0 = timedomain._fixed(st)
    rng = np.random.default_rng(33)
    cells = []
    for w in (0.02, 0.05, 0.1):                       # at the vertex Kq-/wn+/zeta- (unit cube (0, 1, 0))
        cells.append((np.array([0.0, 1.0 - w, 0.0]), np.array([w, 1.0, w])))
    u = rng.uniform(0.0, 0.9, 3)
    cells.append((u, u + 0.1))
    tight = False
    for ulo, uhi in cells:
        lo, hi = rig.box.from_unit_cube(ulo[None])[0], rig.box.from_unit_cube(uhi[None])[0]
        cell = np.stack([lo, hi], axis=1)[None]
        e_cell, _, (_, _, _, kmin, kmax, c) = timedomain.cell_error_bounds(st, cell, segs, g0, tail)
        t0min = np.minimum(np.abs(timedomain._t0(cell[:, 0, 0], g0, f0)),
                           np.abs(timedomain._t0(cell[:, 0, 1], g0, f0))) * (1.0 - timedomain.CELL_SLACK)
        members = [np.array(p) for p in itertools.product(*cell[0])] + \
            [lo + rng.random(3) * (hi - lo) for _ in range(4)]
        ts = [settling_ref(_modal(rig, p)) for p in members]
        for t_star in (0.0, 0.02, 0.0349, 0.05):
            _, ub = timedomain._centre_bounds(rig, spec, "settling_time", SETTLING, c, e_cell, t0min, kmin, kmax,
                                              sigma, goal=lambda v, t=t_star: t)
            assert ub[0] >= t_star
            assert max(ts) <= ub[0], (ulo, t_star, max(ts), ub[0])
            if ulo[1] == 0.98 and t_star == 0.0349:
                # the smallest vertex cell closes at the 10 % goal and holds the grazing vertex
                assert ub[0] == t_star and max(ts) >= 0.0316
                tight = True
    assert tight


def _scaled_difference(mp, mc, k, sigma, t):
    """sup over the grid t of |y_p - k y_c| exp(-sigma t), term by term (T_p(0) = k T_c(0) cancels)."""
    p = np.concatenate([mp.p, mc.p])
    c = np.concatenate([mp.c, -k * mc.c])
    return float(np.max(np.abs((np.exp(np.outer(t, p - sigma)) @ c).real)))


def test_error_bound_on_the_settling_line_dominates_the_true_difference():
    rig = models.load_rig()
    st = loop_structure(rig)
    sigma = timedomain.settling_line(st, spectral_abscissa(st, rig, tol=0.05, max_nodes=300_000).upper)
    assert sigma < -60.0                                   # 0.8 x ~-83 rad/s
    _, g0, tail, segs, _ = _setup(rig, sigma)
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 0.3, 30001)
    u = rng.uniform(0.0, 0.95, 3)
    for ulo, uhi in ((np.array([0.0, 0.9, 0.0]), np.array([0.1, 1.0, 0.1])),
                     (np.array([0.0, 0.98, 0.0]), np.array([0.02, 1.0, 0.02])), (u, u + 0.05)):
        lo, hi = rig.box.from_unit_cube(ulo[None])[0], rig.box.from_unit_cube(uhi[None])[0]
        cell = np.stack([lo, hi], axis=1)[None]
        e_cell, _, (_, _, _, kmin, kmax, c) = timedomain.cell_error_bounds(st, cell, segs, g0, tail)
        assert np.isfinite(e_cell[0])
        mc = _modal(rig, c[0])
        members = [np.array(p) for p in itertools.product(*cell[0])] + \
            [lo + rng.random(3) * (hi - lo) for _ in range(3)]
        worst_diff = 0.0
        for p in members:
            mp = _modal(rig, p)
            k = mp.t0 / mc.t0
            assert kmin[0] - 1e-12 <= k <= kmax[0] + 1e-12
            worst_diff = max(worst_diff, _scaled_difference(mp, mc, k, sigma, t))
        assert worst_diff <= e_cell[0], (ulo, worst_diff, e_cell[0])
        assert e_cell[0] <= 10.0 * worst_diff, (ulo, worst_diff, e_cell[0])

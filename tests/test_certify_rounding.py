"""The floating-point error analysis of the frequency-domain certificates (verification.certify.rounding)
against 128-bit ball arithmetic (python-flint arb/acb), on nodes unlike the branch and bound's.

For random parameter cells of several sizes and frequency segments of several widths, on the lines
Re s = 0 and Re s = -40 rad/s and on two rigs, the reference recomputes, in ball arithmetic and from
the rig's float polynomial COEFFICIENTS (never from the LAPACK roots):

* the cover points P_i: the float points must lie within ``rounding.point_error`` of them (the
  allowance the code adds to r is an upper bound of the actual error);
* the motion radius r with B from certified root enclosures: the float r must cover it plus the
  points' error;
* the distance lower bound d - r of the M-circle / stability node bounds: a separating line through
  the float's nearest hull point, evaluated in ball arithmetic, gives a certified lower bound of the
  TRUE dist(-1, hull(P)); the float d - r must not exceed it minus the true r.

The planar geometry (distances, real-axis ranges of the gain margin, arguments of the phase margin)
is run in double and in extended-precision long double on the same points: the difference must stay
within the analysis' constant 60 u (max|P| + 1), with the same discrete outcomes.
"""
from __future__ import annotations

import flint
import numpy as np
import pytest

from dlsq import models
from dlsq.verification.certify import bnb, rounding
from dlsq.verification.certify.structure import loop_structure
from dlsq.verification.certify.valueset import hull_distance, max_arg_in_annulus, max_modulus, real_axis_range

PREC = 128


def _poly(coeffs):
    return flint.acb_poly([flint.acb(float(c)) for c in np.asarray(coeffs, float)[::-1]])


def _up(x):
    """Upper end of a real ball."""
    return float(x.mid() + x.rad()) * (1 + 1e-15) + 1e-300


def _lo(x):
    return float(x.mid() - x.rad()) * (1 - 1e-15 * np.sign(float(x.mid())))


def _nodes(rig, rng, n, sigma):
    lo, hi = rig.box.low_array, rig.box.high_array
    cells = np.empty((n, 3, 2))
    for i in range(n):
        frac = 10.0 ** rng.uniform(-4, 0)
        a = rng.uniform(0, 1 - frac, 3)
        cells[i, :, 0] = lo + a * (hi - lo)
        cells[i, :, 1] = lo + (a + frac) * (hi - lo)
    w1 = 10.0 ** rng.uniform(0, 4.5, n)
    w2 = w1 * (1.0 + 10.0 ** rng.uniform(-5, -0.5, n))
    return bnb.Nodes(cells, w1, w2)


def _exact(st, nodes, i, sigma, nk, dk, kroots):
    """(P (10,) acb, r arb) of node i in ball arithmetic."""
    c = nodes.cells[i]
    w1, w2 = flint.arb(float(nodes.w1[i])), flint.arb(float(nodes.w2[i]))
    wm, h = (w1 + w2) / 2, (w2 - w1) / 2
    sig = flint.arb(float(sigma))
    s = flint.acb(sig, wm)
    g = dk(s) / nk(s)
    n1, n2 = flint.arb(float(c[1, 0])), flint.arb(float(c[1, 1]))
    z1, z2 = flint.arb(float(c[2, 0])), flint.arb(float(c[2, 1]))
    u1, u2 = 1 / n2, 1 / n1
    alpha = [u1 * u1, u2 * u2, u2 * u2, u1 * u2, u1 * u1]
    beta = [2 * z1 * u1, 2 * z1 * u2, 2 * z2 * u2, z2 * (u1 + u2), 2 * z2 * u1]
    nq = [1 + b * s + a * s * s for a, b in zip(alpha, beta)]
    gam = [1 / flint.arb(float(c[0, 1])), 1 / flint.arb(float(c[0, 0]))]
    pts = [gm * q * g for gm in gam for q in nq]
    # B from certified root balls: 1/dist(ball, segment) with the ball's radius subtracted
    bsum = flint.arb(0)
    for rt in kroots:
        dx = abs(rt.real - sig)
        wi = rt.imag
        wc = flint.arb(min(max(float(wi.mid()), float(nodes.w1[i])), float(nodes.w2[i])))
        dist = (dx * dx + (wc - wi) ** 2).sqrt()
        dist_lo = flint.arb(max(_lo(dist) - float(rt.rad()) - 1e-300, 1e-300))
        bsum += 1 / dist_lo
    bh = bsum * h
    ag = abs(g)
    beta_max, alpha_max = 2 * z2 * u2, u2 * u2
    sm_plus = ((2 * sig) ** 2 + (w2 + wm) ** 2).sqrt()
    dn = h * (beta_max + alpha_max * sm_plus)
    nmax = max(_up(abs(q)) for q in nq)
    r = gam[1] * (dn * ag * bh.exp() + flint.arb(nmax) * ag * (bh.exp() - 1))
    return pts, r


@pytest.mark.parametrize("rig_name, sigma", [("nam-hong-2002", 0.0), ("nam-hong-2002", -40.0),
                                             ("nam-hong-2002-lead", 0.0)])
def test_float_node_geometry_covers_the_ball_arithmetic_one(rig_name, sigma):
    old = flint.ctx.prec
    flint.ctx.prec = PREC
    try:
        rig = models.load_rig(rig_name)
        st = loop_structure(rig)
        nodes = _nodes(rig, np.random.default_rng(7), 40, sigma)
        pts_f, r_f, sm, gm = bnb.node_geometry(st, nodes, sigma)
        perr = rounding.point_error(st, nodes.cells, sm, gm, pts_f, sigma)
        nk, dk = _poly(st.n_k), _poly(st.d_k)
        kroots = list(nk.roots(tol=flint.arb(2.0) ** -100)) + list(dk.roots(tol=flint.arb(2.0) ** -100))
        d_f = hull_distance(pts_f, -1.0)
        worst_share = 0.0
        for i in range(len(nodes)):
            pts, r = _exact(st, nodes, i, sigma, nk, dk, kroots)
            err = max(_up(abs(flint.acb(complex(pf)) - p)) for pf, p in zip(pts_f[i], pts))
            assert err <= perr[i], (i, err, perr[i])
            worst_share = max(worst_share, err / perr[i])
            # the float radius covers the true motion and the points' error
            assert _up(r) + err <= r_f[i], (i, _up(r), err, r_f[i])
            # separating line through the float's nearest point: certified lower bound of the true distance
            q = pts_f[i] + 1.0
            if d_f[i] > 0:
                u = _nearest(q)
                ua = flint.acb(complex(u))
                dots = [(ua.conjugate() * (p + 1)).real for p in pts]
                d_true_lo = min(_lo(x) for x in dots) / _up(abs(ua))
                assert d_f[i] - r_f[i] <= d_true_lo - _up(r), (i, d_f[i], d_true_lo)
        assert worst_share < 0.5           # the analysis keeps its factor-2 margin (measured ~0.06)
    finally:
        flint.ctx.prec = old


def _nearest(q):
    """The nearest point of hull(q) to 0 (float), over the segments between points."""
    best, bp = np.inf, q[0]
    for a in q:
        for b in q:
            d = b - a
            dd = abs(d) ** 2
            t = 0.0 if dd == 0 else min(max(-(a.real * d.real + a.imag * d.imag) / dd, 0.0), 1.0)
            p = a + t * d
            if abs(p) < best:
                best, bp = abs(p), p
    return bp


def test_root_allowances_are_certified_and_small():
    rig = models.load_rig()
    st = loop_structure(rig)
    assert 0 < rounding.k_allowance(st, 0.0) < 1e-12
    for which in ("prefilter", "lower_bound", "upper_bound"):
        assert 0 <= rounding.tf_allowance(st, which) < 1e-12
    # outward ends move away from the value, by a relative OUT_REL
    assert rounding.outward(47.0, True) > 47.0 > rounding.outward(47.0, False)
    assert rounding.outward(47.0, True) - 47.0 == pytest.approx(47.0 * rounding.OUT_REL)


@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18, reason="needs an extended-precision long double (x86)")
@pytest.mark.parametrize("sigma", [0.0, -40.0])
def test_planar_geometry_error_is_within_the_analysis(sigma):
    """Item 4 of ``rounding``: the geometry routines of ``valueset`` (distances, real-axis ranges,
    arguments on the unit circle) run in double against the same routines in 64-bit-mantissa long
    double on the same points: the difference stays below 60 u (max|P| + 1), the constant the
    analysis covers with ABS_REL, and no discrete outcome (inside / no crossing / branch cut) differs."""
    rig = models.load_rig()
    st = loop_structure(rig)
    nodes = _nodes(rig, np.random.default_rng(3), 2000, sigma)
    p, r, _, _ = bnb.node_geometry(st, nodes, sigma)
    pl, rl = p.astype(np.clongdouble), r.astype(np.longdouble)
    scale = np.abs(p).max(axis=1) + 1.0
    routines = {"distance to -1": lambda p, r: hull_distance(p, -1.0),
                "max modulus": lambda p, r: max_modulus(p, -1.0),
                "real range low": lambda p, r: real_axis_range(p, r)[0],
                "real range high": lambda p, r: real_axis_range(p, r)[1],
                "argument": lambda p, r: max_arg_in_annulus(-p, r)}
    crossings = 0
    for name, fn in routines.items():
        a, b = fn(p, r), np.asarray(fn(pl, rl))
        assert b.dtype == np.longdouble, name
        assert np.array_equal(np.isfinite(a), np.isfinite(b)), name
        assert np.array_equal(a == np.pi, b == np.pi), name
        ok = np.isfinite(a) & (a != np.pi)
        err = np.abs(a[ok] - b[ok].astype(float)) / scale[ok]
        assert err.size == 0 or err.max() <= 60 * rounding.UNIT, (name, err.max() / rounding.UNIT)
        crossings += int(ok.sum()) if name == "argument" else 0
    assert crossings > 50                     # the sample reaches the unit circle (phase-margin nodes)

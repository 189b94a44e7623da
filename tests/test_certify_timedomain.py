"""Time-domain certificates (verification.certify.timedomain) against independent references.

* The bound itself: sup_t |y_p(t) - k y_c(t)| exp(-sigma t) from scipy.signal step responses of the
  rig's own closed-loop polynomials (a dense time grid, no code shared with the bound) must not
  exceed E_cell, for cells of several sizes, at their corners and at random members; the tail
  integral must exceed a numerical quadrature of |E(sigma + jw)| beyond W.
* The certificates: the worst overshoot / settling time of a dense grid over the box (the
  registered check, i.e. the exact kernel, at every grid point) polished by scipy's bounded
  Nelder-Mead from the grid's best points must lie in [lower, upper]; width <= 0.1 pp (overshoot),
  upper <= 1.10 x the reference (settling time).
* Refusals: a box not proved stable, a spent budget, a sampled value above the proved upper end.
"""
from __future__ import annotations

import itertools

import hypothesis.strategies as hst
import numpy as np
import pytest
import scipy.optimize
from hypothesis import assume, given, settings
import scipy.signal

from dlsq import models
from dlsq.verification import engine
from dlsq.verification.catalog import get_check
from dlsq.verification.certify import certify, step_bounds, timedomain
from dlsq.verification.certify.structure import loop_structure
from dlsq.verification.requirements import Criterion, default_requirements_dir, load_requirements

OVERSHOOT = {"reference": "final_value"}
SETTLING = {"band_percent": 2.0}
#: (rig, overrides): the paper box, a widened damping range (worst overshoot 19.8 % at Kq+/wn-/z+)
#: and the lead-compensated rig with omega_n down to 20 Hz (31.7 %)
BOXES = [("nam-hong-2002", []), ("nam-hong-2002", ["servo_valve.damping=[0.5, 3]"]),
         ("nam-hong-2002-lead", ["servo_valve.natural_frequency=[20, 75]"])]
#: a box whose members do not overshoot at all (the plain bound OS_c + 100 E/|T(0)| cannot reach
#: 0.1 pp there; the whole-curve bound does)
ZERO_OS = ("nam-hong-2002-on-bound", ["servo_valve.natural_frequency=[40, 110]"])


def _grid(n0, n1, n2):
    axes = [np.linspace(0, 1, n) for n in (n0, n1, n2)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _reference(rig, name, options, grid=(5, 9, 5), starts=3):
    """Dense grid of the registered check + bounded Nelder-Mead polish (unit coordinates)."""
    check = get_check(name)

    def f(u):
        x = rig.box.from_unit_cube(np.clip(np.asarray(u, float), 0, 1)[None, :])
        m = check(rig, x, target="closed_loop", options=options)
        return -float(m.values[0]) if m.valid[0] else np.inf

    u = _grid(*grid)
    m = check(rig, rig.box.from_unit_cube(u), target="closed_loop", options=options)
    assert m.valid.all()
    best = float(m.values.max())
    for k in np.argsort(-m.values)[:starts]:
        r = scipy.optimize.minimize(f, u[k], method="Nelder-Mead", bounds=[(0, 1)] * 3,
                                    options={"xatol": 1e-4, "fatol": 1e-7, "maxfev": 300})
        best = max(best, -float(r.fun))
    return best


def _step(rig, x, t):
    lp = rig.loops(np.atleast_2d(x))
    num, den = np.trim_zeros(lp.closed_num[0], "f"), np.trim_zeros(lp.closed_den[0], "f")
    _, y = scipy.signal.step((num, den), T=t)
    return y, float(np.polyval(num, 0.0) / np.polyval(den, 0.0))


def _setup(rig, sigma=0.0):
    st = loop_structure(rig)
    g0, _ = timedomain._fixed(st)
    w = 2e4
    tail = timedomain.tail_integral(st, rig.box, w, 1.2, sigma)
    w1, w2 = timedomain.refine_segments(st, rig.box, *timedomain.segments(st, rig.box, w), sigma)
    allow = timedomain.allowances(st, rig, sigma)
    return st, g0, tail, timedomain._segment_constants(st, w1, w2, g0, sigma, allow), w


@pytest.mark.slow
@pytest.mark.parametrize("sigma", [0.0, -40.0])
@pytest.mark.parametrize("width", [0.3, 0.05, 0.01])
def test_error_bound_dominates_the_true_step_difference(sigma, width):
    rig = models.load_rig()
    st, g0, tail, segs, _ = _setup(rig, sigma)
    assert np.isfinite(tail)
    rng = np.random.default_rng(int(width * 1000) + int(-sigma))
    t = np.linspace(0.0, 0.25, 25001)
    for _ in range(2):
        u = rng.uniform(0.0, 1.0 - width, 3)
        lo, hi = rig.box.from_unit_cube(u[None])[0], rig.box.from_unit_cube((u + width)[None])[0]
        cell = np.stack([lo, hi], axis=1)[None]
        e_cell, _, (_, _, _, kmin, kmax, c) = timedomain.cell_error_bounds(st, cell, segs, g0, tail)
        assert np.isfinite(e_cell[0])
        yc, t0c = _step(rig, c[0], t)
        members = [np.array(p) for p in itertools.product(*cell[0])] + \
            [lo + rng.random(3) * (hi - lo) for _ in range(3)]
        worst = 0.0
        for p in members:
            yp, t0p = _step(rig, p, t)
            k = t0p / t0c
            assert kmin[0] - 1e-12 <= k <= kmax[0] + 1e-12
            worst = max(worst, float(np.max(np.abs(yp - k * yc) * np.exp(-sigma * t))))
        assert worst <= e_cell[0], (worst, e_cell[0])
        # and it is a bound of the right size, not a vacuous one
        assert e_cell[0] <= 10.0 * worst + 1e-3 * width


def test_tail_bound_exceeds_quadrature():
    rig = models.load_rig()
    for sigma in (0.0, -40.0):
        st, g0, tail, _, w = _setup(rig, sigma)
        ww = np.geomspace(w, 1e3 * w, 200001)
        s = sigma + 1j * ww
        worst = 0.0
        for p in rig.box.vertices():
            c = rig.box.nominal_mid()
            lp = rig.loops(np.vstack([p, c]))

            def tr(i, s=s, lp=lp):
                return np.polyval(lp.closed_num[i], s) / np.polyval(lp.closed_den[i], s)

            k = (np.polyval(lp.closed_num[0], 0) / np.polyval(lp.closed_den[0], 0)) / \
                (np.polyval(lp.closed_num[1], 0) / np.polyval(lp.closed_den[1], 0))
            worst = max(worst, float(np.trapezoid(np.abs((tr(0) - k * tr(1)) / s), ww)))
        assert worst <= tail


@pytest.mark.slow
@pytest.mark.parametrize("which", ["no overshoot", "paper box"])
def test_curve_bound_dominates_the_true_overshoot_of_every_member(which):
    # the whole-curve bound vs scipy step responses of members (corners and random points): on a
    # box without overshoot, where it is the bound that decides, and on the paper box (9 %), where
    # it must hold as well
    rig = models.load_rig(ZERO_OS[0], overrides=ZERO_OS[1]) if which == "no overshoot" else models.load_rig()
    st = loop_structure(rig)
    g0, f0 = timedomain._fixed(st)
    from dlsq.verification.certify.stability import spectral_abscissa
    sig = timedomain.settling_line(st, spectral_abscissa(st, rig, tol=0.05, max_nodes=300_000).upper,
                                   timedomain.CURVE_FRACTIONS)
    assert sig < 0
    seg0, tail0 = timedomain._line(st, rig, g0, 1.2, 0.0, 1e-5)
    segs, tails = timedomain._line(st, rig, g0, 1.2, sig, 1e-5)
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 1.0, 100001)
    for width in (0.2, 0.1) if which == "no overshoot" else (0.1, 0.03):
        u = rng.uniform(0.0, 1.0 - width, 3)
        lo, hi = rig.box.from_unit_cube(u[None])[0], rig.box.from_unit_cube((u + width)[None])[0]
        cell = np.stack([lo, hi], axis=1)[None]
        e0, _, (_, _, _, kmin, kmax, c) = timedomain.cell_error_bounds(st, cell, seg0, g0, tail0)
        es, _, _ = timedomain.cell_error_bounds(st, cell, segs, g0, tails)
        t0min = np.array([min(abs(timedomain._t0(lo[0], g0, f0)), abs(timedomain._t0(hi[0], g0, f0)))])
        bound = timedomain.curve_overshoot_bound(rig, c, e0, es, sig, kmin, kmax, t0min, 0.1)[0]
        assert np.isfinite(bound)
        members = [np.array(p) for p in itertools.product(*cell[0])] + [lo + rng.random(3) * (hi - lo)]
        for p in members:
            y, t0p = _step(rig, p, t)
            os_p = 100.0 * max(0.0, float(np.max(y)) - t0p) / t0p
            assert os_p <= bound
        if which == "paper box":
            assert bound <= os_p + 100.0 * 10.0 * e0[0] / t0min[0]      # and not vacuous


@pytest.fixture(scope="module", params=range(len(BOXES) + 1),
                ids=["paper box", "zeta 0.5-3", "lead wn 20-75 Hz", "no overshoot, wn 40-110 Hz"])
def box(request):
    name, ov = (BOXES + [ZERO_OS])[request.param]
    return models.load_rig(name, overrides=ov)


@pytest.mark.slow
def test_overshoot_certificate_brackets_dense_grid_plus_polish(box):
    cert = certify(box, get_check("overshoot"), target="closed_loop", options=OVERSHOOT)
    assert cert.certified, cert.reason
    assert cert.upper - cert.lower <= timedomain.DEFAULT_TOLERANCE + 1e-12
    ref = _reference(box, "overshoot", OVERSHOOT)
    assert ref <= cert.upper
    assert cert.lower <= ref + 1e-6                      # lower is attained: no worse than the truth
    attained = get_check("overshoot")(box, np.array([cert.worst_sample]), target="closed_loop",
                                      options=OVERSHOOT).values[0]
    assert attained == pytest.approx(cert.lower, abs=1e-9)
    assert "step-response difference" in cert.method and "rounding allowance" in cert.method


@pytest.mark.slow
def test_settling_time_certificate_bounds_the_worst_within_10_percent(box):
    # on the lead rig with omega_n 20-75 Hz the worst settling time lies inside the K_qi range
    rig = box
    cert = certify(rig, get_check("settling_time"), target="closed_loop", options=SETTLING)
    assert cert.certified, cert.reason
    ref = _reference(rig, "settling_time", SETTLING)
    assert ref <= cert.upper
    assert cert.upper <= 1.10 * ref + 1e-9          # the root finders agree to ~1e-16 s
    assert cert.lower <= ref + 1e-9


@pytest.mark.slow
def test_overshoot_verdict_is_fail_on_the_proved_side():
    rig = models.load_rig()
    crit = Criterion(op="<", value=1.5, unit="%")
    cert = certify(rig, get_check("overshoot"), target="closed_loop", options=OVERSHOOT, criterion=crit)
    assert cert.certified and cert.verdict == "fail"
    assert cert.lower > 1.5 and "every value in the proved interval violates" in cert.reason
    # a limit above the proved interval passes; one inside it straddles and fails
    ok = certify(rig, get_check("overshoot"), target="closed_loop", options=OVERSHOOT,
                 criterion=Criterion(op="<", value=cert.upper + 1.0, unit="%"))
    assert ok.certified and ok.verdict == "pass"


def test_engine_records_the_overshoot_certificate_and_keeps_the_fail():
    rig = models.load_rig()
    req = next(r for r in load_requirements(default_requirements_dir()[0]) if r.id == "DLS-TIM-001")
    out = engine.evaluate_requirement(rig, req)
    assert out.verdict == "fail"
    assert out.certified and out.certificate["verdict"] == "fail"
    c = out.certificate
    assert c["lower"] <= out.worst_case.value <= c["upper"]
    assert c["upper"] - c["lower"] <= timedomain.DEFAULT_TOLERANCE + 1e-12


def test_refuses_a_box_it_cannot_prove_stable():
    # omega_n up to 110 Hz destabilises the default calibration (tests/test_certify.py)
    rig = models.load_rig(overrides=["servo_valve.natural_frequency=[40, 110]"])
    for name, opt in (("overshoot", OVERSHOOT), ("settling_time", SETTLING)):
        cert = certify(rig, get_check(name), target="closed_loop", options=opt)
        assert not cert.certified
        assert cert.verdict is None and cert.upper is None
        assert "stab" in cert.reason


def test_refuses_when_the_budget_is_spent():
    rig = models.load_rig()
    for name, opt in (("overshoot", OVERSHOOT), ("settling_time", SETTLING)):
        cert = certify(rig, get_check(name), target="closed_loop", options=opt, max_nodes=20_000)
        assert not cert.certified and cert.verdict is None
        assert "budget" in cert.reason


def test_refuses_a_certificate_a_sampled_value_contradicts():
    rig = models.load_rig()
    spec = get_check("overshoot")
    good = certify(rig, spec, target="closed_loop", options=OVERSHOOT)
    assert good.certified
    # a "sampled" value far above the proof (as a broken bound would leave it): every cell's bound is
    # below it, so the proved upper end is too, and the certificate is refused, not issued
    fake = (good.upper + 100.0, rig.box.nominal_mid(), None)
    cert = certify(rig, spec, target="closed_loop", options=OVERSHOOT, incumbent=fake)
    assert not cert.certified and "inconsistent" in cert.reason and cert.verdict is None


def test_command_reference_with_a_negative_final_value_is_refused():
    rig = models.load_rig()
    st = loop_structure(rig)
    with pytest.raises(timedomain.NotCertifiable):
        timedomain._check_reference({"reference": "command"}, -1.0)
    timedomain._check_reference({"reference": "command"}, 1.0)        # accepted
    assert timedomain.settling_line(st, -80.0) < 0
    assert timedomain.settling_line(st, 0.0) == 0.0


@settings(max_examples=25, deadline=None)
@given(st_roots=hst.lists(hst.tuples(hst.floats(-3e3, -1.0), hst.floats(0.0, 3e3)), min_size=1, max_size=4),
       gain=hst.floats(1e-3, 1e3))
def test_root_gaps_cover_the_distance_to_high_precision_roots(st_roots, gain):
    # polynomials unlike the rig's (random stable roots, pairs and real ones): the certified gap
    # of every LAPACK root must be at least its distance to the 50-digit mpmath root
    import mpmath

    roots = []
    for re, im in st_roots:
        roots += [complex(re, im), complex(re, -im)] if im > 1.0 else [complex(re, 0.0)]
    coeffs = gain * np.real(np.poly(roots))
    lapack = np.roots(coeffs)
    try:
        gaps = step_bounds._root_gaps(lapack, coeffs)
    except timedomain.NotCertifiable as exc:           # repeated roots: refused, said so
        assert "isolated" in str(exc)
        return
    with mpmath.workdps(50):
        try:
            exact = mpmath.polyroots([mpmath.mpf(float(c)) for c in coeffs[::-1]], maxsteps=800,
                                     extraprec=800, asc=True)
        except mpmath.libmp.NoConvergence:
            assume(False)                              # no reference for this cluster: not a case
            return
    exact = np.array([complex(z) for z in exact])
    sep = min((abs(a - b) for i, a in enumerate(roots) for b in roots[i + 1:]), default=np.inf)
    for r, g in zip(lapack, gaps):
        assert np.min(np.abs(exact - r)) <= g * (1 + 1e-9) + 1e-300
        if sep >= 0.01 * max(abs(r), 1.0):             # well separated: tight enough to be of use
            assert g <= 1e-9 * max(abs(r), 1.0)

"""Tests of the stability check and the batched root finder (verification.metrics.roots / checks.poles)."""
from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlsq import models
from dlsq.verification.catalog import get_check
from dlsq.verification.metrics import roots as lti_roots
from dlsq.verification.metrics import step_response as lti_step

#: The checks are tested against references on the previous calibration (docs/calibration.md
#: section 6): its loops have the structures these tests need (a mid-band sag below -3 dB,
#: non-monotone |L|, a vertex made unstable by G x 2.5). The default rig is covered by
#: tests/test_checks_speed_equivalence.py and tests/test_calibration.py.
RIG = models.load_rig("nam-hong-2002-on-bound")
VERTICES = RIG.box.vertices()
UNIT = st.tuples(*[st.floats(0.0, 1.0)] * 3)


def _reference_poles(rig, sample) -> np.ndarray:
    """Independent reference: python-control poles of the feedback loop of L and of F."""
    lp = rig.loops(np.asarray(sample)[None, :])
    loop = control.tf(lp.open_num[0].tolist(), lp.open_den[0].tolist())
    closed = control.feedback(loop, 1)
    return np.concatenate([control.poles(closed), control.poles(rig.prefilter.to_control())])


#: Controller gain factor of the unstable test loop: 2.5 = +7.96 dB, above the 6.58 dB gain margin
#: of vertex Kq+/wn+/z- (the worst vertex of the calibrated rig; python-control, see
#: test_checks_frequency) and below the 8.33 dB of the next one (Kq-/wn+/z-), so exactly that
#: vertex goes unstable.  Each vertex has a single phase crossing (python-control), so a gain
#: increase beyond the margin moves a pole pair into the right half plane.
UNSTABLE_GAIN = 2.5


def unstable_rig():
    """The default rig with the controller gain multiplied by ``UNSTABLE_GAIN`` (see above)."""
    g = RIG.controller
    return dataclasses.replace(RIG, controller=dataclasses.replace(g, num=tuple(UNSTABLE_GAIN * c for c in g.num)))


@pytest.mark.check("stability")
def test_stability_matches_python_control_at_vertices():
    m = get_check("stability")(RIG, VERTICES, target="closed_loop")
    assert m.valid.all()
    for i, v in enumerate(VERTICES):
        ref = _reference_poles(RIG, v)
        # tolerance: 1e-9 relative to the pole magnitude (both are LAPACK eigenvalues)
        assert m.values[i] == pytest.approx(ref.real.max(), rel=1e-9)
        assert abs(m.extra["rightmost_pole"][i] - ref[np.argmax(ref.real)]) <= 1e-9 * abs(ref).max() + 1e-9 * 1e3
    assert (m.values < 0).all()          # the paper's design is stable at every vertex on this rig


@pytest.mark.check("stability")
@settings(max_examples=15, deadline=None)
@given(UNIT)
def test_stability_matches_python_control_inside_the_box(u):
    x = RIG.box.from_unit_cube(np.array(u))
    m = get_check("stability")(RIG, x[None, :], target="closed_loop")
    ref = _reference_poles(RIG, x)
    assert m.values[0] == pytest.approx(ref.real.max(), rel=1e-8)


@pytest.mark.check("stability")
def test_unstable_loop_has_positive_rightmost_pole():
    # the construction's premise, from python-control independently of the check under test
    labels = RIG.box.vertex_labels()
    gm_db = {}
    for label, v in zip(labels, VERTICES):
        lp = RIG.loops(v[None, :])
        gms, _, _, _, _, _ = control.stability_margins(
            control.tf(lp.open_num[0].tolist(), lp.open_den[0].tolist()), returnall=True)
        gm_db[label] = 20 * np.log10(np.asarray(gms, dtype=float).min())
    boost_db = 20 * np.log10(UNSTABLE_GAIN)
    assert gm_db["Kq+/wn+/z-"] < boost_db < sorted(gm_db.values())[1]      # 6.58 < 7.96 < 8.33 dB
    rig = unstable_rig()
    m = get_check("stability")(rig, VERTICES, target="closed_loop")
    assert m.valid.all()                 # stability itself is always defined
    for i, v in enumerate(VERTICES):
        ref = _reference_poles(rig, v)
        # tolerance: 1e-9 relative to the largest pole magnitude (both are LAPACK eigenvalues)
        assert m.values[i] == pytest.approx(ref.real.max(), abs=1e-9 * abs(ref).max())
        assert (m.values[i] > 0) == (labels[i] == "Kq+/wn+/z-"), labels[i]


def test_scaled_roots_of_wide_coefficient_polynomials():
    # roots spread over 5 decades: coefficients span ~25 decades (like char_poly).
    # Reference: the known roots; tolerance 1e-9 relative.
    roots = np.array([-0.5, -30.0, -200 + 900j, -200 - 900j, -5e3, -1.2e4 + 3e4j, -1.2e4 - 3e4j, -8e4])
    poly = np.real(np.poly(roots)) * 1e-7
    got = np.sort_complex(lti_roots.scaled_roots(np.vstack([poly, 3.0 * poly]))[1])
    ref = np.sort_complex(roots)
    assert np.max(np.abs(got - ref) / np.abs(ref)) < 1e-9


def test_rightmost_and_reference_frequency():
    r = np.array([[-1 + 2j, -1 - 2j, -3.0], [0.5, -2.0, -1 + 0j]])
    assert lti_roots.rightmost(r)[0] == -1 + 2j and lti_roots.rightmost(r)[1] == 0.5
    # w0 = |a_d / a_0|^(1/d) is the geometric mean of the root magnitudes: (s+10)(s+1000) -> 100
    assert lti_roots.reference_frequency([[1.0, 1010.0, 1e4]])[0] == pytest.approx(100.0)
    assert lti_roots.pole_text(-3 + 4j) == "-3 ± 4j rad/s" and lti_roots.pole_text(complex(70.3, 0)) == "+70.3 rad/s"


@pytest.mark.check("stability")
def test_an_empty_batch_gives_an_empty_metric():
    for name, target in [("stability", "closed_loop"), ("bandwidth", "closed_loop"), ("overshoot", "closed_loop")]:
        m = get_check(name)(RIG, np.zeros((0, 3)), target=target)
        assert m.values.shape == (0,) and m.valid.shape == (0,)


def test_modal_step_on_a_uniform_grid_with_a_geometric_tail():
    # The step checks evaluate y(t) on a uniform grid followed by a geometric tail (horizon
    # extension); the modal response uses a running product on the uniform part and exp on the
    # tail.  Reference: the analytic step response of wn^2/(s^2 + 2 zeta wn s + wn^2),
    # y = 1 - exp(-zeta wn t) (cos wd t + zeta/sqrt(1-zeta^2) sin wd t), wd = wn sqrt(1-zeta^2);
    # tolerance 1e-12 absolute (running product: ~j eps after j steps).
    wn, zeta = np.array([300.0, 40.0]), np.array([0.3, 0.7])
    num = np.stack([np.zeros(2), np.zeros(2), wn ** 2], axis=1)
    den = np.stack([np.ones(2), 2 * zeta * wn, wn ** 2], axis=1)
    wd = wn * np.sqrt(1 - zeta ** 2)

    def analytic(tt):                      # tt (2, m): one time row per system
        return 1 - np.exp(-(zeta * wn)[:, None] * tt) * (
            np.cos(wd[:, None] * tt) + (zeta / np.sqrt(1 - zeta ** 2))[:, None] * np.sin(wd[:, None] * tt))

    t = np.concatenate([np.linspace(0.0, 0.2, 1001), np.geomspace(0.2, 5.0, 400)[1:]])
    ms = lti_step.modal_step(num, den)
    assert not ms.fallback.any()
    shared = np.vstack([t, t])
    np.testing.assert_allclose(ms.response(t), analytic(shared), rtol=0, atol=1e-12)
    # the same on a grid that is uniform throughout, and on per-sample (not shared) times
    np.testing.assert_allclose(ms.response(t[:1001]), analytic(shared[:, :1001]), rtol=0, atol=1e-12)
    own = np.vstack([t, 0.5 * t])
    np.testing.assert_allclose(ms.response(own), analytic(own), rtol=0, atol=1e-12)

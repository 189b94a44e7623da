"""Tests of models.qft (templates, tracking and stability bounds) and the qft_nominal_design check."""
from __future__ import annotations

import dataclasses
import json

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from dlsq import models
from dlsq.models import qft
from dlsq.models.uncertainty import UncertaintyBox


@pytest.fixture(scope="module")
def rig():
    return models.load_rig()


@pytest.fixture(scope="module")
def tpls(rig):
    # the design check's cache: the templates are computed once for this module and the check
    from dlsq.verification.checks.qft import design_templates

    return design_templates(rig, 0.01, 0.05)


def _gain_only_rig(rig):
    lo, hi = rig.box.low_array, rig.box.high_array
    box = UncertaintyBox(low=(lo[0], lo[1], lo[2]), high=(hi[0], lo[1], lo[2]))
    return dataclasses.replace(rig, box=box)


def _point_rig(rig):
    lo = rig.box.low_array
    return dataclasses.replace(rig, box=UncertaintyBox(low=tuple(lo), high=tuple(lo)))


# ----------------------------------------------------------------------------------- templates
@pytest.mark.parametrize("w", qft.TEMPLATE_FREQUENCIES_RAD_S)
def test_gain_only_template_is_vertical_segment(rig, w):
    """Only K_qi uncertain: P = K_qi * (fixed), so the template is a vertical segment of length
    20 log10(K_max/K_min) dB (exact; tolerance 1e-9 dB / 1e-9 deg)."""
    r = _gain_only_rig(rig)
    t = qft.template(r, w)
    expected = 20 * np.log10(rig.box.high_array[0] / rig.box.low_array[0])
    assert np.ptp(t.boundary[:, 0]) < 1e-9
    assert abs(np.ptp(t.boundary[:, 1]) - expected) < 1e-9
    assert abs(np.ptp(t.points[:, 1]) - expected) < 1e-9


@pytest.mark.parametrize("k", range(len(qft.TEMPLATE_FREQUENCIES_RAD_S)))
def test_nominal_point_is_nominal_plant_response(rig, tpls, k):
    """Nominal point vs python-control's evaluation of the coefficient-form plant (1e-9 relative)."""
    t = tpls[k]
    sys = models.plant_control(rig.actuator, rig.nominal())
    ref = complex(control.evalfr(sys, 1j * t.omega_rad_s))
    assert abs(t.nominal_response - ref) <= 1e-9 * abs(ref)
    assert abs(t.nominal[1] - 20 * np.log10(abs(ref))) <= 1e-9 * max(1.0, abs(t.nominal[1]))
    dph = (t.nominal[0] - np.degrees(np.angle(ref)) + 180.0) % 360.0 - 180.0
    assert abs(dph) < 1e-7
    np.testing.assert_array_equal(t.nominal_sample, rig.box.nominal_qft())


def test_nominal_phase_unwrapped_continuously(rig, tpls):
    """Nominal plant phases at increasing omega_T are continuous from DC (no 360 deg jumps):
    compare with np.unwrap of python-control's response on a dense grid (1e-6 deg)."""
    w = np.array([t.omega_rad_s for t in tpls])
    sys = models.plant_control(rig.actuator, rig.nominal())
    dense = np.unique(np.concatenate([np.geomspace(1e-3, w.max(), 5000), w]))
    ph = np.degrees(np.unwrap(np.angle(np.asarray(sys(1j * dense)))))
    ref = ph[np.searchsorted(dense, w)]
    np.testing.assert_allclose([t.nominal[0] for t in tpls], ref, atol=1e-6)


def test_refinement_converges_and_records_tolerance(tpls):
    for t in tpls:
        assert t.converged, (t.omega_rad_s, t.changes)
        assert t.achieved_db <= t.tol_db and t.achieved_deg <= t.tol_deg
        assert t.level == t.levels[-1] and len(t.changes) == len(t.levels) - 1
        assert np.allclose(t.boundary[0], t.boundary[-1])     # closed polyline


def test_template_ends_are_flow_gain_segments(rig, tpls):
    """The extreme phases are reached at one (omega_n, zeta) corner only, so there the template is a
    vertical segment of exactly 20 log10(K_max/K_min) dB (1e-9 dB)."""
    k = 20 * np.log10(rig.box.high_array[0] / rig.box.low_array[0])
    for t in tpls:
        assert abs(t.upper_db[0] - t.lower_db[0] - k) < 1e-9
        assert abs(t.upper_db[-1] - t.lower_db[-1] - k) < 1e-9


def test_coarser_tolerance_is_recorded(rig):
    t = qft.template(rig, 514.8, tol_db=0.1, tol_deg=0.5)
    assert (t.tol_db, t.tol_deg) == (0.1, 0.5)
    assert t.converged and t.achieved_db <= 0.1 and t.achieved_deg <= 0.5


def test_templates_largest_near_valve_natural_frequency(tpls):
    """Paper Sec. 3.2: templates are largest around 290-515 rad/s; at low frequency their height is
    the flow-gain spread 20 log10(2.2376/1.8308) = 1.74 dB plus a small valve contribution."""
    height = {t.omega_rad_s: np.ptp(t.boundary[:, 1]) for t in tpls}
    width = {t.omega_rad_s: np.ptp(t.boundary[:, 0]) for t in tpls}
    assert max(width, key=width.get) in (293.2, 514.8, 904.0)
    assert 1.74 <= height[10.0] < 1.8


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 13), st.lists(st.floats(0, 1), min_size=3, max_size=3))
def test_every_box_point_lies_in_its_template(rig, tpls, k, u):
    """Any plant of the box (interior included) maps inside the template (within its tolerance)."""
    t = tpls[k]
    x = rig.box.from_unit_cube(np.array(u))[None, :]
    p = models.plant_freqresp(rig.actuator, x, [t.omega_rad_s])[0, 0]
    ph = t.nominal[0] + np.degrees(np.angle(p / t.nominal_response))
    assert t.contains(ph, 20 * np.log10(abs(p)), slack_db=t.tol_db, slack_deg=t.tol_deg)


# ------------------------------------------------------------------------------------- bounds
def _circle_crossings(phase_deg, m_db):
    """M-circle |L/(1+L)| = M as a circle (centre -M^2/(M^2-1), radius M/(M^2-1)) cut by the ray
    x e^{j phi}: x^2 - 2 x c cos(phi) + c^2 - r^2 = 0.  Independent of models.qft's quadratic."""
    M = 10 ** (m_db / 20)
    c, r = -M**2 / (M**2 - 1), M / (M**2 - 1)
    cphi = np.cos(np.radians(phase_deg))
    disc = (c * cphi) ** 2 - c**2 + r**2
    if disc <= 0:
        return None
    x1, x2 = c * cphi - np.sqrt(disc), c * cphi + np.sqrt(disc)
    if x2 <= 0:
        return None
    return 20 * np.log10(x1), 20 * np.log10(x2)


@pytest.mark.parametrize("phase", [-180.0, -160.0, -140.0, -200.0, -228.0, -90.0, -10.0])
def test_one_point_stability_bound_is_m_circle_crossing(rig, phase):
    r = _point_rig(rig)
    t = qft.template(r, 904.0)
    sb = qft.stability_bound(r, 904.0, [phase], template=t)
    ref = _circle_crossings(phase, 2.0)
    if ref is None:
        assert not sb.forbidden[0]
    else:
        assert sb.forbidden[0]
        assert abs(sb.lower_db[0] - ref[0]) < 1e-9 and abs(sb.upper_db[0] - ref[1]) < 1e-9


@settings(max_examples=60, deadline=None)
@given(st.floats(-360.0, 0.0), st.floats(0.5, 6.0))
def test_m_circle_crossings_property(phase, m_db):
    """models.qft's quadratic vs the circle geometry (1e-9 dB where the ray crosses clearly)."""
    cr = qft.m_circle_crossings(np.array([phase]), m_db)
    ref = _circle_crossings(phase, m_db)
    if ref is None:
        assert not cr.crosses[0]
    elif ref[1] - ref[0] > 1e-6:
        assert cr.crosses[0]
        assert abs(cr.lower_db[0] - ref[0]) < 1e-9 and abs(cr.upper_db[0] - ref[1]) < 1e-9
    # and at the crossings |L/(1+L)| = M
    if cr.crosses[0]:
        for x_db in (cr.lower_db[0], cr.upper_db[0]):
            L = 10 ** (x_db / 20) * np.exp(1j * np.radians(phase))
            assert abs(20 * np.log10(abs(L / (1 + L))) - m_db) < 1e-7


def test_m_circle_contour_is_on_the_circle():
    c = qft.m_circle_contour(2.0)
    L = 10 ** (np.array(c["mag_db"]) / 20) * np.exp(1j * np.radians(c["phase_deg"]))
    np.testing.assert_allclose(20 * np.log10(np.abs(L / (1 + L))), 2.0, atol=1e-6)


def test_stability_band_against_sampled_template(rig, tpls):
    """Brute force over every sampled plant point (faces, not just the boundary): just inside the band
    edge some point has |L/(1+L)| > 2 dB; 0.05 dB outside none has."""
    t = tpls[7]                                            # 904 rad/s, the paper's critical template
    phases = np.array([-230.0, -200.0, -180.0, -150.0])
    sb = qft.stability_bound(rig, t.omega_rad_s, phases, template=t)
    rel = t.points - t.nominal[None, :]
    for k, ph in enumerate(phases):
        assert sb.forbidden[k]

        def peak(g, ph=ph):
            L = 10 ** ((g + rel[:, 1]) / 20) * np.exp(1j * np.radians(ph + rel[:, 0]))
            return np.max(20 * np.log10(np.abs(L / (1 + L))))

        assert peak(sb.lower_db[k] + 0.05) > 2.0 and peak(sb.upper_db[k] - 0.05) > 2.0
        assert peak(sb.lower_db[k] - 0.05) <= 2.0 and peak(sb.upper_db[k] + 0.05) <= 2.0


@pytest.mark.parametrize("phase", [-120.0, -200.0, -300.0])
def test_tracking_bound_gain_only_template_vs_brentq(rig, phase):
    """Gain-only template at 10 rad/s: the spread of 20log|T| over the segment (1001 points) minus
    delta, solved for the nominal gain with brentq (scipy), agrees to 1e-3 dB."""
    r = _gain_only_rig(rig)
    w = 10.0
    t = qft.template(r, w)
    delta = float(qft.tracking_tolerance_db(r, w)[0])
    ref_delta = 20 * np.log10(abs(r.upper_bound.to_control()(1j * w)) / abs(r.lower_bound.to_control()(1j * w)))
    assert abs(delta - ref_delta) < 1e-9
    k_db = np.linspace(0, 20 * np.log10(r.box.high_array[0] / r.box.low_array[0]), 1001)

    def excess(g):
        L = 10 ** ((g + k_db) / 20) * np.exp(1j * np.radians(phase))
        m = 20 * np.log10(np.abs(L / (1 + L)))
        return np.ptp(m) - delta

    gs = np.arange(100.0, -60.0, -0.25)
    first_bad = next(g for g in gs if excess(g) > 0)
    ref = brentq(excess, first_bad, first_bad + 0.25, xtol=1e-8)
    b = qft.tracking_bound(r, w, [phase], template=t)[0]
    assert abs(b - ref) < 1e-3


@pytest.mark.parametrize("k", [1, 4, 6])
def test_tracking_bound_against_brute_force_box_grid(rig, tpls, k):
    """At the computed bound (nominal loop's own phase) the spread of 20log|L/(1+L)| over a 41^3 grid
    of the whole box (interior included, independent of the boundary) equals delta: 0.01 dB lower it
    exceeds delta, 0.01 dB higher it does not: the true bound is within 0.01 dB (the template
    tolerance) of the computed one."""
    t = tpls[k]
    w = t.omega_rad_s
    ph = float(qft.nominal_loop_nichols(rig, [w])["phase_deg"][0])
    b = float(qft.tracking_bound(rig, w, [ph], template=t)[0])
    delta = float(qft.tracking_tolerance_db(rig, w)[0])
    g = np.linspace(0, 1, 41)
    x = rig.box.from_unit_cube(np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T)
    r = models.plant_freqresp(rig.actuator, x, [w])[:, 0] / t.nominal_response

    def spread(gain_db):
        L = 10 ** (gain_db / 20) * np.exp(1j * np.radians(ph)) * r
        return np.ptp(20 * np.log10(np.abs(L / (1 + L))))

    assert spread(b - 0.01) > delta
    assert spread(b + 0.01) <= delta
    assert abs(spread(b) - delta) <= t.tol_db


def test_tracking_bound_result_flags_and_delta(rig, tpls):
    tb = qft.tracking_bound_result(rig, 10.0, qft.default_phase_grid(10.0), template=tpls[0])
    assert tb.bound_db.shape == tb.phases_deg.shape == tb.clipped_below.shape
    assert not tb.clipped_below.any()     # delta(10) ~ 0.2 dB < template height: bounded everywhere
    assert tb.delta_db > 0 and np.all(np.isfinite(tb.bound_db))


# --------------------------------------------------------------------------------- design check
@pytest.mark.check("qft_nominal_design")
def test_design_check_registered_and_consistent(rig, tpls):
    from dlsq.verification.catalog import get_check

    spec = get_check("qft_nominal_design")
    assert (spec.unit, spec.kind, spec.targets) == ("dB", "design", ("nominal_loop",))
    m = spec(rig, rig.nominal()[None, :], target="nominal_loop")
    margins = {k: v[0] for k, v in m.extra.items() if k.endswith("_rad_s") and "margin" in k
               and m.extra.get(k.replace("stability_margin_db", "stability_band"), [True])[0]}
    assert m.values[0] == pytest.approx(min(margins.values()), abs=1e-12)
    key = min(margins, key=margins.get)
    assert key.endswith(f"_at_{m.at_rad_s[0]:g}_rad_s")
    assert sum(k.startswith("tracking") for k in margins) == 7


@pytest.mark.check("qft_nominal_design")
def test_design_check_tracking_margin_moves_with_controller_gain(rig):
    """Bounds do not depend on G: doubling G raises every tracking margin by 20 log10(2) dB (1e-3 dB,
    the bisection resolution plus template tolerance effects are far below)."""
    from dlsq.verification.catalog import get_check

    spec = get_check("qft_nominal_design")
    g2 = dataclasses.replace(rig.controller, num=tuple(2 * c for c in rig.controller.num))
    r2 = dataclasses.replace(rig, controller=g2)
    a = spec(rig, rig.nominal()[None, :], target="nominal_loop").extra
    b = spec(r2, rig.nominal()[None, :], target="nominal_loop").extra
    for w in qft.BOUND_FREQUENCIES_RAD_S:
        key = f"tracking_margin_db_at_{w:g}_rad_s"
        assert b[key][0] - a[key][0] == pytest.approx(20 * np.log10(2), abs=1e-3)


@pytest.mark.check("qft_nominal_design")
def test_design_margins_do_not_depend_on_the_choice_of_nominal(rig):
    """QFT bounds move with the nominal point exactly as L0 does, so every margin is the same
    whichever box plant is called nominal (the vertices here; 2e-3 dB: bisection and template
    tolerance)."""
    from dlsq.verification.catalog import get_check

    x = np.vstack([rig.nominal(), rig.box.vertices()[[3, 6, 7]]])
    m = get_check("qft_nominal_design")(rig, x, target="nominal_loop")
    np.testing.assert_allclose(m.values, m.values[0], atol=2e-3)
    for k, v in m.extra.items():
        if "margin" in k:
            np.testing.assert_allclose(v, v[0], atol=2e-3, err_msg=k)


@pytest.mark.check("qft_nominal_design")
def test_design_check_unstable_nominal_loop_is_invalid(rig):
    from dlsq.verification.checks.poles import rightmost_closed_loop_pole
    from dlsq.verification.catalog import get_check

    g = dataclasses.replace(rig.controller, num=tuple(30 * c for c in rig.controller.num))
    r = dataclasses.replace(rig, controller=g)
    pole = rightmost_closed_loop_pole(r, r.nominal()[None, :])[0]
    m = get_check("qft_nominal_design")(r, r.nominal()[None, :], target="nominal_loop")
    assert m.valid[0] == (pole.real < 0)
    assert pole.real >= 0 and not m.valid[0] and "unstable" in m.reasons[0]


def test_requirement_document_loads():
    from dlsq.verification.requirements import load_requirements
    from fakes import PINNED_REQUIREMENTS as REQUIREMENTS_DIR

    reqs = load_requirements(REQUIREMENTS_DIR)
    r = reqs.by_id["DLS-QFT-001"]
    assert r.verification.check == "qft_nominal_design" and r.verification.of == "nominal_loop"
    assert set(r.derived_from) == {"DLS-FRQ-005", "DLS-FRQ-006"}


def test_evidence_is_json_and_nan_free(rig, tpls):
    e = qft.qft_evidence(rig, phase_step_deg=10.0, template_list=tpls)
    json.dumps(e, allow_nan=False)
    assert len(e["templates"]) == 14 and len(e["tracking_bounds"]) == 7 and len(e["stability_bounds"]) == 14
    assert e["m_circle"]["m_db"] == 2.0
    assert any(s["any_forbidden"] for s in e["stability_bounds"])


def test_templates_with_the_defaults_spelled_out_are_the_same_computation(rig):
    """The design check passes its tolerance options, the chart evidence none: one computation."""
    omegas = qft.TEMPLATE_FREQUENCIES_RAD_S[:2]
    a = qft.templates(rig, omegas)
    assert qft.templates(rig, omegas, tol_db=0.01, tol_deg=0.05) is a
    coarse = qft.templates(rig, omegas, tol_db=0.02)
    assert coarse is not a and coarse[0].tol_db == 0.02

"""Airframe (Eq. 13), ISA flight condition, hinge moment (Eq. 1) and the rig's aircraft section."""
import math
import re
import tempfile
from pathlib import Path

import control
import numpy as np
import pytest

from dlsq import models
from dlsq.models import InputError
from dlsq.models.atmosphere import flight_condition, isa
from dlsq.models.rig import RIGS_DIR

# Eq. 13 as printed in the paper (signs as read in docs/paper-readings.md), typed here independently of the rig
A13 = np.array([[-2.9367, 1.0], [27.7276, -0.5582]])
B13 = np.array([-0.0087, -1.5682])

RIG = models.load_rig()
DEFAULT = models.rig_path("nam-hong-2002")
TEXT = DEFAULT.read_text(encoding="utf-8")


def test_rig_airframe_is_eq13():
    sp = RIG.aircraft.airframe
    np.testing.assert_array_equal(sp.a, A13)
    np.testing.assert_array_equal(sp.b, B13)


def test_open_loop_has_exactly_one_unstable_pole():
    sp = RIG.aircraft.airframe
    eig = np.sort_complex(np.linalg.eigvals(A13))
    # analytic quadratic s^2 - tr s + det = 0
    tr, det = np.trace(A13), np.linalg.det(A13)
    roots = np.sort_complex(np.array([(tr - math.sqrt(tr**2 - 4 * det)) / 2, (tr + math.sqrt(tr**2 - 4 * det)) / 2]))
    np.testing.assert_allclose(np.sort_complex(sp.open_loop_poles()), eig, rtol=1e-12)
    np.testing.assert_allclose(roots, eig, rtol=1e-12)
    assert np.sum(eig.real > 0) == 1
    assert eig.real.max() == pytest.approx(3.6509, abs=1e-4)     # pitch divergence, time to double 0.19 s


def test_isa_sea_level_and_tropopause_against_icao_table():
    sl = isa(0.0)
    assert sl.speed_of_sound_m_s == pytest.approx(340.294, abs=1e-3)     # ICAO Doc 7488 table
    assert sl.density_kg_m3 == pytest.approx(1.2250, abs=1e-4)
    top = isa(11000.0)
    assert top.temperature_k == pytest.approx(216.65, abs=1e-9)
    assert top.pressure_pa == pytest.approx(22632.0, rel=1e-4)           # ICAO table 22,632 Pa
    with pytest.raises(ValueError, match="altitude_m"):
        isa(-1.0)


def test_flight_condition_mach_09_sea_level():
    fc = RIG.aircraft.flight
    # q_bar = (gamma/2) p M^2, an identity independent of the density path
    q_pa = 0.7 * 101325.0 * 0.9**2
    assert fc.dynamic_pressure_psi == pytest.approx(q_pa / 6894.757293168, rel=1e-9)
    assert fc.speed_ft_s == pytest.approx(0.9 * 340.294 / 0.3048, rel=1e-5)   # ~1004.8 ft/s
    assert fc.speed_over_g_s == pytest.approx(fc.speed_ft_s / 32.174049, rel=1e-6)
    with pytest.raises(ValueError, match="mach"):
        flight_condition(0.0, 0.0)


def test_nz_to_delta_is_non_minimum_phase():
    sp = RIG.aircraft.airframe
    vg = sp.speed_over_g_s
    # n_z = V/g (q - alpha_dot) built here from Eq. 13 directly
    c = vg * (np.array([0.0, 1.0]) - A13[0])
    d = -vg * B13[0]
    z = control.zeros(control.ss(A13, B13[:, None], c[None, :], d))
    assert np.sum(z.real > 0) == 1
    # analytic zeros: numerator c adj(sI - A) B + d det(sI - A)
    adj0 = np.array([[-A13[1, 1], A13[0, 1]], [A13[1, 0], -A13[0, 0]]])     # adj(sI - A) = s I + adj0
    num = np.polyadd(d * np.poly(A13), np.array([0.0, c @ B13, c @ adj0 @ B13]))
    zz = np.roots(num)
    np.testing.assert_allclose(np.sort_complex(zz), np.sort_complex(z), rtol=1e-9)


def test_trim_and_hinge_moment_in_paper_range():
    ac = RIG.aircraft
    alpha, q, delta = ac.airframe.trim(1.0)
    # the trim satisfies Eq. 13 with zero derivatives and n_z = 1 g
    np.testing.assert_allclose(A13 @ [alpha, q] + B13 * delta, 0.0, atol=1e-14)
    assert ac.airframe.speed_over_g_s * (-A13[0, 0] * alpha - B13[0] * delta) == pytest.approx(1.0, rel=1e-12)
    assert q == pytest.approx(1.0 / ac.airframe.speed_over_g_s, rel=1e-2)   # steady pull-up: q ~ g/V
    m = ac.hinge.moment(alpha, delta)
    # q_bar S c_bar (C_ha alpha + C_hd delta) recomputed from the rig's numbers
    ref = ac.flight.dynamic_pressure_psi * 43200 * 135.84 * (0.0093 * alpha + 0.0155 * math.radians(delta))
    assert m == pytest.approx(ref, rel=1e-12)
    assert 100.0 <= abs(m) <= 10000.0                                     # Sec. 2.1 range (lbf in)


def test_parameters_have_units_and_sources():
    ps = RIG.aircraft.parameters
    assert len(ps) == 22
    for p in ps:
        assert p.name.startswith("aircraft.") and p.unit and p.source.strip()
    names = {p.name for p in ps}
    assert "aircraft.short_period.m_alpha" in names and "aircraft.hinge_moment.horn_radius" in names


def test_override_reaches_the_aircraft_section():
    rig = models.load_rig(overrides=["aircraft.hinge_moment.horn_radius=6"])
    assert rig.aircraft.hinge.horn_radius_in == 6.0


def _load(text):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "rig.yaml"
        p.write_text(text, encoding="utf-8")
        return models.load_rig(p)


def _line(pattern):
    for i, line in enumerate(TEXT.splitlines(), start=1):
        if re.search(pattern, line):
            return i
    raise AssertionError(pattern)


@pytest.mark.parametrize("pattern, old, new, field, message", [
    (r"^\s+horn_radius:", "value: 5.0", "value: 0", "aircraft.hinge_moment.horn_radius.value", "must be positive"),
    (r"^\s+mach:", "value: 0.9", "value: fast", "aircraft.flight_condition.mach.value", "must be a number"),
    (r"^\s+z_w:", "unit: \"1/s\"", "unit: furlong", "aircraft.short_period.z_w.unit", "unknown unit"),
    (r"^\s+spool_frequency:", "spool_frequency:", "spool_frequncy:", "aircraft.ddv.spool_frequncy", "unknown key"),
    (r"^\s+altitude:", "value: 0,", "value: 20000,", "aircraft.flight_condition.altitude", "ISA"),
    (r"^\s+paf_pole:", "value: 60,", "value: 10,", "aircraft.pitch_law.paf_pole", "pole above its zero"),
])
def test_bad_aircraft_section_names_file_line_field(pattern, old, new, field, message):
    ln = _line(pattern)
    lines = TEXT.splitlines(keepends=True)
    assert old in lines[ln - 1]
    lines[ln - 1] = lines[ln - 1].replace(old, new, 1)
    with pytest.raises(InputError) as exc:
        _load("".join(lines))
    issues = [i for i in exc.value.issues if i.field.startswith(field)]
    assert issues, str(exc.value)
    assert message in issues[0].message
    assert issues[0].line == ln
    assert "rig.yaml" in issues[0].file


def test_rig_without_aircraft_section_loads_and_simulate_says_so():
    from dlsq.models.simulate import simulate

    head = TEXT.split("\n# Aircraft-integrated simulation")[0]
    rig = _load(head)
    assert rig.aircraft is None
    with pytest.raises(InputError, match="aircraft"):
        simulate(rig, rig.box.vertices()[:1])


@pytest.mark.parametrize("rig_name", sorted(p.stem for p in RIGS_DIR.glob("*.yaml")))
def test_aircraft_derivatives_carry_their_source_units(rig_name):
    """Eq. 13's derivatives in the units their sources state, values unchanged by the conversion."""
    import yaml

    from dlsq.models import load_rig

    expected = {"z_w": "1/s", "m_alpha": "1/s^2", "m_q": "1/s", "z_delta_over_v": "(rad/s)/deg",
                "m_delta": "(rad/s^2)/deg"}
    doc = yaml.safe_load((RIGS_DIR / f"{rig_name}.yaml").read_text())
    if "aircraft" not in doc:          # a user's rig without the integrated simulation (README)
        pytest.skip(f"{rig_name} has no aircraft section")
    raw = doc["aircraft"]["short_period"]
    params = {p.name.rsplit(".", 1)[-1]: p for p in load_rig(rig_name).parameters if "short_period" in p.name}
    for key, unit in expected.items():
        assert params[key].unit == unit and raw[key]["unit"] == unit
        assert params[key].value == raw[key]["value"]          # internal unit = the paper's

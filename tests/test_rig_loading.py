"""Rig loading: dotted overrides and bad rig files -> one clear InputError naming file, line, field.

Every bad file is the shipped default rig with exactly one line changed; the expected line
number is that line's (found by searching the text, independent of the loader's line map).
"""
import re
import string
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from dlsq import models
from dlsq.models import InputError
from dlsq.models.rig import ACTUATOR_PARAMS, TF_KEYS, TOP_KEYS, VALVE_PARAMS

DEFAULT = models.rig_path("nam-hong-2002")
TEXT = DEFAULT.read_text(encoding="utf-8")
LINES = TEXT.splitlines(keepends=True)


def _line_of(pattern: str, start: int = 0) -> int:
    """1-based number of the first line at or after ``start`` (0-based) matching ``pattern``."""
    rx = re.compile(pattern)
    for i in range(start, len(LINES)):
        if rx.search(LINES[i]):
            return i + 1
    raise AssertionError(f"pattern {pattern!r} not in the default rig")


def _with_line(lineno: int, old: str, new: str) -> str:
    lines = list(LINES)
    assert old in lines[lineno - 1], (old, lines[lineno - 1])
    lines[lineno - 1] = lines[lineno - 1].replace(old, new, 1)
    return "".join(lines)


def _load_text(text: str, tmpdir: Path, name="bad.yaml"):
    p = tmpdir / name
    p.write_text(text, encoding="utf-8")
    return models.load_rig(p), p


def test_override_changes_rod_stiffness():
    base = models.load_rig("nam-hong-2002")
    rig = models.load_rig("nam-hong-2002", overrides=["load_actuator.rod_stiffness=200000"])
    assert rig.actuator.rod_stiffness == 200000.0
    assert base.actuator.rod_stiffness == 100000.0      # Sec. 4.2 value untouched in the default
    assert rig.overrides == (("load_actuator.rod_stiffness", 200000),)
    # and the plant changes accordingly: F/Q_L's high-frequency gain is ~K_RL/A-dependent
    v = base.box.vertices()[:1]
    assert not np.allclose(base.frequency_response(v, [904.0]).plant, rig.frequency_response(v, [904.0]).plant)


def test_override_of_a_range_and_a_controller_gain():
    rig = models.load_rig("nam-hong-2002", overrides=["servo_valve.damping=[0.6, 0.9]", "controller.gain=0.002"])
    assert rig.box.low[2] == 0.6 and rig.box.high[2] == 0.9
    assert rig.controller.dc_gain() == pytest.approx(0.002, rel=1e-14)


@pytest.mark.parametrize("override,named", [
    ("load_actuator.rod_stifness=200000", "load_actuator.rod_stifness"),
    ("load_actuatr.rod_stiffness=1", "load_actuatr"),
    ("rod_stiffness", "rod_stiffness"),            # no '=' at all
])
def test_unknown_override_path_is_a_clear_error(override, named):
    with pytest.raises(InputError) as exc:
        models.load_rig("nam-hong-2002", overrides=[override])
    msg = str(exc.value)
    assert named in msg and "Traceback" not in msg
    assert exc.value.issues[0].file == "--set"


def test_override_with_bad_value_reports_the_field():
    with pytest.raises(InputError) as exc:
        models.load_rig("nam-hong-2002", overrides=["load_actuator.rod_stiffness=stiff"])
    issue = exc.value.issues[0]
    assert issue.field == "load_actuator.rod_stiffness.value" and issue.message == "must be a number"
    # blamed on the override, not on the rig file's line (which holds a good number)
    assert issue.line is None and issue.origin == "--set load_actuator.rod_stiffness=stiff"
    assert issue.format().startswith("--set load_actuator.rod_stiffness=stiff: must be a number")


AREA = _line_of(r"^  piston_area:")
WN = _line_of(r"^  natural_frequency:")
CASES = {
    # name: (line, old, new, expected field, expected message fragment)
    "missing unit": (AREA, "unit: in^2, ", "", "load_actuator.piston_area", "missing field 'unit'"),
    "unknown unit": (AREA, "unit: in^2", "unit: furlong^2", "load_actuator.piston_area.unit", "unknown unit"),
    "inverted range": (WN, "range: [40, 75]", "range: [75, 40]", "servo_valve.natural_frequency.range",
                       "inverted range"),
    "NaN": (AREA, "value: 3.5", "value: .nan", "load_actuator.piston_area.value", "must be finite"),
    "typo key": (AREA, "piston_area:", "piston_aera:", "load_actuator.piston_aera", "unknown key"),
    "wrong type": (AREA, "value: 3.5", "value: big", "load_actuator.piston_area.value", "must be a number"),
    "negative": (AREA, "value: 3.5", "value: -3.5", "load_actuator.piston_area.value", "must not be negative"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_rig_file_names_file_line_and_field(case, tmp_path):
    line, old, new, field, fragment = CASES[case]
    if case != "typo key":
        assert old in LINES[line - 1]
    text = _with_line(line, old, new)
    with pytest.raises(InputError) as exc:
        _load_text(text, tmp_path)
    hits = [i for i in exc.value.issues if i.field == field and fragment in i.message]
    assert hits, str(exc.value)
    assert hits[0].line == line
    assert hits[0].file == str(tmp_path / "bad.yaml")
    assert str(exc.value).startswith(f"{tmp_path / 'bad.yaml'}:")
    assert f":{line}: {field}" in str(exc.value)


def test_malformed_yaml_names_the_line(tmp_path):
    text = _with_line(AREA, "{value: 3.5,", "{value: [3.5,")
    with pytest.raises(InputError) as exc:
        _load_text(text, tmp_path)
    assert exc.value.issues[0].line is not None and abs(exc.value.issues[0].line - AREA) <= 1


def test_all_problems_reported_together(tmp_path):
    lines = list(LINES)
    lines[AREA - 1] = lines[AREA - 1].replace("unit: in^2", "unit: furlong^2")
    lines[WN - 1] = lines[WN - 1].replace("[40, 75]", "[75, 40]")
    with pytest.raises(InputError) as exc:
        _load_text("".join(lines), tmp_path)
    assert {i.line for i in exc.value.issues} >= {AREA, WN}


# ---------------------------------------------------------------- hypothesis: misspelled keys
def _targets():
    """(section, key, 0-based line index, text to replace, indent) for keys that may be misspelled."""
    out = []
    for k in sorted(TOP_KEYS & {m.group(1) for m in re.finditer(r"^([a-z_]+):", TEXT, re.M)}):
        i = _line_of(rf"^{k}:") - 1
        out.append(("", k, i, f"{k}:", set(TOP_KEYS) | {"aircraft"}))
    for sec, keys in (("servo_valve", VALVE_PARAMS), ("load_actuator", ACTUATOR_PARAMS), ("controller", TF_KEYS)):
        start = _line_of(rf"^{sec}:")
        for k in sorted(keys):
            if not re.search(rf"^  {k}:", "".join(LINES[start:start + 30]), re.M):
                continue
            i = _line_of(rf"^  {k}:", start) - 1
            out.append((sec, k, i, f"  {k}:", set(keys)))
    start = _line_of(r"^load_actuator:")
    for inner in ("value", "unit", "source"):
        out.append(("load_actuator.surface_mass", inner, _line_of(r"^  surface_mass:", start) - 1,
                    f"{inner}:", {"value", "unit", "source"}))
    return out


TARGETS = _targets()


@st.composite
def misspelling(draw):
    sec, key, idx, old, allowed = draw(st.sampled_from(TARGETS))
    kind = draw(st.sampled_from(["delete", "insert", "swap", "replace"]))
    pos = draw(st.integers(0, len(key) - 1))
    ch = draw(st.sampled_from(string.ascii_lowercase + "_"))
    if kind == "delete":
        bad = key[:pos] + key[pos + 1:]
    elif kind == "insert":
        bad = key[:pos] + ch + key[pos:]
    elif kind == "swap" and pos < len(key) - 1:
        bad = key[:pos] + key[pos + 1] + key[pos] + key[pos + 2:]
    else:
        bad = key[:pos] + ch + key[pos + 1:]
    if not bad or bad in allowed or not re.fullmatch(r"[a-z_][a-z0-9_]*", bad):
        bad = key + "x" if key + "x" not in allowed else key + "_zz"
    return sec, key, idx, old, bad


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(misspelling())
def test_misspelled_keys_are_always_rejected_naming_the_key(m):
    sec, key, idx, old, bad = m
    lines = list(LINES)
    assert old in lines[idx]
    lines[idx] = lines[idx].replace(old, old.replace(key, bad), 1)
    with tempfile.TemporaryDirectory() as d:
        with pytest.raises(InputError) as exc:
            _load_text("".join(lines), Path(d))
    field = f"{sec}.{bad}" if sec else bad
    hits = [i for i in exc.value.issues if i.message == "unknown key" and i.field == field]
    assert hits, str(exc.value)
    assert hits[0].line == idx + 1
    assert bad in str(exc.value)


def test_misspelled_transfer_function_field_is_an_input_error_not_a_keyerror(tmp_path):
    """Regression: a controller without 'name' used to raise KeyError from the loader."""
    line = _line_of(r"^  name: \"QFT force controller")
    with pytest.raises(InputError) as exc:
        _load_text(_with_line(line, "  name:", "  ame:"), tmp_path)
    fields = {(i.field, i.message) for i in exc.value.issues}
    assert ("controller.ame", "unknown key") in fields
    assert ("controller", "missing field 'name'") in fields

"""``method: test`` requirements: measured data against the model envelope (check ``measured_frf``).

Every data file is generated here from the models (``measured_fakes``); expected values come from
an independent brute-force envelope, never from the code under test.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
from pathlib import Path

import numpy as np
import pytest

from dlsq.models import load_rig
from dlsq.models.errors import InputError
from dlsq.cli import main
from dlsq.verification.engine import evaluate_requirement, qualify
from dlsq.verification.requirements import load_requirements
from measured_fakes import INTERIOR, coefficient_response, frf_csv, measured_req, prbs_log, write_rows

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def rig():
    return load_rig()


def _outcome(rig, folder):
    rs = load_requirements(folder)
    return evaluate_requirement(rig, rs[0]), rs


def _brute_upper_db(rig, f_hz, target="plant"):
    """max over a dense 3-D grid of the box of |H|dB, from the coefficient polynomials."""
    axes = [np.linspace(lo, hi, k) for lo, hi, k in zip(rig.box.low, rig.box.high, (5, 41, 21))]
    xs = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    w = 2 * np.pi * np.asarray(f_hz)
    return np.max(20 * np.log10(np.abs(coefficient_response(rig, xs, w, target))), axis=0)


@pytest.mark.check("measured_frf")
def test_plant_frf_at_an_interior_point_passes_0_3_db(rig, tmp_path):
    frf_csv(tmp_path / "data.csv", rig, "plant")
    measured_req(tmp_path)
    o, rs = _outcome(rig, tmp_path)
    assert o.verdict == "pass", o.message
    assert o.worst_case.value == 0.0          # small noise at an interior point: inside the envelope
    assert str(tmp_path / "data.csv") in rs.data_files


@pytest.mark.check("measured_frf")
def test_same_plant_4_db_too_high_fails_by_its_distance_above_the_envelope(rig, tmp_path):
    frf_csv(tmp_path / "data.csv", rig, "plant", offset_db=4.0, noise_db=0.0, noise_deg=0.0)
    measured_req(tmp_path)
    o, _ = _outcome(rig, tmp_path)
    assert o.verdict == "fail", o.message
    f = np.logspace(np.log10(0.5), np.log10(200.0), 120)
    f = f[(f >= 1) & (f <= 100)]
    meas = 20 * np.log10(np.abs(coefficient_response(rig, INTERIOR, 2 * np.pi * f, "plant"))) + 4.0
    expected = np.max(meas - _brute_upper_db(rig, f))     # the grid's max is <= the true max
    assert expected > 2.0
    assert o.worst_case.value == pytest.approx(expected, abs=0.02)
    assert o.worst_case.value <= expected + 1e-9


@pytest.mark.check("measured_frf")
def test_closed_loop_prbs_log_passes_0_5_db(rig, tmp_path):
    prbs_log(tmp_path / "log.csv", rig, "closed_loop")
    measured_req(tmp_path, of="closed_loop", file="log.csv", kind="time_series", input="command",
                 output="response", value=0.5)
    o, _ = _outcome(rig, tmp_path)
    assert o.verdict == "pass", o.message


@pytest.mark.check("measured_frf")
def test_displacement_per_volt_log_outside_the_box_fails(rig, tmp_path):
    # a valve far outside Eq. 7 (omega_n 20 Hz): the Fig. 5 path leaves the envelope
    x = np.array([2.0, 2 * np.pi * 20.0, 0.5])
    prbs_log(tmp_path / "log.csv", rig, "displacement_per_volt", x, duration_s=24.0, noise=0.0)
    measured_req(tmp_path, of="displacement_per_volt", file="log.csv", kind="time_series", input="command",
                 output="response", value=0.5, options="{band_hz: [1, 100], segment_s: 4}")
    o, _ = _outcome(rig, tmp_path)
    assert o.verdict == "fail" and o.worst_case.value > 3.0, o.message


@pytest.mark.check("measured_frf")
def test_low_coherence_bins_are_left_out_and_counted(rig, tmp_path):
    frf_csv(tmp_path / "data.csv", rig, "plant", offset_db=4.0, coherence=0.5)
    measured_req(tmp_path)
    o, _ = _outcome(rig, tmp_path)
    assert o.verdict == "fail" and not np.isfinite(o.worst_case.value or np.nan)
    assert "coherence" in o.message
    from dlsq.verification.checks.measured import compare, read_for

    v = load_requirements(tmp_path)[0].verification
    c = compare(rig, read_for(v.data, v.options), "plant", (1.0, 100.0), 0.9)
    assert c.bins_used == 0 and c.excluded == c.frequency_hz.size > 0


def test_example_requirement_passes_and_its_data_enter_the_inputs(rig):
    folder = ROOT / "examples" / "measured" / "requirements"
    rs = load_requirements(folder)
    data = ROOT / "examples" / "measured" / "data" / "synthetic-prbs-displacement.csv"
    assert data.stat().st_size < 1_000_000
    q = qualify(rig, rs, collect_evidence=False)
    assert [o.verdict for o in q.outcomes] == ["pass"], q.outcomes[0].message
    sha = hashlib.sha256(data.read_bytes()).hexdigest()
    assert sha in q.inputs.values()
    assert any(p.endswith("synthetic-prbs-displacement.csv") for p in q.inputs)


# ---------------------------------------------------------------------------------------------
# bad data: one InputError naming file, line and column, before any computation


def _bad(tmp_path, rows, header=("time_s", "command", "response"), **req):
    write_rows(tmp_path / "log.csv", header, rows)
    measured_req(tmp_path, of="closed_loop", file="log.csv", kind="time_series", input="command",
                 output="response", **req)
    with pytest.raises(InputError) as exc:
        load_requirements(tmp_path)
    return str(exc.value)


def _rows(n=5000, fs=1000.0):
    return [[k / fs, 0.9, 0.5] for k in range(n)]


def test_missing_column_names_file_line_and_column(tmp_path):
    msg = _bad(tmp_path, _rows(), header=("time_s", "command", "respons"))
    assert f"{tmp_path / 'log.csv'}:1: column 'response': missing column" in msg


def test_non_uniform_time(tmp_path):
    rows = _rows()
    rows[100][0] += 0.0004
    msg = _bad(tmp_path, rows)
    assert "log.csv:102: column 'time_s': time is not uniformly sampled" in msg


def test_non_increasing_time(tmp_path):
    rows = _rows()
    rows[10][0] = rows[9][0]
    assert "log.csv:12: column 'time_s': time does not increase" in _bad(tmp_path, rows)


@pytest.mark.parametrize("cell", ["nan", "abc", "", "inf"])
def test_nan_or_text_in_numbers(tmp_path, cell):
    rows = _rows()
    rows[41][2] = cell
    msg = _bad(tmp_path, rows)
    assert "log.csv:43: column 'response': not a" in msg and repr(cell) in msg


def test_record_too_short_for_the_lowest_frequency(tmp_path):
    msg = _bad(tmp_path, _rows(3000))        # 3 s; 1 Hz needs 3 segments of 2 s at 50 % overlap: 4 s
    assert "log.csv:3001: column 'time_s': record too short for the band's lowest frequency" in msg
    assert ">= 4000 samples" in msg


def test_unsorted_frequencies(tmp_path, rig):
    frf_csv(tmp_path / "data.csv", rig, f_hz=[1.0, 2.0, 5.0, 4.0, 10.0])
    measured_req(tmp_path)
    with pytest.raises(InputError, match=r"data.csv:5: column 'frequency_hz': frequencies not strictly increasing"):
        load_requirements(tmp_path)


def test_nonexistent_file_names_the_requirement_line(tmp_path):
    p = measured_req(tmp_path, file="nope.csv")
    with pytest.raises(InputError) as exc:
        load_requirements(tmp_path)
    assert f"{p}:9: verification.data.file: data file not found" in str(exc.value)
    assert "nope.csv" in str(exc.value)


def test_requirement_shape_errors(tmp_path, rig):
    frf_csv(tmp_path / "data.csv", rig)
    measured_req(tmp_path, kind="time_series", options="{band_hz: [100, 1]}",
                 extra="")
    with pytest.raises(InputError) as exc:
        load_requirements(tmp_path)
    msg = str(exc.value)
    assert "missing field 'input'" in msg and "missing field 'output'" in msg
    assert "verification.options.band_hz: option 'band_hz' of check 'measured_frf' outside its domain" in msg


def test_missing_column_exits_2_naming_the_file_and_writes_nothing(tmp_path):
    req = tmp_path / "reqs"
    req.mkdir()
    write_rows(req / "data.csv", ["frequency_hz", "magnitude_db"], [[1.0, 0.0], [2.0, 0.0]])
    measured_req(req)
    out = tmp_path / "out"
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["qualify", "--requirements", str(req), "--out", str(out)])
    assert code == 2
    assert f"{req / 'data.csv'}:1: column 'phase_deg': missing column" in err.getvalue()
    assert "Traceback" not in err.getvalue()
    assert not out.exists()


def test_results_inputs_and_report_figure(tmp_path, rig):
    from dlsq.reports.html import render_html
    from dlsq.verification.checks.measured import measured_evidence
    from dlsq.verification.evidence import jsonable

    frf_csv(tmp_path / "data.csv", rig)
    measured_req(tmp_path)
    rs = load_requirements(tmp_path)

    def collect(rig, requirements, outcomes):       # only the measured evidence (the rest takes seconds)
        return jsonable({"measured": {r.id: measured_evidence(rig, r) for r in requirements}, "notes": []})

    q = qualify(rig, rs, collect=collect, analyse=lambda rig, reqs: [])
    res = q.to_json()
    sha = hashlib.sha256((tmp_path / "data.csv").read_bytes()).hexdigest()
    assert res["inputs"][str(tmp_path / "data.csv")] == sha
    assert res["requirements"][0]["verdict"] == "pass"
    ev = res["evidence"]["measured"]["DLS-MEA-001"]
    assert ev["excursion_db"] == 0.0 and len(ev["envelope_db_min"]) == len(ev["frequency_hz"])
    # the paper's two extreme analytic cases (Fig. 5) lie inside the envelope over the whole box
    lo, hi = np.array(ev["envelope_db_min"]), np.array(ev["envelope_db_max"])
    for case in ev["extreme_cases"].values():
        m = np.array(case["magnitude_db"])
        assert np.all(m >= lo - 1e-9) and np.all(m <= hi + 1e-9)
    html = render_html(q)
    assert 'aria-label="measured-DLS-MEA-001"' in html and "against the model's envelope" in html

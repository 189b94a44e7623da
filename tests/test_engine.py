"""Engine: verdicts, worst cases, errors, decomposition, waivers, the record and its JSON.

The fake checks (``fakes`` and ``conftest``) are analytic in the sample: ``t_metric`` = 10 x
flow gain, so on the default rig (Eq. 7: K_qi in [1.8308, 2.2376] in^3/s/mA) every worst value
below is known exactly.
"""
from __future__ import annotations

import datetime as dt
import hashlib
import json

import numpy as np
import pytest

from dlsq.models import load_rig
from fakes import good_doc, write_req
from dlsq.verification.engine import qualify, vertex_records
from dlsq.verification.requirements import load_requirements

KQ_LO, KQ_HI = 1.8308, 2.2376
SYS = "id: DLS-SYS-001\ntitle: System\ntext: T\nsource: s\nverification: {method: decomposition}\n"


@pytest.fixture(scope="module")
def rig():
    return load_rig()


def _run(tmp_path, docs: dict, rig, **kw):
    for rid, text in docs.items():
        write_req(tmp_path, f"{rid}.yaml", text)
    reqs = load_requirements(tmp_path)
    return qualify(rig, reqs, **kw), reqs


def _by_id(q):
    return {o.requirement_id: o for o in q.outcomes}


def test_fail_worst_case_is_min_for_ge(tmp_path, rig, fake_checks, stub_slow):
    q, _ = _run(tmp_path, {"DLS-TST-001": good_doc(op=">=", value=20)}, rig)
    o = q.outcomes[0]
    assert o.verdict == "fail"
    # nominal (QFT: all minimum) coincides with vertex Kq-/wn-/z-: 8 distinct samples, 4 with K_qi low
    assert o.samples_evaluated == 8 and o.samples_failed == 4
    assert o.worst_case.value == pytest.approx(10 * KQ_LO, rel=1e-12)
    assert o.worst_case.margin == pytest.approx(10 * KQ_LO - 20, rel=1e-12)
    assert o.worst_case.sample["flow_gain_in3_s_mA"] == pytest.approx(KQ_LO)
    assert o.worst_case.frequency_rad_s == pytest.approx(50.0)   # fake: 100 x zeta of the worst (zeta 0.5)
    assert o.worst_case.source in ("nominal", "vertices")
    for part in ("DLS-TST-001", "18.31", ">= 20 Hz", "flow_gain"):
        assert part in o.message
    assert q.exit_code == 1 and q.overall == "not qualified"


def test_pass_worst_case_is_max_for_lt(tmp_path, rig, fake_checks, stub_slow):
    q, _ = _run(tmp_path, {"DLS-TST-001": good_doc(op="<", value=25)}, rig)
    o = q.outcomes[0]
    assert o.verdict == "pass" and o.samples_failed == 0
    assert o.worst_case.value == pytest.approx(10 * KQ_HI) and o.worst_case.margin == pytest.approx(25 - 10 * KQ_HI)
    assert q.exit_code == 0 and q.overall == "qualified"


def test_strict_operator_fails_at_the_limit(tmp_path, rig, fake_checks, stub_slow):
    q, _ = _run(tmp_path, {"DLS-TST-001": good_doc(op=">", value=10 * KQ_LO)}, rig)
    assert q.outcomes[0].verdict == "fail" and q.outcomes[0].worst_case.margin == pytest.approx(0, abs=1e-12)
    q, _ = _run(tmp_path / "b", {"DLS-TST-001": good_doc(op=">=", value=10 * KQ_LO)}, rig)
    assert q.outcomes[0].verdict == "pass"


def test_invalid_sample_fails_whatever_its_value(tmp_path, rig, fake_checks, stub_slow):
    # criterion >= 0 holds for every finite value; zeta 0.5 samples are invalid and must fail
    q, _ = _run(tmp_path, {"DLS-TST-001": good_doc(check="t_invalid", op=">=", value=0)}, rig)
    o = q.outcomes[0]
    assert o.verdict == "fail" and o.samples_failed == 4      # the four zeta = 0.5 vertices
    assert o.worst_case.value is None and o.worst_case.margin is None
    assert o.worst_case.sample["damping"] == pytest.approx(0.5)
    assert "undefined below zeta 0.6" in o.worst_case.note and "undefined below zeta 0.6" in o.message
    json.dumps(q.to_json(per_sample=True), allow_nan=False)     # NaN values became null


def test_raising_check_is_an_error_and_the_run_continues(tmp_path, rig, fake_checks, stub_slow):
    q, _ = _run(tmp_path, {"DLS-TST-001": good_doc(check="t_boom", unit="dB"),
                           "DLS-TST-002": good_doc("DLS-TST-002", op="<", value=25)}, rig)
    o = _by_id(q)
    assert o["DLS-TST-001"].verdict == "error" and "fake check exploded" in o["DLS-TST-001"].error
    assert "DLS-TST-001" in o["DLS-TST-001"].message
    assert o["DLS-TST-002"].verdict == "pass"
    assert q.exit_code == 1


@pytest.mark.parametrize("children,expected", [
    (("pass", "pass"), "pass"), (("pass", "fail"), "fail"), (("fail", "error"), "error")])
def test_decomposition_is_worst_of_children(tmp_path, rig, fake_checks, stub_slow, children, expected):
    doc = {"pass": dict(op="<", value=25), "fail": dict(op=">=", value=20), "error": dict(check="t_boom", unit="dB")}
    docs = {"DLS-SYS-001": SYS}
    for k, v in enumerate(children):
        docs[f"DLS-TST-00{k + 1}"] = good_doc(f"DLS-TST-00{k + 1}", derived="[DLS-SYS-001]", **doc[v])
    q, _ = _run(tmp_path, docs, rig)
    sys_o = _by_id(q)["DLS-SYS-001"]
    assert sys_o.verdict == expected and sys_o.check == "decomposition"
    assert q.outcomes[0].requirement_id == "DLS-SYS-001"       # parents first


def test_nested_decomposition(tmp_path, rig, fake_checks, stub_slow):
    mid = SYS.replace("DLS-SYS-001", "DLS-SUB-001") + "derived_from: [DLS-SYS-001]\n"
    q, _ = _run(tmp_path, {"DLS-SYS-001": SYS, "DLS-SUB-001": mid,
                           "DLS-TST-001": good_doc(derived="[DLS-SUB-001]", op=">=", value=20)}, rig)
    assert _by_id(q)["DLS-SUB-001"].verdict == "fail" and _by_id(q)["DLS-SYS-001"].verdict == "fail"


def test_worst_case_search_keeps_the_worse_point(tmp_path, rig, fake_checks, stub_slow, monkeypatch):
    # random samples only, so the corner K_qi = low is not sampled; the search returns it
    def search(spec, rig_, *, target, options, sense, starts):
        search.seen = dict(sense=sense, starts=np.array(starts), target=target)
        return type("R", (), {"sample": rig_.box.low_array, "evaluations": 12})()

    monkeypatch.setattr(stub_slow.worst_case, "search", search)
    scope = "{nominal: false, vertices: false, random: 6, seed: 3, worst_case_search: true}"
    q, _ = _run(tmp_path, {"DLS-TST-001": good_doc(op=">=", value=18, scope=scope)}, rig)
    o = q.outcomes[0]
    assert search.seen["sense"] == "min" and search.seen["target"] == "closed_loop"
    starts = search.seen["starts"][:, 0]
    assert len(starts) == 3 and np.all(np.diff(starts) >= 0)   # the 3 worst (smallest K_qi) first
    assert o.worst_case.source == "search" and o.worst_case.value == pytest.approx(10 * KQ_LO)
    assert o.verdict == "pass" and o.samples_evaluated == 6 + 12


def test_worst_case_search_does_not_replace_a_worse_sample(tmp_path, rig, fake_checks, stub_slow, monkeypatch):
    monkeypatch.setattr(stub_slow.worst_case, "search",
                        lambda spec, r, **k: type("R", (), {"sample": r.box.high_array, "evaluations": 1})())
    scope = "{vertices: true, worst_case_search: true}"
    q, _ = _run(tmp_path, {"DLS-TST-001": good_doc(op=">=", value=20, scope=scope)}, rig)
    o = q.outcomes[0]
    assert o.worst_case.source != "search" and o.worst_case.value == pytest.approx(10 * KQ_LO)


def test_samples_and_seed_override_random_analysis_scopes(tmp_path, rig, fake_checks, stub_slow):
    from dlsq.verification.sampling import scope_samples

    docs = {"DLS-TST-001": good_doc(op=">=", value=0, scope="{nominal: true, vertices: true, random: 5, seed: 1}"),
            "DLS-TST-002": good_doc("DLS-TST-002", op=">=", value=0)}      # random: 0 in the document
    q, _ = _run(tmp_path, docs, rig, samples=7, seed=3)
    o = _by_id(q)["DLS-TST-001"]
    assert o.scope["random"] == 7 and o.scope["seed"] == 3
    expected = scope_samples(rig, dict(o.scope))
    assert o.samples_evaluated == len(expected) == 8 + 7
    np.testing.assert_array_equal(np.array(o.per_sample["samples"]), expected.samples)
    # a scope that draws no random samples stays as its requirement says
    assert _by_id(q)["DLS-TST-002"].scope["random"] == 0
    assert _by_id(q)["DLS-TST-002"].samples_evaluated == 8
    assert q.configuration["samples"] == 7 and q.configuration["seed"] == 3


def test_waiver_turns_fail_into_waived_never_pass(tmp_path, rig, fake_checks, stub_slow):
    from dlsq.verification.requirements.waivers import Waiver

    docs = {"DLS-SYS-001": SYS, "DLS-TST-001": good_doc(derived="[DLS-SYS-001]", op=">=", value=20),
            "DLS-TST-002": good_doc("DLS-TST-002", derived="[DLS-SYS-001]", op="<", value=25)}
    w = Waiver("DLS-TST-001", "accepted deviation", "because", "someone", dt.date(2020, 1, 1), dt.date(2030, 1, 1))
    q, _ = _run(tmp_path, docs, rig, waivers=(w,), today=dt.date(2026, 1, 1))
    o = _by_id(q)
    assert o["DLS-TST-001"].verdict == "waived" and o["DLS-TST-001"].waiver["status"] == "applied"
    assert o["DLS-TST-001"].worst_case.value == pytest.approx(10 * KQ_LO)     # measured value kept
    assert o["DLS-SYS-001"].verdict == "waived"
    assert q.exit_code == 0 and q.overall == "qualified with deviations"
    q2, _ = _run(tmp_path / "b", docs, rig, waivers=(w,), today=dt.date(2031, 1, 1))   # expired
    assert _by_id(q2)["DLS-TST-001"].verdict == "fail" and q2.exit_code == 1


def test_progress_callback(tmp_path, rig, fake_checks, stub_slow):
    calls = []
    _run(tmp_path, {"DLS-SYS-001": SYS, "DLS-TST-001": good_doc(derived="[DLS-SYS-001]")}, rig,
         progress=lambda i, n, rid: calls.append((i, n, rid)))
    assert calls == [(1, 2, "DLS-SYS-001"), (2, 2, "DLS-TST-001")]


def test_record_inputs_software_configuration(tmp_path, rig, fake_checks, stub_slow):
    q, reqs = _run(tmp_path, {"DLS-TST-001": good_doc()}, rig, command_line=["dlsq", "qualify"],
                   extra_inputs={str(tmp_path / "DLS-TST-001.yaml"): "x"})
    path = tmp_path / "DLS-TST-001.yaml"
    # the requirement file was read by the loader: its hash is that of its bytes, not the caller's "x"
    assert q.inputs[str(path.resolve())] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert q.inputs["models/rigs/nam-hong-2002.yaml"] == hashlib.sha256(open(rig.file, "rb").read()).hexdigest()
    assert set(q.software) >= {"python", "numpy", "scipy", "control", "pydantic", "yaml", "jinja2", "mpmath", "flint",
                               "dlsq"}
    c = q.configuration
    assert c["command_line"] == ["dlsq", "qualify"] and c["started_at"].endswith("Z")
    assert "git_commit" in c and "git_dirty" in c
    assert q.evidence == {"stub": True} and q.consistency == []


def test_to_json_contract(tmp_path, rig, fake_checks, stub_slow):
    q, _ = _run(tmp_path, {"DLS-TST-001": good_doc(op=">=", value=20)}, rig)
    d = json.loads(json.dumps(q.to_json(outputs={"report.html": "ab"}), allow_nan=False))
    assert set(d) >= {"rig", "inputs", "software", "requirements", "vertices", "configuration", "consistency",
                      "evidence", "outputs"}
    r = d["requirements"][0]
    assert {k: r[k] for k in ("id", "title", "verdict", "check")} == {
        "id": "DLS-TST-001", "title": "A test requirement", "verdict": "fail", "check": "t_metric"}
    assert r["criterion"] == {"op": ">=", "value": 20.0, "unit": "Hz"}
    assert set(r["worst_case"]) >= {"value", "margin", "sample", "frequency_rad_s"}
    assert r["samples_evaluated"] == 8 and d["outputs"] == {"report.html": "ab"}
    assert len(d["vertices"]) == 8 and d["rig"]["name"] == "nam-hong-2002"


def test_vertex_coefficients_reproduce_the_frequency_response(rig):
    """L and T recomputed by python-control from the recorded coefficients equal the rig's
    factor-wise frequency response (independent evaluation paths; rtol 1e-6)."""
    import control

    recs = vertex_records(rig)
    assert [r["label"] for r in recs] == rig.box.vertex_labels()
    w = np.logspace(0, 4, 60)
    fr = rig.frequency_response(rig.box.vertices(), w)
    for i, r in enumerate(recs):
        assert r["parameters_internal"]["natural_frequency"] == pytest.approx(rig.box.vertices()[i, 1])
        for key, ref in (("open_loop", fr.open_loop[i]), ("closed_loop", fr.closed_loop[i])):
            sys_ = control.tf(r[key]["num"], r[key]["den"])
            np.testing.assert_allclose(sys_(1j * w), ref, rtol=1e-6)


def test_junit_xml_failures_errors_and_waivers(tmp_path, rig, fake_checks, stub_slow):
    import xml.etree.ElementTree as ET

    from dlsq.verification.record.junit import junit_xml
    from dlsq.verification.requirements.waivers import Waiver

    docs = {"DLS-TST-001": good_doc(op=">=", value=20),
            "DLS-TST-002": good_doc("DLS-TST-002", check="t_boom", unit="dB"),
            "DLS-TST-003": good_doc("DLS-TST-003", op=">=", value=20),
            "DLS-TST-004": good_doc("DLS-TST-004", op="<", value=25)}
    w = Waiver("DLS-TST-003", "accepted", "because", "someone", dt.date(2020, 1, 1), dt.date(2030, 1, 1))
    q, _ = _run(tmp_path, docs, rig, waivers=(w,), today=dt.date(2026, 1, 1))
    root = ET.fromstring(junit_xml(q).split("\n", 1)[1])
    suite = root.find("testsuite")
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("4", "1", "1")
    cases = {c.get("name").split()[0]: c for c in suite.iter("testcase")}
    props = {p.get("name"): p.get("value") for p in cases["DLS-TST-001"].find("properties")}
    assert props["id"] == "DLS-TST-001" and props["verdict"] == "fail" and props["unit"] == "Hz"
    assert float(props["value"]) == pytest.approx(10 * KQ_LO, rel=1e-5) and float(props["limit"]) == 20
    assert "DLS-TST-001 FAIL" in cases["DLS-TST-001"].find("failure").get("message")
    assert "fake check exploded" in cases["DLS-TST-002"].find("error").text
    assert cases["DLS-TST-003"].find("failure") is None and "waived" in cases["DLS-TST-003"].find("system-out").text
    assert cases["DLS-TST-004"].find("failure") is None and cases["DLS-TST-004"].find("error") is None

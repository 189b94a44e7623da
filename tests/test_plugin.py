"""pytest plugin: requirement documents as test items (run in-process with ``pytester``).

The inner pytest runs in this process, so the fake checks and stubs of ``fakes`` and ``conftest``
are visible to it; the expected verdicts follow from t_metric = 10 x flow gain (Eq. 7 box).
"""
from __future__ import annotations

import re

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from fakes import good_doc, write_req

pytest_plugins = ["pytester"]

SYS = "id: DLS-SYS-001\ntitle: System\ntext: T\nsource: s\nverification: {method: decomposition}\n"


_WARM = []


@pytest.fixture(autouse=True)
def _warm_imports(tmp_path_factory, fake_checks, stub_slow):
    """Run the engine once in this process before any inner pytest: pytester drops the modules an
    inner run imported, and C extensions (pydantic_core, numpy.fft) cannot be imported twice."""
    if not _WARM:
        from dlsq.models import load_rig
        from dlsq.verification.engine import qualify
        from dlsq.verification.requirements import load_requirements

        folder = tmp_path_factory.mktemp("warm")
        write_req(folder, "DLS-TST-001.yaml", good_doc())
        qualify(load_rig(), load_requirements(folder))
        _WARM.append(True)


@pytest.fixture
def req_folder(pytester):
    folder = pytester.path / "requirements"
    write_req(folder, "DLS-SYS-001.yaml", SYS)
    write_req(folder, "DLS-TST-001.yaml", good_doc("DLS-TST-001", derived="[DLS-SYS-001]", op="<", value=25))
    write_req(folder, "DLS-TST-002.yaml", good_doc("DLS-TST-002", derived="[DLS-SYS-001]", op=">=", value=20))
    return folder


@pytest.mark.slow
def test_qualify_collects_one_item_per_requirement(pytester, req_folder, fake_checks, stub_slow):
    res = pytester.runpytest("--qualify", f"--qualify-requirements={req_folder}", "--qualify-samples=3",
                             "--junitxml=junit.xml", "-p", "no:cacheprovider")
    res.assert_outcomes(passed=1, failed=2)           # DLS-TST-002 fails, so does its parent DLS-SYS-001
    text = res.stdout.str()
    # the failing item's report is the domain message: ID, worst value, limit, worst sample
    assert "DLS-TST-002 FAIL: t_metric worst 18.31 Hz" in text and "limit >= 20 Hz" in text
    assert "flow_gain" in text and "requirement: The thing shall do it." in text
    assert "verification/engine.py" not in text and "Traceback" not in text
    cases = {c.get("name"): c for c in ET.parse(pytester.path / "junit.xml").getroot().iter("testcase")}
    assert set(cases) == {"DLS-SYS-001", "DLS-TST-001", "DLS-TST-002"}
    props = {p.get("name"): p.get("value") for p in cases["DLS-TST-002"].iter("property")}
    assert props["id"] == "DLS-TST-002" and props["verdict"] == "fail"
    assert float(props["value"]) == pytest.approx(18.308) and float(props["limit"]) == 20 and props["unit"] == "Hz"
    assert cases["DLS-TST-002"].find("failure") is not None and cases["DLS-TST-001"].find("failure") is None


def test_plain_pytest_does_not_collect_requirements(pytester, req_folder, fake_checks, stub_slow):
    res = pytester.runpytest("-p", "no:cacheprovider")
    assert res.ret == pytest.ExitCode.NO_TESTS_COLLECTED


@pytest.mark.slow
def test_explicit_requirements_path_collects(pytester, req_folder, fake_checks, stub_slow, monkeypatch):
    import dlsq.verification.engine as engine

    seen = []
    real = engine.evaluate_requirement
    monkeypatch.setattr(engine, "evaluate_requirement",
                        lambda rig, req, **k: seen.append(req.id) or real(rig, req, **k))
    res = pytester.runpytest(str(req_folder / "DLS-TST-001.yaml"), "-p", "no:cacheprovider", "-v")
    res.assert_outcomes(passed=1)
    assert "DLS-TST-001" in res.stdout.str()
    assert seen == ["DLS-TST-001"]             # only what was collected is evaluated
    seen.clear()
    res = pytester.runpytest(str(req_folder / "DLS-SYS-001.yaml"), "-p", "no:cacheprovider")
    res.assert_outcomes(failed=1)              # a decomposition pulls in its children
    assert seen == ["DLS-TST-001", "DLS-TST-002"]


def test_bad_requirement_is_a_collection_error_with_file_line(pytester, req_folder, fake_checks, stub_slow):
    p = write_req(req_folder, "DLS-TST-002.yaml", good_doc("DLS-TST-002", op="=>"))
    res = pytester.runpytest("--qualify", f"--qualify-requirements={req_folder}", "-p", "no:cacheprovider")
    # a collection error stops the session before any test runs (pytest's "Interrupted: 1 error")
    assert res.ret == pytest.ExitCode.INTERRUPTED
    text = res.stdout.str()
    assert f"{p}:10: verification.criterion.op" in text and "Traceback" not in text


@pytest.mark.slow
def test_each_requirement_evaluated_once_per_session(pytester, req_folder, fake_checks, stub_slow, monkeypatch):
    import dlsq.verification.engine as engine

    calls = []
    real = engine.evaluate_requirement
    monkeypatch.setattr(engine, "evaluate_requirement",
                        lambda rig, req, **k: calls.append(req.id) or real(rig, req, **k))
    pytester.runpytest("--qualify", f"--qualify-requirements={req_folder}", "-p", "no:cacheprovider")
    assert sorted(calls) == ["DLS-TST-001", "DLS-TST-002"]


@pytest.mark.slow
def test_one_broken_file_fails_alone(pytester, req_folder, fake_checks, stub_slow):
    """A broken document is its own collection error; its siblings are still collected and run."""
    p = write_req(req_folder, "DLS-TST-003.yaml", good_doc("DLS-TST-003", derived="[DLS-SYS-001]", op="=>"))
    res = pytester.runpytest("--qualify", f"--qualify-requirements={req_folder}", "-p", "no:cacheprovider",
                             "--continue-on-collection-errors")
    res.assert_outcomes(passed=1, failed=2, errors=1)
    text = res.stdout.str()
    assert re.search(rf"ERROR collecting \S*{re.escape(p.name)}", text), text
    assert f"{p}:10: verification.criterion.op" in text


@pytest.mark.slow
def test_junit_properties_and_real_times(pytester, req_folder, fake_checks, stub_slow, monkeypatch):
    import time as _time

    import dlsq.verification.engine as engine

    real = engine.evaluate_requirement

    def slow(rig, req, **k):
        _time.sleep(0.2)
        return real(rig, req, **k)

    monkeypatch.setattr(engine, "evaluate_requirement", slow)
    pytester.runpytest("--qualify", f"--qualify-requirements={req_folder}", "--junitxml=junit.xml",
                       "-p", "no:cacheprovider")
    cases = {c.get("name"): c for c in ET.parse(pytester.path / "junit.xml").getroot().iter("testcase")}
    for rid in ("DLS-TST-001", "DLS-TST-002"):
        assert float(cases[rid].get("time")) >= 0.2, rid            # each item timed its own evaluation
        props = {q.get("name"): q.get("value") for q in cases[rid].iter("property")}
        assert {"id", "value", "limit", "unit", "margin", "worst_sample"} <= set(props)
        assert "flow_gain_in3_s_mA=" in props["worst_sample"]
    assert float(cases["DLS-SYS-001"].get("time")) < 0.2            # combines its children's outcomes
    props = {q.get("name"): q.get("value") for q in cases["DLS-TST-002"].iter("property")}
    assert float(props["margin"]) == pytest.approx(18.308 - 20)


@pytest.mark.slow
def test_a_given_folder_is_what_is_collected_and_qualified(pytester, req_folder, fake_checks, stub_slow):
    """Issue 19, item 4: a folder of any name holding requirement documents (also in a subfolder) is
    collected and qualified; with --qualify it is that folder, not ./requirements."""
    other = pytester.path / "reqs-rig-b"
    write_req(other, "DLS-TST-011.yaml", good_doc("DLS-TST-011", op="<", value=25))
    write_req(other / "more", "DLS-TST-012.yaml", good_doc("DLS-TST-012", op="<", value=25))
    for extra in ([], ["--qualify"]):
        res = pytester.runpytest(str(other), *extra, "--junitxml=junit.xml", "-p", "no:cacheprovider")
        res.assert_outcomes(passed=2)
        cases = {c.get("name") for c in ET.parse(pytester.path / "junit.xml").getroot().iter("testcase")}
        assert cases == {"DLS-TST-011", "DLS-TST-012"}, (extra, cases)
        root = ET.parse(pytester.path / "junit.xml").getroot()
        props = {p.get("name"): p.get("value") for p in root.iter("property")}
        assert props["requirement_set"] == str(other.resolve())


def test_the_rig_that_declares_the_folder_is_qualified(pytester, fake_checks, stub_slow):
    """A rig file beside the folder whose ``requirements:`` names it is the rig used (no --qualify-rig)."""
    from dlsq.models.rig import RIGS_DIR

    other = pytester.path / "reqs-rig-b"
    write_req(other, "DLS-TST-021.yaml", good_doc("DLS-TST-021", op="<", value=25))
    text = (RIGS_DIR / "nam-hong-2002.yaml").read_text().replace("requirements: shipped", "requirements: reqs-rig-b")
    (pytester.path / "rig-b.yaml").write_text(text.replace("rig: nam-hong-2002", "rig: rig-b"))
    res = pytester.runpytest(str(other), "--junitxml=junit.xml", "-p", "no:cacheprovider")
    res.assert_outcomes(passed=1)
    props = {p.get("name"): p.get("value") for p in ET.parse(pytester.path / "junit.xml").getroot().iter("property")}
    assert Path(props["rig"]).name == "rig-b.yaml"
    res = pytester.runpytest(str(other), "--qualify-rig", "nam-hong-2002", "--junitxml=junit.xml",
                             "-p", "no:cacheprovider")
    props = {p.get("name"): p.get("value") for p in ET.parse(pytester.path / "junit.xml").getroot().iter("property")}
    assert Path(props["rig"]).name == "nam-hong-2002.yaml"

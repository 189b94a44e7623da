"""``dlsq sweep``: grid validation, executors, outputs, and the same verdicts as ``dlsq qualify --set``.

The equivalence test runs the real checks (worker processes do not see monkeypatched fakes) on a
small subset of the shipped requirements (stability, gain margin and their parent) with a few random
samples, so it stays fast; the expected verdicts are not written down here but taken from
``dlsq qualify --set`` for the same value, run in-process.
"""
from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path

import pytest

from dlsq.verification import consistency, evidence
from dlsq.cli import main
from dlsq.verification.sweep import VariantSpec, build_variants, parse_grid, run_variant
from dlsq.verification.sweep.executor import Executor, parse_executor, run_guarded, run_variants
from dlsq.verification.sweep.output import sweep_csv, sweep_document
from dlsq.reports.sweep_html import render_sweep_html
from dlsq.models.errors import InputError
from dlsq.models.rig import rig_path

ROOT = Path(__file__).resolve().parent.parent
SUBSET = ("DLS-SYS-001", "DLS-STB-001", "DLS-FRQ-003")
STIFFNESS = ("50000", "400000")     # gain margin passes at the soft rod and fails at the stiff one
SAMPLES, SEED = "12", "3"


@pytest.fixture(scope="module")
def subset(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("reqs")
    for rid in SUBSET:
        shutil.copy(ROOT / "requirements" / f"{rid}.yaml", d / f"{rid}.yaml")
    return d


@pytest.fixture
def no_evidence(monkeypatch):
    """The report's plot data and consistency findings decide no verdict (the sweep skips them too)."""
    monkeypatch.setattr(evidence, "collect", lambda rig, requirements, outcomes, **kw: {"stub": True})
    monkeypatch.setattr(consistency, "analyse", lambda rig, requirements: [])


def _qualify_results(tmp: Path, reqs: Path, value: str) -> dict:
    out = tmp / f"q-{value}"
    code = main(["qualify", "--requirements", str(reqs), "--samples", SAMPLES, "--seed", SEED,
                 "--set", f"load_actuator.rod_stiffness={value}", "--out", str(out)])
    res = json.loads((out / "results.json").read_text())
    assert code == res["exit_code"]
    return {r["id"]: r for r in res["requirements"]}, res.get("configuration_id")


@pytest.fixture(scope="module")
def dask_sweep(tmp_path_factory, subset):
    pytest.importorskip("dask.distributed")
    out = tmp_path_factory.mktemp("sweep") / "out"
    code = main(["sweep", "--requirements", str(subset), "--samples", SAMPLES, "--seed", SEED,
                 "--grid", f"load_actuator.rod_stiffness={','.join(STIFFNESS)}", "--executor", "dask",
                 "--workers", "2", "--out", str(out)])
    return code, out, json.loads((out / "sweep.json").read_text())


@pytest.mark.slow
def test_dask_sweep_gives_the_verdicts_of_qualify_set(dask_sweep, subset, tmp_path, no_evidence):
    code, out, doc = dask_sweep
    assert sorted(p.name for p in out.iterdir()) == ["sweep.csv", "sweep.html", "sweep.json"]
    assert doc["executor"]["kind"] == "dask" and "LocalCluster" in doc["executor"]["cluster"]
    assert [v["set"] for v in doc["variants"]] == [{"load_actuator.rod_stiffness": int(s)} for s in STIFFNESS]
    verdicts = set()
    ref_id = {}
    for v, value in zip(doc["variants"], STIFFNESS):
        ref, ref_id[value] = _qualify_results(tmp_path, subset, value)
        assert v["error"] is None
        assert set(v["requirements"]) == set(ref) == set(SUBSET)
        for rid, r in v["requirements"].items():
            wc = ref[rid]["worst_case"]
            assert r["verdict"] == ref[rid]["verdict"], (value, rid)
            assert r["worst_value"] == (None if wc is None else wc["value"])
            assert r["margin"] == (None if wc is None else wc["margin"])
            verdicts.add(r["verdict"])
        assert len(v["configuration_id"]) == 64
        if ref_id[value]:                          # the record's own ID, as `dlsq qualify --set` reports it
            assert v["configuration_id"] == ref_id[value]
    assert {"pass", "fail"} <= verdicts            # the grid really changes a verdict
    assert doc["variants"][0]["configuration_id"] != doc["variants"][1]["configuration_id"]
    assert code == doc["exit_code"] == (0 if all(v["exit_code"] == 0 for v in doc["variants"]) else 1)


def test_sweep_csv_and_html_follow_the_json(dask_sweep):
    _, out, doc = dask_sweep
    rows = list(csv.DictReader(io.StringIO((out / "sweep.csv").read_text())))
    assert len(rows) == sum(len(v["requirements"]) for v in doc["variants"])
    for row in rows:
        v = doc["variants"][int(row["variant"])]
        r = v["requirements"][row["requirement"]]
        assert row["verdict"] == r["verdict"]
        assert row["load_actuator.rod_stiffness"] == v["set_text"]["load_actuator.rod_stiffness"]
        assert (float(row["margin"]) if row["margin"] else None) == r["margin"]
    page = (out / "sweep.html").read_text()
    assert "<svg" in page and "http" not in page and "<script" not in page
    for rid in SUBSET:
        assert rid in page


@pytest.mark.slow
def test_local_executor_records_a_failing_variant_and_goes_on(subset, tmp_path):
    good = build_variants(parse_grid(["load_actuator.rod_stiffness=50000"]), rig=str(rig_path("nam-hong-2002")),
                          requirements=str(subset), samples=4, seed=1)[0]
    broken = VariantSpec(index=1, sets=(("load_actuator.rod_stiffness", "1e5"),), rig=str(tmp_path / "gone.yaml"),
                         requirements=str(subset), samples=4, seed=1)
    seen = []
    res = run_variants([good, broken], parse_executor("local", 2), lambda r, i, n: seen.append((i, n)))
    assert [r["index"] for r in res] == [0, 1] and sorted(seen) == [(1, 2), (2, 2)]
    assert res[0]["error"] is None and set(res[0]["requirements"]) == set(SUBSET)
    assert res[1]["overall"] == "error" and "rig file not found" in res[1]["error"]
    assert res[1]["requirements"] == {}
    direct = run_variant(good)          # the worker function, in-process: same summary
    assert {k: r["verdict"] for k, r in direct["requirements"].items()} == \
        {k: r["verdict"] for k, r in res[0]["requirements"].items()}
    assert run_guarded(broken)["error"].startswith("InputError")


@pytest.mark.parametrize("grid, needle", [
    (["load_actuator.rod_stiffness"], "must look like KEY=v1,v2"),
    (["load_actuator.rod_stiffness=1,,2"], "empty value"),
    (["load_actuator.rod_stiffness=1,1"], "repeated"),
    (["load_actuator.rod_stiffness=1", "load_actuator.rod_stiffness=2"], "two --grid"),
    (["load_actuator.no_such=1,2"], "key load_actuator.no_such: unknown override path"),
    (["load_actuator.rod_stiffness=1e5,stiff"], "value 'stiff' of load_actuator.rod_stiffness: must be a number"),
    (["load_actuator.rod_stiffness=-4"], "must not be negative"),
])
def test_bad_grid_exit_2_names_the_grid_nothing_written(grid, needle, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["sweep", "--out", str(out)]
    for g in grid:
        argv += ["--grid", g]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "--grid" in err and "Traceback" not in err
    assert not out.exists()


def test_grid_key_also_set_and_bad_executor_exit_2(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", "--grid", "load_actuator.rod_stiffness=1e5,2e5", "--set", "load_actuator.rod_stiffness=3e5",
                 "--executor", "spark", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "also fixed by --set" in err and "unknown executor" in err
    assert not out.exists()
    with pytest.raises(InputError, match="dask://HOST:PORT"):
        parse_executor("dask://nohost", None)
    assert parse_executor("dask://127.0.0.1:8786", 3).address == "tcp://127.0.0.1:8786"


def test_out_folder_with_other_files_refused_before_computing(tmp_path, capsys, subset):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["sweep", "--requirements", str(subset), "--grid", "load_actuator.rod_stiffness=1e5",
                 "--out", str(out)]) == 2
    assert "holds other files" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine"


def test_two_axis_page_has_a_pass_fail_map_and_margin_plots():
    axes = parse_grid(["load_actuator.rod_stiffness=1e5,2e5", "load_actuator.piston_area=1,2"])
    variants = []
    for i, spec in enumerate(build_variants(axes, rig="r.yaml", requirements="reqs")):
        bad = i == 3
        variants.append({"index": i, "set": dict(spec.sets), "set_text": dict(spec.sets),
                         "configuration_id": f"{i:064x}", "overall": "not qualified" if bad else "qualified",
                         "exit_code": int(bad), "counts": {},
                         "duration_s": 1.0, "error": None,
                         "requirements": {"DLS-X-001": {"verdict": "fail" if bad else "pass", "worst_value": 1.0,
                                                        "margin": -1.0 if bad else 2.0 - i, "unit": "dB",
                                                        "criterion": {"op": ">=", "value": 1, "unit": "dB"},
                                                        "error": None}}})
    doc = sweep_document(variants=variants, axes=axes, executor=Executor("local", None, 2).describe(), rig="r.yaml",
                         requirements="reqs", software={"dlsq": "x"}, started_at="a", finished_at="b", duration_s=1.0)
    assert doc["exit_code"] == 1 and doc["executor"]["kind"] == "local"
    page = render_sweep_html(doc)
    assert "Pass/fail map" in page and page.count("<svg") == 2       # one margin figure per axis
    assert "load_actuator.rod_stiffness \\ load_actuator.piston_area" in page
    text = sweep_csv(doc)
    assert text.splitlines()[0].startswith("variant,load_actuator.rod_stiffness,load_actuator.piston_area,")
    assert len(text.splitlines()) == 1 + 4


def test_a_variants_progress_line_speaks_the_tally_qualify_prints(subset, capsys, no_evidence):
    from dlsq.sweep_cli import _progress
    from dlsq.verification.record.summary import tally_text

    (spec,) = build_variants(parse_grid(["load_actuator.rod_stiffness=50000"]), rig=rig_path("nam-hong-2002"),
                             requirements=subset, samples=int(SAMPLES), seed=int(SEED))
    res = run_variant(spec)
    assert res["tally"]["text"] == tally_text(res["tally"])
    assert "decompositions: 1 " in res["tally"]["text"]        # DLS-SYS-001 counted apart, as by qualify
    _progress(res, 1, 1)
    assert f"({res['tally']['text']})" in capsys.readouterr().err

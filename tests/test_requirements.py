"""Requirement loader and schema: every bad input is an InputError naming file, line, field, value."""
from __future__ import annotations

import json
import string
import tempfile
from pathlib import Path

import pydantic
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dlsq.models.errors import InputError
from fakes import PINNED_REQUIREMENTS, good_doc, write_req
from dlsq.verification.requirements import (REQUIREMENTS_DIR, Requirement, RequirementSet, json_schema,
                                       load_requirements, schema_text)

ROOT = Path(__file__).resolve().parent.parent


def _issues(folder_or_files):
    with pytest.raises(InputError) as ei:
        load_requirements(folder_or_files)
    return ei.value.issues


def _one(issues, field_part):
    hits = [i for i in issues if field_part in i.field]
    assert hits, f"no issue on a field containing {field_part!r}: {[i.format() for i in issues]}"
    return hits[0]


def test_valid_document_loads_with_option_defaults(tmp_path, fake_checks):
    write_req(tmp_path, "DLS-TST-001.yaml", good_doc(extra="  options: {drop_db: 6}\n"))
    rs = load_requirements(tmp_path)
    assert isinstance(rs, RequirementSet) and rs.ids == ("DLS-TST-001",)
    r = rs.by_id["DLS-TST-001"]
    # int 6 for a float option becomes 6.0; undeclared options get the check's defaults
    assert r.verification.options == {"drop_db": 6.0, "mode": "a", "points": 10, "flag": False}
    assert r.verification.criterion.value == 20.0 and r.verification.criterion.sense == "min"
    import hashlib

    path = str(tmp_path / "DLS-TST-001.yaml")
    assert rs.files[path] == hashlib.sha256(Path(path).read_bytes()).hexdigest()
    with pytest.raises(pydantic.ValidationError):       # frozen
        r.title = "x"


def test_order_children_links_and_decomposition(tmp_path, fake_checks):
    write_req(tmp_path, "DLS-SYS-001.yaml", "id: DLS-SYS-001\ntitle: S\ntext: T\nsource: s\n"
              "verification: {method: decomposition}\n")
    write_req(tmp_path, "DLS-TST-002.yaml", good_doc("DLS-TST-002", derived="[DLS-SYS-001, DLS-TST-001]"))
    write_req(tmp_path, "DLS-TST-001.yaml", good_doc("DLS-TST-001", derived="[DLS-SYS-001]"))
    write_req(tmp_path, "DLS-AAA-001.yaml", good_doc("DLS-AAA-001", derived="[DLS-SYS-001]"))
    rs = load_requirements(tmp_path)
    # parents before children; ties by ID
    assert rs.ids == ("DLS-SYS-001", "DLS-AAA-001", "DLS-TST-001", "DLS-TST-002")
    assert [r.id for r in rs.children("DLS-SYS-001")] == ["DLS-AAA-001", "DLS-TST-001", "DLS-TST-002"]
    assert [r.id for r in rs.children("DLS-TST-001")] == ["DLS-TST-002"]


# (name, text of DLS-TST-001.yaml, field that must be named, line that must be named)
BAD = [
    ("malformed yaml", "id: DLS-TST-001\ntitle: [unclosed\ntext: x\n", "<yaml>", None),
    ("misspelled key", good_doc().replace("title:", "titel:"), "titel", 2),
    ("missing field", good_doc().replace("source: test\n", ""), "source", None),
    ("wrong type", good_doc(value='"20"'), "verification.criterion.value", 10),
    ("unknown operator", good_doc(op="=>"), "verification.criterion.op", 10),
    ("unknown check", good_doc(check="t_metrc"), "verification.check", 8),
    ("of not a target", good_doc(of="sensitivity"), "verification.of", 9),
    ("unknown unit", good_doc(unit="Hertz"), "verification.criterion.unit", 10),
    ("unit not the check's", good_doc(unit="rad/s"), "verification.criterion.unit", 10),
    ("unknown option", good_doc(extra="  options: {drop_dB: 3}\n"), "verification.options.drop_dB", 12),
    ("option wrong type", good_doc(extra="  options: {points: 2.5}\n"), "verification.options.points", 12),
    ("option not a choice", good_doc(extra="  options: {mode: c}\n"), "verification.options.mode", 12),
    ("option bool", good_doc(extra="  options: {flag: 1}\n"), "verification.options.flag", 12),
    ("unknown derived_from", good_doc(derived="[DLS-NOPE-001]"), "derived_from.0", 5),
    ("misspelled scope key", good_doc(scope="{vertice: true}"), "verification.scope.vertice", 11),
    ("negative random", good_doc(scope="{random: -3}"), "verification.scope.random", 11),
    ("empty scope", good_doc(scope="{nominal: false, vertices: false}"), "verification.scope", 11),
    ("grid of one", good_doc(scope="{grid: 1}"), "verification.scope.grid", 11),
    ("bad id pattern", good_doc(rid="dls tst"), "id", 1),
    ("not a mapping", "- just\n- a list\n", "<root>", 1),
    ("missing criterion", good_doc().replace('  criterion: {op: ">=", value: 20, unit: Hz}\n', ""),
     "verification", 6),
]


@pytest.mark.parametrize("name,text,field,line", BAD, ids=[b[0] for b in BAD])
def test_bad_document_names_file_line_field(tmp_path, fake_checks, name, text, field, line):
    path = write_req(tmp_path, "DLS-TST-001.yaml", text)
    issue = _one(_issues(tmp_path), field)
    assert issue.file == str(path)
    if line is not None:
        assert issue.line == line, issue.format()
    else:
        assert issue.line is not None and issue.line >= 1
    assert str(path) in issue.format() and field in issue.format()


def test_misspelled_key_names_the_allowed_keys(tmp_path, fake_checks):
    write_req(tmp_path, "DLS-TST-001.yaml", good_doc().replace("  of:", "  off:"))
    issue = _one(_issues(tmp_path), "verification.off")
    assert issue.message == "unknown key" and issue.value == "off"
    assert "'of'" in issue.expected and "'criterion'" in issue.expected


def test_id_must_equal_file_name(tmp_path, fake_checks):
    path = write_req(tmp_path, "DLS-TST-002.yaml", good_doc("DLS-TST-001"))
    issue = _one(_issues(tmp_path), "id")
    assert issue.line == 1 and issue.value == "DLS-TST-001" and "DLS-TST-002" in issue.expected
    assert issue.file == str(path)


def test_duplicate_ids(tmp_path, fake_checks):
    write_req(tmp_path, "DLS-TST-001.yaml", good_doc())
    write_req(tmp_path, "DLS-TST-001.yml", good_doc())
    issue = _one(_issues(tmp_path), "id")
    assert "duplicate" in issue.message and issue.line == 1


def test_link_cycle(tmp_path, fake_checks):
    write_req(tmp_path, "DLS-TST-001.yaml", good_doc("DLS-TST-001", derived="[DLS-TST-002]"))
    write_req(tmp_path, "DLS-TST-002.yaml", good_doc("DLS-TST-002", derived="[DLS-TST-001]"))
    issue = _one(_issues(tmp_path), "derived_from")
    assert issue.message == "link cycle" and issue.line == 5
    assert "DLS-TST-001 -> DLS-TST-002 -> DLS-TST-001" == issue.value


def test_self_link_is_a_cycle(tmp_path, fake_checks):
    write_req(tmp_path, "DLS-TST-001.yaml", good_doc(derived="[DLS-TST-001]"))
    assert _one(_issues(tmp_path), "derived_from").message == "link cycle"


def test_empty_folder_and_missing_path(tmp_path):
    issue = _issues(tmp_path)[0]
    assert issue.file == str(tmp_path) and "no requirement files" in issue.message
    issue = _issues(tmp_path / "nope")[0]
    assert "not found" in issue.message


def test_decomposition_rules(tmp_path, fake_checks):
    write_req(tmp_path, "DLS-SYS-001.yaml", "id: DLS-SYS-001\ntitle: S\ntext: T\nsource: s\n"
              "verification:\n  method: decomposition\n  check: t_metric\n")
    issues = _issues(tmp_path)
    assert _one(issues, "verification.check").line == 7          # no check of its own
    assert _one(issues, "verification.method").message == "a decomposition requirement needs children"


def test_all_issues_of_all_files_are_reported_together(tmp_path, fake_checks):
    write_req(tmp_path, "DLS-TST-001.yaml", good_doc(unit="Hertz"))
    write_req(tmp_path, "DLS-TST-002.yaml", good_doc("DLS-TST-002", op="=="))
    files = {i.file for i in _issues(tmp_path)}
    assert files == {str(tmp_path / "DLS-TST-001.yaml"), str(tmp_path / "DLS-TST-002.yaml")}


def test_external_ids_allow_links_to_files_not_loaded(tmp_path, fake_checks):
    p = write_req(tmp_path, "DLS-TST-002.yaml", good_doc("DLS-TST-002", derived="[DLS-TST-001]"))
    assert load_requirements([p], external_ids={"DLS-TST-001"}).ids == ("DLS-TST-002",)


def test_informative_inspection_may_omit_criterion(tmp_path, fake_checks):
    text = good_doc(method="inspection").replace('  criterion: {op: ">=", value: 20, unit: Hz}\n', "")
    write_req(tmp_path, "DLS-TST-001.yaml", text)
    assert load_requirements(tmp_path).by_id["DLS-TST-001"].informative


# ---------------------------------------------------------------------------------------------
# property tests

_LEVELS = {
    (): set(Requirement.model_fields),
    ("verification",): {"method", "check", "of", "criterion", "scope", "options"},
    ("verification", "criterion"): {"op", "value", "unit"},
    ("verification", "scope"): {"nominal", "vertices", "grid", "random", "seed", "worst_case_search"},
}
_VALID = yaml.safe_load(good_doc())


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(level=st.sampled_from(sorted(_LEVELS)),
       key=st.text(alphabet=string.ascii_lowercase + "_", min_size=1, max_size=12))
def test_property_any_unknown_key_is_rejected_and_named(fake_checks, level, key):
    if key in _LEVELS[level]:
        key = key + "x"
    doc = json.loads(json.dumps(_VALID))
    node = doc
    for part in level:
        node = node[part]
    node[key] = 1
    text = yaml.safe_dump(doc, sort_keys=False)
    with tempfile.TemporaryDirectory() as d:
        path = write_req(Path(d), "DLS-TST-001.yaml", text)
        issues = _issues(path)
    field = ".".join((*level, key))
    issue = _one(issues, field)
    assert issue.message == "unknown key" and issue.value == key
    # the line is the key's own line in the dumped text
    lines = text.splitlines()
    assert lines[issue.line - 1].strip().startswith(f"{key}:") or lines[issue.line - 1].strip().startswith(f"'{key}':")


_text = st.text(alphabet=string.ascii_letters + string.digits + " .,-", min_size=1, max_size=40).filter(str.strip)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(title=_text, text=_text, op=st.sampled_from(["<", "<=", ">", ">="]),
       value=st.floats(-1e6, 1e6, allow_nan=False), random=st.integers(0, 5000), seed=st.integers(0, 2**31),
       nominal=st.booleans(), drop_db=st.floats(0.1, 20), mode=st.sampled_from(["a", "b"]))
def test_property_valid_documents_round_trip(fake_checks, title, text, op, value, random, seed, nominal,
                                             drop_db, mode):
    doc = {"id": "DLS-TST-001", "title": title, "text": text, "source": "src", "derived_from": [],
           "verification": {"method": "analysis", "check": "t_metric", "of": "open_loop",
                            "criterion": {"op": op, "value": value, "unit": "Hz"},
                            "scope": {"nominal": nominal, "random": random, "seed": seed},
                            "options": {"drop_db": drop_db, "mode": mode}}}
    with tempfile.TemporaryDirectory() as d:
        write_req(Path(d), "DLS-TST-001.yaml", yaml.safe_dump(doc))
        r = load_requirements(d).by_id["DLS-TST-001"]
    assert (r.title, r.text, r.source) == (title, text, "src")
    c = r.verification.criterion
    assert (c.op, c.value, c.unit) == (op, value, "Hz")
    s = r.verification.scope
    assert (s.nominal, s.random, s.seed, s.vertices) == (nominal, random, seed, True)   # vertices default
    assert r.verification.options == {"drop_db": drop_db, "mode": mode, "points": 10, "flag": False}


@settings(max_examples=50, deadline=None)
@given(value=st.floats(-100, 100, allow_nan=False), limit=st.floats(-100, 100, allow_nan=False),
       op=st.sampled_from(["<", "<=", ">", ">="]))
def test_property_margin_sign_agrees_with_criterion(value, limit, op):
    from dlsq.verification.requirements import Criterion

    c = Criterion(op=op, value=limit, unit="Hz")
    holds = bool(c.holds([value])[0])
    m = c.margin(value)
    # >= 0 passes for the non-strict operators; strict operators fail exactly at the limit
    assert holds == (m > 0 or (m == 0 and op in ("<=", ">=")))


# ---------------------------------------------------------------------------------------------
# the committed documents and schema


def test_shipped_requirements_load():
    """The shipped set (the tests' pinned copy: a user's edits to requirements/ must not fail this)."""
    rs = load_requirements(PINNED_REQUIREMENTS)
    for rid in ("DLS-SYS-001", "DLS-STB-001", "DLS-FRQ-001", "DLS-FRQ-002", "DLS-FRQ-003", "DLS-FRQ-004",
                "DLS-FRQ-005", "DLS-FRQ-006", "DLS-TIM-001", "DLS-TIM-002"):
        assert rid in rs.by_id
    assert rs.ids[0] == "DLS-SYS-001"
    assert rs.by_id["DLS-SYS-001"].verification.method == "decomposition"
    assert set(rs.by_id["DLS-FRQ-005"].derived_from) >= {"DLS-FRQ-003", "DLS-FRQ-004"}
    assert rs.by_id["DLS-FRQ-006"].verification.options["band_hz"] == 200.0
    assert rs.by_id["DLS-TIM-001"].verification.options["reference"] == "final_value"


def test_committed_schema_equals_generated():
    committed = json.loads((REQUIREMENTS_DIR / "schema.json").read_text())
    assert committed == json_schema(), \
        "regenerate: python -m dlsq.verification.requirements.schema > requirements/schema.json"


def test_schema_rejects_unknown_keys_and_lists_checks():
    from dlsq.verification.catalog import all_checks

    s = json_schema()
    assert s["additionalProperties"] is False
    ver = s["$defs"]["Verification"]
    assert ver["properties"]["check"]["enum"] == sorted(all_checks())
    assert ver["properties"]["method"]["enum"] == ["analysis", "simulation", "inspection", "decomposition", "test"]
    assert schema_text().endswith("\n")


def test_schema_module_entry_point(capsys):
    from dlsq.verification.requirements import main

    assert main(["--schema"]) == 0
    assert json.loads(capsys.readouterr().out) == json_schema()
    assert main([]) == 2


def test_schema_json_validates_the_documents_editors_see():
    """The committed schema accepts every repository document and rejects what the loader
    rejects structurally (jsonschema is optional: editors, not the suite, need it)."""
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((REQUIREMENTS_DIR / "schema.json").read_text())
    validator = jsonschema.Draft202012Validator(schema)
    for p in sorted(REQUIREMENTS_DIR.glob("*.yaml")):
        errors = list(validator.iter_errors(yaml.safe_load(p.read_text())))
        assert not errors, f"{p.name}: {errors[0].message}"
    doc = yaml.safe_load((PINNED_REQUIREMENTS / "DLS-FRQ-001.yaml").read_text())
    bad = [json.loads(json.dumps(doc)) for _ in range(3)]
    bad[0]["titel"] = bad[0].pop("title")
    bad[1]["verification"]["criterion"]["unit"] = "rad/s"          # not the bandwidth check's unit
    bad[2]["verification"]["options"]["drop_dbb"] = 3.0             # not an option of bandwidth
    for d in bad:
        assert list(validator.iter_errors(d)), d

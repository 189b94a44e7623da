"""Meta-test of the check registry (Hypothesis-style): every registered check is documented,
tested and known to the requirement schema."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from dlsq.verification.catalog import all_checks
from dlsq.verification.registry import TARGETS

TESTS = Path(__file__).resolve().parent
SCHEMA = TESTS.parent / "requirements" / "schema.json"
CHECKS = sorted(all_checks())


def _marked_names() -> set:
    """Names in ``@pytest.mark.check("<name>")`` anywhere in tests/ (source text, so a test
    parametrised over checks must still name each one)."""
    pat = re.compile(r"""mark\.check\(\s*["']([A-Za-z0-9_]+)["']\s*\)""")
    return {m for p in TESTS.rglob("*.py") for m in pat.findall(p.read_text(encoding="utf-8"))}


def test_registry_is_not_empty():
    assert {"stability", "bandwidth", "gain_margin", "phase_margin", "m_circle_peak"} <= set(CHECKS)


@pytest.mark.parametrize("name", CHECKS)
def test_check_has_a_docstring(name):
    spec = all_checks()[name]
    assert spec.definition.strip(), f"check {name!r} has no docstring (its definition in the report)"
    assert spec.summary


@pytest.mark.parametrize("name", CHECKS)
def test_check_has_a_marked_unit_test(name):
    assert name in _marked_names(), f'no test marked @pytest.mark.check("{name}") in tests/'


@pytest.mark.parametrize("name", CHECKS)
def test_check_is_in_the_schema_enum(name):
    schema = json.loads(SCHEMA.read_text(encoding="utf-8"))
    enum = schema["$defs"]["Verification"]["properties"]["check"]["enum"]
    assert name in enum, "regenerate: python -m dlsq.verification.requirements.schema > requirements/schema.json"


@pytest.mark.parametrize("name", CHECKS)
def test_check_declaration_is_well_formed(name):
    spec = all_checks()[name]
    assert spec.targets and set(spec.targets) <= set(TARGETS)
    assert isinstance(spec.unit, str) and spec.unit
    for oname, opt in spec.options.items():
        assert opt.description, f"option {name}.{oname} has no description"
        if opt.choices is not None:
            assert opt.default in opt.choices


# --------------------------------------------------------------------- one declaration per check
# Each check is declared once (``register`` / ``checks.adapter.metric_check``); the kernel's metric
# table, the certifier table, the report's figure set and the consistency analysis must agree with it.

def test_every_kernel_metric_is_one_checks_metric():
    from dlsq.verification.metrics import METRICS, OPTIONS, UNITS

    by_metric: dict = {}
    for name, spec in all_checks().items():
        if spec.metric is not None:
            by_metric.setdefault(spec.metric, []).append(name)
    assert set(METRICS) == set(UNITS) and set(OPTIONS) <= set(METRICS)
    # the metric names are the check names (README, "The metric API"), each declared by one check
    assert by_metric == {m: [m] for m in METRICS}


@pytest.mark.parametrize("name", CHECKS)
def test_metric_check_takes_unit_and_options_from_the_kernel(name):
    from dlsq.verification.metrics import OPTIONS, UNITS

    spec = all_checks()[name]
    if spec.metric is None:      # not backed by the kernel: declares its own unit and options
        assert name not in UNITS, f"{name} is a kernel metric but its check does not say so (metric_check)"
        return
    assert spec.unit == UNITS[spec.metric]
    for key, opt in OPTIONS.get(spec.metric, {}).items():
        assert spec.options.get(key) is opt, f"{name}.{key} is not the kernel's declaration"


@pytest.mark.parametrize("name", CHECKS)
def test_certifier_names_a_certificate_procedure(name):
    from dlsq.verification import certify

    spec = all_checks()[name]
    if spec.certifier is None:
        assert name not in certify.CERTIFIABLE
    else:
        assert spec.certifier in certify._METHOD, f"{name}: no certificate procedure {spec.certifier!r}"
        assert name in certify.CERTIFIABLE


def test_every_certificate_procedure_is_declared_by_a_check():
    # a procedure in certify that no check names would be a second, silent declaration
    from dlsq.verification import certify

    declared = {s.certifier for s in all_checks().values() if s.certifier}
    assert set(certify._METHOD) == declared
    assert set(certify.CERTIFIABLE) == {n for n, s in all_checks().items() if s.certifier}


@pytest.mark.parametrize("name", CHECKS)
def test_figures_exist_in_the_report_and_old_records_render_alike(name):
    # reading the report's figure keys from reports/ is fine in a test (verification never does)
    from dlsq.reports.html import FIGURES
    from dlsq.reports.record_view import figure_keys_for

    spec = all_checks()[name]
    if isinstance(spec.figures, dict):
        assert set(spec.figures) <= set(spec.targets)
    for target in spec.targets:
        keys = spec.figures_for(target)
        assert set(keys) <= set(FIGURES), f"{name}: unknown figure keys {set(keys) - set(FIGURES)}"
        # the report's fallback for records written before the rows carried ``figures``
        assert figure_keys_for(name, target, spec.kind) == keys


def test_figures_travel_in_the_record():
    from types import SimpleNamespace

    from dlsq.verification.record import traceability

    def req(rid, check, of):
        return SimpleNamespace(id=rid, title=rid, derived_from=(),
                               verification=SimpleNamespace(method="analysis", check=check, of=of))

    t = traceability.build([req("A", "steady_state_error", "closed_loop"), req("B", "measured_frf", "plant"),
                            req("C", "measured_frf", "closed_loop"), req("D", "no_such_check", "closed_loop")], [])
    assert [r["figures"] for r in t["rows"]] == [["bode", "step"], [], ["bode"], []]


def test_consistency_judges_encoded_specs_by_their_checks_metric():
    from dlsq.verification import consistency
    from dlsq.verification.consistency.fixed import fixed_metric
    from dlsq.verification.metrics import evaluate
    from dlsq.models.tf import RationalTF

    for check in consistency.ENCODED_BY_ENVELOPE:
        assert all_checks()[check].metric is not None, f"{check}: no kernel metric to judge fixed systems by"
    # T = 1/(s/100 + 1): the open loop whose unity feedback is T is L = 1/(s/100), i.e. 100/s
    tf = RationalTF((1.0,), (0.01, 1.0))
    bw = fixed_metric("bandwidth", tf, {"drop_db": 3.0})
    assert bw == evaluate("bandwidth", open_loop=([0.0, 1.0], [0.01, 0.0]), drop_db=3.0).value[0]
    # analytic: |T(jw)| = 1/sqrt(1 + (w/100)^2) drops 3 dB at w = 100 sqrt(10^0.3 - 1)
    assert bw == pytest.approx(100.0 * (10 ** 0.3 - 1) ** 0.5 / (2 * 3.141592653589793), rel=1e-12)
    with pytest.raises(ValueError, match="not backed by a kernel metric"):
        fixed_metric("qft_nominal_design", tf)


@pytest.mark.parametrize("metric, options, word", [
    ("bandwidth", {"drop_db": 0.0}, "drop_db > 0"),
    ("bandwidth", {"drop_db": -3.0}, "drop_db > 0"),
    ("bandwidth", {"drop_db": "3"}, "expected a number"),
    ("settling_time", {"band_percent": 100.0}, "0 < band_percent < 100"),
    ("settling_time", {"band_percent": float("nan")}, "0 < band_percent < 100"),
    ("tracking_envelope", {"band_hz": 0.0}, "band_hz > 0"),
    ("overshoot", {"reference": "peak"}, "expected one of 'final_value', 'command'"),
])
def test_evaluate_refuses_an_option_outside_its_domain(metric, options, word):
    from dlsq.verification.metrics import evaluate

    with pytest.raises(ValueError, match="outside its domain") as e:
        evaluate(metric, open_loop=([100.0], [1.0, 0.0]), lower=([1.0], [1.0]), upper=([1.0], [1.0]), **options)
    assert word in str(e.value) and metric in str(e.value)

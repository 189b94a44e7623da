"""The verdicts the suite gives the paper's designs on our calibrated models — pinned.

Changes of these pins with a new calibration are explained in docs/calibration.md, section 7.

These are not targets: they are what the models give (docs/calibration.md says why several of the
paper's own specifications are missed).  Pinning them means a change to a model, a check or a
requirement that flips a verdict shows up here and has to be explained, instead of silently
turning the qualification green or red.  The random part of every analysis scope is reduced to
100 samples (seed 1) to keep the test fast; the worst cases of these requirements lie on vertices
of the valve box or are found by the worst-case search from them, so the verdicts are those of the
full 2000-sample default run (checked by hand with `dlsq qualify`).
"""
from __future__ import annotations

import pytest

from dlsq.models import load_rig
from dlsq.verification.engine import qualify
from dlsq.verification.requirements import load_requirements

from fakes import PINNED_REQUIREMENTS

# each of its qualifications is a whole run over a shipped rig: slow (pytest -m 'not slow' skips them)
pytestmark = pytest.mark.slow

#: The tests' own copy of the shipped set (tests/data/pinned-requirements), not requirements/:
#: adding a requirement there must not break these pins (README, "Pinned expected verdicts").
REQ_DIR = PINNED_REQUIREMENTS

EXPECTED = {
    "nam-hong-2002": {
        "DLS-SYS-001": "fail",
        "DLS-STB-001": "pass",
        "DLS-FRQ-001": "fail",   # -3 dB bandwidth 34.0 Hz at Kq-/wn+/z+ (limit 35 Hz)
        "DLS-FRQ-002": "pass",
        "DLS-FRQ-003": "pass",
        "DLS-FRQ-004": "pass",
        "DLS-FRQ-005": "fail",   # M-circle peak 2.12 dB at Kq+/wn+/z-, ~1200 rad/s
        "DLS-FRQ-006": "fail",   # 0.54 dB outside T_L/T_U (the paper: "almost within")
        "DLS-QFT-001": "fail",   # nominal loop 0.14 dB inside the 1198 rad/s stability bound
        "DLS-TIM-001": "fail",   # overshoot 9.3 % at Kq+/wn-/z+ (docs/calibration.md section 7)
        "DLS-TIM-002": "pass",
        "DLS-SIM-001": "pass",
        "DLS-SIM-002": "pass",
        "DLS-SIM-003": "pass",
        "DLS-SIM-004": "pass",
        "DLS-SIM-005": "pass",
    },
    "nam-hong-2002-lead": {
        "DLS-SYS-001": "fail",
        "DLS-STB-001": "pass",
        "DLS-FRQ-001": "fail",   # 13.9 Hz at Kq-/wn+/z- (87.8 Hz on its mid plant)
        "DLS-FRQ-002": "pass",   # 0.91 % worst steady-state error
        "DLS-FRQ-003": "pass",
        "DLS-FRQ-004": "fail",   # phase margin 28.1 deg at Kq+/wn-/z-
        "DLS-FRQ-005": "fail",
        "DLS-FRQ-006": "fail",
        "DLS-QFT-001": "fail",
        "DLS-TIM-001": "fail",   # overshoot 17.0 % at Kq+/wn-/z- (Fig. 8: much larger than QFT's)
        "DLS-TIM-002": "pass",
        "DLS-SIM-001": "pass",
        "DLS-SIM-002": "pass",
        "DLS-SIM-003": "pass",
        "DLS-SIM-004": "pass",
        "DLS-SIM-005": "pass",
    },
    "nam-hong-2002-on-bound": {   # the previous calibration (docs/calibration.md section 6)
        "DLS-SYS-001": "fail",
        "DLS-STB-001": "pass",
        "DLS-FRQ-001": "fail",   # -3 dB bandwidth 6.5 Hz at Kq-/wn+/z- (the loop dips below -3 dB near 40 rad/s)
        "DLS-FRQ-002": "pass",
        "DLS-FRQ-003": "pass",
        "DLS-FRQ-004": "pass",
        "DLS-FRQ-005": "fail",   # M-circle peak 3.3 dB at Kq+/wn+/z-, ~1100 rad/s
        "DLS-FRQ-006": "fail",   # 3.0 dB outside T_L/T_U
        "DLS-QFT-001": "fail",   # nominal loop 8.9 dB below its tracking bound at 30.8 rad/s
        "DLS-TIM-001": "pass",
        "DLS-TIM-002": "pass",
        "DLS-SIM-001": "pass",
        "DLS-SIM-002": "pass",
        "DLS-SIM-003": "pass",
        "DLS-SIM-004": "pass",
        "DLS-SIM-005": "pass",
    },
    "nam-hong-2002-on-bound-lead": {
        "DLS-SYS-001": "fail",
        "DLS-STB-001": "pass",
        "DLS-FRQ-001": "fail",   # 2.8 Hz: the lead K of Eq. 12 crosses over far below 35 Hz on this plant
        "DLS-FRQ-002": "fail",   # 1.6 % steady-state error (no pre-filter, lower DC loop gain)
        "DLS-FRQ-003": "pass",
        "DLS-FRQ-004": "pass",
        "DLS-FRQ-005": "fail",
        "DLS-FRQ-006": "fail",
        "DLS-QFT-001": "fail",
        "DLS-TIM-001": "pass",
        "DLS-TIM-002": "pass",
        "DLS-SIM-001": "pass",
        "DLS-SIM-002": "pass",
        "DLS-SIM-003": "pass",
        "DLS-SIM-004": "pass",
        "DLS-SIM-005": "pass",
    },
}


@pytest.fixture(scope="module", params=sorted(EXPECTED))
def outcome(request):
    rig = load_rig(request.param)
    q = qualify(rig, load_requirements(REQ_DIR), samples=100, seed=1, collect_evidence=False)
    return request.param, q, {o.requirement_id: o for o in q.outcomes}


@pytest.mark.slow
def test_every_requirement_has_a_pinned_verdict(outcome):
    name, _, by_id = outcome
    assert set(by_id) == set(EXPECTED[name])


def test_verdicts_are_the_pinned_ones(outcome):
    name, q, by_id = outcome
    got = {rid: o.verdict for rid, o in by_id.items()}
    assert got == EXPECTED[name]
    assert q.overall == "not qualified" and q.exit_code == 1


def test_failures_show_where(outcome):
    """Every failing requirement with a check names its worst value beyond the limit and a sample."""
    _, _, by_id = outcome
    for rid, o in by_id.items():
        if o.verdict != "fail" or o.check == "decomposition":
            continue
        wc = o.worst_case
        assert wc is not None and wc.margin is not None and wc.margin < 0, rid
        assert set(wc.sample) == {"flow_gain_in3_s_mA", "natural_frequency_hz", "damping"}, rid
        assert o.samples_failed >= 1 and rid in o.message and "worst" in o.message


def test_default_rig_m_circle_worst_case_is_the_fast_light_valve():
    """Independent of the engine: the M-circle peak over the vertices, on a dense grid, is largest at
    max K_qi, max omega_n, min zeta (the valve resonance the paper's Fig. 6 shows near 904 rad/s)."""
    import numpy as np

    rig = load_rig()
    w = np.geomspace(100, 1e4, 20001)
    peak = 20 * np.log10(np.abs(rig.frequency_response(rig.box.vertices(), w).complementary)).max(axis=1)
    labels = rig.box.vertex_labels()
    assert labels[int(np.argmax(peak))] == "Kq+/wn+/z-"
    assert peak.max() > 2.0           # outside the 2 dB M-circle: DLS-FRQ-005 must fail


def test_records_pass_the_cross_check(outcome):
    """Every genuine record's verdicts follow from its evidence (verification.record.crosscheck:
    what dlsq report/export/diff check before they use a record), on every shipped rig."""
    from dlsq.output import read_back
    from dlsq.verification.record.crosscheck import inconsistencies

    _, q, _ = outcome
    assert inconsistencies(read_back(q.to_json())) == []

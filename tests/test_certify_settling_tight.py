"""The settling-time certificate to 10 %: the proved upper end within 1.10x of the true worst.

Reference (independent of the metric kernel and of the certificate): the closed-form partial-fraction
step response of ``tests/test_certify_interior.py`` (``Modal``, checked there against
scipy.signal.step), its last crossing of the 2 % band polished by brentq (``settling_ref``), over a
7x9x7 parameter grid polished by bounded Nelder-Mead (``worst``).  The reference is also evaluated at
the certificate's worst sample, which must reproduce the certified lower end (it is attained).

Boxes: the default rig and the lead rig as shipped; a small box about the vertex Kq-/wn+/zeta- of the
paper box, where the response only grazes the band (the sag peaks 3.4e-6 |T(0)| outside it at
t = 0.0315 s: the settling time there is 0.0317 s, at a neighbouring point 0.018 s); the quarter of the
paper box that holds that vertex and the opposite quarter.

Asserted (stated tolerances): certified; lower = the reference at the worst sample to 1e-9 s;
lower <= W <= upper <= 1.10 W, W = max(the grid-and-polish worst, the reference at the worst
sample) (1e-9 s of slack on each side for the two root finders).
"""
from __future__ import annotations

import pytest

from dlsq import models
from dlsq.verification.catalog import get_check
from dlsq.verification.certify import certify, timedomain

from test_certify_interior import _modal, settling_ref, worst

SETTLING = {"band_percent": 2.0}

BOXES = {
    "default rig": ("nam-hong-2002", []),
    "lead rig": ("nam-hong-2002-lead", []),
    "grazing vertex Kq-/wn+/zeta-, small box": ("nam-hong-2002", [
        "servo_valve.flow_gain=[1.8308, 1.86]", "servo_valve.natural_frequency=[73, 75]",
        "servo_valve.damping=[0.5, 0.52]"]),
    "paper box, quarter at the grazing vertex": ("nam-hong-2002", [
        "servo_valve.flow_gain=[1.8308, 2.0342]", "servo_valve.natural_frequency=[57.5, 75]",
        "servo_valve.damping=[0.5, 0.75]"]),
    "paper box, opposite quarter": ("nam-hong-2002", [
        "servo_valve.flow_gain=[2.0342, 2.2376]", "servo_valve.natural_frequency=[40, 57.5]",
        "servo_valve.damping=[0.75, 1.0]"]),
}


@pytest.fixture(scope="module", params=list(BOXES), ids=list(BOXES))
def rig(request):
    name, ov = BOXES[request.param]
    return models.load_rig(name, overrides=ov)


def test_settling_goal_is_ten_percent():
    assert timedomain.SETTLING_RTOL == 0.1


def test_settling_certificate_within_ten_percent_of_the_independent_worst(rig):
    cert = certify(rig, get_check("settling_time"), target="closed_loop", options=SETTLING)
    assert cert.certified, cert.reason
    at_sample = settling_ref(_modal(rig, cert.worst_sample))
    assert cert.lower == pytest.approx(at_sample, abs=1e-9)
    ref, _ = worst(rig, settling_ref)
    w = max(ref, at_sample)
    assert cert.lower <= w + 1e-9
    assert w <= cert.upper + 1e-9
    assert cert.upper <= 1.10 * w + 1e-9

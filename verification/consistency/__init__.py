"""Requirement consistency (issue 6): does a derived requirement imply the one it stands for?

A derived requirement is a sufficient condition the design is checked against in place of its
parent (the paper: "the 2 dB M-circle gives the 5 dB / 45 deg margins"; "T_L <= |T| <= T_U encodes
the bandwidth, overshoot and steady-state specifications").  For each such pair this module
evaluates the *parent's* metric on systems the *derived* requirement admits and reports whether
the derivation holds.  A finding that it does not is a warning for the report, never a failure.

Analyses (derived check -> parent check):

* ``m_circle_peak`` -> ``gain_margin`` / ``phase_margin`` (analytic).  If |L/(1+L)| <= M for all w
  (M > 1 linear), then at a phase crossing L = -x with x < 1: x/(1-x) <= M, so x <= M/(1+M) and
  GM >= 20 log10(1 + 1/M); at a gain crossing L = e^{j(-180 + PM)}: |1+L| = 2 sin(PM/2), so
  1/(2 sin(PM/2)) <= M and PM >= 2 asin(1/(2M)).  (A crossing with x > 1 gives a gain-reduction
  margin >= 20 log10(M/(M-1)).)
* ``tracking_envelope`` -> ``bandwidth`` / ``overshoot`` / ``steady_state_error`` (the sibling
  specifications the envelope is meant to encode, Sec. 3.1).  The parent's metric is evaluated on
  fixed admissible closed loops: T_L and T_U themselves, -T_L (the envelope bounds |T| only, not
  its sign), a DC lag that starts at T_U(0) and hugs T_L (the lowest bandwidth the envelope
  admits), T_U times non-peaking second-order low-passes (minimum phase, |T| pushed from T_U
  towards T_L), and T_U or T_L times first- and second-order all-pass factors (same magnitude,
  other phase).  Each system's admissibility is verified with the envelope check's own definition
  (excursion <= 1e-9 dB over the band of the derived requirement).

* ``qft_nominal_design`` -> its ``derived_from`` parents (counterexample rigs, see
  :func:`qft_counterexample_rigs`): the parent's registered check is run on rigs on which the
  derived check passes; a failing parent there shows the derivation does not hold.  No finding is
  reported where no counterexample was constructed.

Metrics on a fixed transfer function.  The registered checks evaluate T = F L/(1+L) of a rig's
plant family; an envelope system is a fixed T with no loop behind it.  Its metrics come from the
same implementation as the checks, ``verification.metrics.evaluate``, applied to the open loop
L = num_T / (den_T - num_T), for which den L + num L = den_T and L/(1+L) = T exactly (no
cancellation: the stability gate judges the poles of T itself).  The tests compare them with
python-control (``control.bandwidth``, ``control.step_info``).
"""
from __future__ import annotations

import numpy as np

from dlsq.models.tf import RationalTF
from dlsq.verification.consistency.fixed import (ADMISSIBLE_TOLERANCE_DB, FixedSystem, MarginBounds, check_options,
                                                 envelope_systems, fixed_bandwidth_hz, fixed_metric, fixed_metrics,
                                                 fixed_envelope_excursion_db, fixed_overshoot_percent,
                                                 fixed_steady_state_error_percent, lowest_envelope_bandwidth_hz,
                                                 m_circle_margin_bounds)

__all__ = [
    "analyse", "FixedSystem", "m_circle_margin_bounds", "MarginBounds", "ENCODED_BY_ENVELOPE",
    "fixed_metric", "fixed_metrics", "fixed_bandwidth_hz", "fixed_steady_state_error_percent",
    "fixed_overshoot_percent",
    "fixed_envelope_excursion_db", "envelope_systems", "lowest_envelope_bandwidth_hz",
    "ADMISSIBLE_TOLERANCE_DB",
]


# ----------------------------------------------------------------------------- analysis
#: the specifications a tracking envelope encodes (Sec. 3.1); each is judged on the admissible fixed
#: systems by its check's own kernel metric (``fixed_metric``: the check declaration's ``metric``)
ENCODED_BY_ENVELOPE = ("bandwidth", "overshoot", "steady_state_error")


def _get(obj, *names, default=None):
    for n in names:
        if obj is None:
            return default
        obj = obj.get(n) if isinstance(obj, dict) else getattr(obj, n, None)
    return default if obj is None else obj


def _holds(op: str, value: float, limit: float) -> bool:
    value, limit = float(value), float(limit)
    return {"<": value < limit, "<=": value <= limit, ">": value > limit, ">=": value >= limit}[op]


def _margin(op: str, value: float, limit: float) -> float:
    return value - limit if op in (">", ">=") else limit - value


def _criterion(req) -> dict | None:
    c = _get(req, "verification", "criterion")
    if c is None:
        return None
    return {"op": str(_get(c, "op")), "value": float(_get(c, "value")), "unit": str(_get(c, "unit"))}


def _reqs(requirements) -> list:
    try:
        return list(iter(requirements))
    except TypeError:
        by_id = getattr(requirements, "by_id", None)
        return list(by_id.values()) if by_id is not None else []


def _envelope_finding(rig, derived, parent, systems) -> dict:
    check = _get(parent, "verification", "check")
    crit = _criterion(parent)
    opts = dict(_get(parent, "verification", "options", default={}) or {})
    rows = []
    # a negative-DC response has no meaningful overshoot or bandwidth ratio
    judged = [s for s in systems if not (s.tf.dc_gain() < 0 and check != "steady_state_error")]
    for s, v in zip(judged, fixed_metrics(check, [s.tf for s in judged], opts)):
        rows.append({"system": s.name, "description": s.description, "value": v,
                     "minimum_phase": s.minimum_phase,
                     "holds": _holds(crit["op"], v, crit["value"]),
                     "margin": _margin(crit["op"], v, crit["value"]), "envelope_excursion_db": s.excursion_db})
    rows.sort(key=lambda r: r["margin"])
    worst = rows[0]
    mp = [r for r in rows if r["minimum_phase"]]
    implied = all(r["holds"] for r in rows)
    note = (f"{sum(not r['holds'] for r in rows)} of {len(rows)} admissible systems break "
            f"{_get(parent, 'id')} ({check} {crit['op']} {crit['value']:g} {crit['unit']})"
            if not implied else f"all {len(rows)} admissible systems evaluated meet {_get(parent, 'id')}; "
            "this is evidence, not a proof")
    extra = {}
    if check == "bandwidth":
        drop = float(check_options("bandwidth", opts)["drop_db"])
        inf = lowest_envelope_bandwidth_hz(rig.lower_bound, rig.upper_bound, drop)
        extra["envelope_infimum"] = {"metric": "bandwidth", "value": inf, "unit": "Hz",
                                     "basis": "T_L(w) = T_U(0) - drop_db: no admissible |T| drops earlier"}
        if not _holds(crit["op"], inf, crit["value"]):
            implied = False
    if check == "steady_state_error":
        lo, up = rig.lower_bound.dc_gain(), rig.upper_bound.dc_gain()
        bound = 100.0 * max(abs(1.0 - lo), abs(1.0 - up))
        extra["positive_dc_bound"] = {
            "metric": "steady_state_error", "value": bound, "unit": "%",
            "basis": f"T(0) real in [{lo:g}, {up:g}] if T(0) > 0: error <= {bound:.6g} % (attained by the bounds)"}
    if check == "steady_state_error":
        b = extra["positive_dc_bound"]["value"]
        note += (f"; the envelope bounds |T| only, so a sign-inverted loop is admissible (its error is "
                 f"meaningful only as that); with T(0) > 0 the error is at most {b:.4g} %")
    return {
        "derived": _get(derived, "id"), "parent": _get(parent, "id"), "relation": "encodes",
        "implied": bool(implied), "basis": "admissible systems",
        "criterion": crit,
        # the system named with what it is ("-T_L: T_L with inverted sign ..."), never a bare label
        "evidence": {"system": f"{worst['system']}: {worst['description']}", "metric": check,
                     "value": worst["value"], "unit": crit["unit"]},
        "worst_minimum_phase": ({"system": mp[0]["system"], "metric": check, "value": mp[0]["value"],
                                 "unit": crit["unit"], "holds": mp[0]["holds"]} if mp else None),
        "systems": rows, "note": note, **extra,
    }


def _margin_finding(derived, parent) -> dict | None:
    dcrit, pcrit = _criterion(derived), _criterion(parent)
    if dcrit is None or pcrit is None or dcrit["op"] not in ("<", "<="):
        return None
    mb = m_circle_margin_bounds(dcrit["value"])
    check = _get(parent, "verification", "check")
    value = mb.gain_margin_db if check == "gain_margin" else mb.phase_margin_deg
    implied = _holds(pcrit["op"], value, pcrit["value"])
    formula = "20 log10(1 + 1/M)" if check == "gain_margin" else "2 asin(1/(2 M))"
    return {
        "derived": _get(derived, "id"), "parent": _get(parent, "id"), "relation": "derived_from",
        "implied": bool(implied), "basis": "analytic",
        "criterion": pcrit,
        "evidence": {"system": f"any loop with sup_w |L/(1+L)| <= {dcrit['value']:g} dB",
                     "metric": f"{check} (guaranteed lower bound {formula})", "value": value, "unit": pcrit["unit"]},
        "margin": _margin(pcrit["op"], value, pcrit["value"]),
        "bounds": {"gain_margin_db": mb.gain_margin_db, "gain_reduction_margin_db": mb.gain_reduction_margin_db,
                   "phase_margin_deg": mb.phase_margin_deg, "m_db": mb.m_db},
        "note": (f"M = {dcrit['value']:g} dB guarantees {check} >= {value:.4g} {pcrit['unit']} "
                 f"({'meets' if implied else 'does not meet'} {pcrit['op']} {pcrit['value']:g})"),
    }


#: |L/(1+L)| the G x N counterexample aims at between template frequencies (1 dB inside the circle).
_TARGET_M_DB = 3.0


def _resonance_site(rig, point) -> tuple | None:
    """(w0, k): a frequency between two template frequencies and a resonance gain k such that the
    nominal loop times k at w0 has |L/(1+L)| = 3 dB (inside the 2 dB M-circle): the smaller root x
    of x^2 (1 - M^2) - 2 M^2 cos(phi) x - M^2 = 0 for the loop's phase phi (real when
    |sin phi| < 1/M).  The candidate whose closed loop stays stable is returned; None if none."""
    import dataclasses

    from dlsq.models.qft import TEMPLATE_FREQUENCIES_RAD_S
    from dlsq.verification.checks.poles import rightmost_closed_loop_pole

    wt = np.asarray(TEMPLATE_FREQUENCIES_RAD_S)
    mids = np.sqrt(wt[:-1] * wt[1:])                       # geometric midpoints between templates
    l0 = point.frequency_response(point.nominal(), mids).open_loop[0]
    phi = np.angle(l0)
    m2 = 10.0 ** (_TARGET_M_DB / 10.0)
    disc = 4 * m2**2 * np.cos(phi) ** 2 + 4 * m2 * (1 - m2)
    for i in np.argsort(np.abs(np.sin(phi))):              # deepest into the circle first
        if disc[i] < 0:
            continue
        roots = (2 * m2 * np.cos(phi[i]) + np.array([1.0, -1.0]) * np.sqrt(disc[i])) / (2 * (1 - m2))
        roots = roots[roots > 0]
        if roots.size == 0:
            continue
        w0, k = float(mids[i]), float(roots.min() / np.abs(l0[i]))
        trial = dataclasses.replace(point, controller=_times_resonance(rig.controller, w0, k))
        if rightmost_closed_loop_pole(trial, np.asarray(trial.nominal())[None, :]).real[0] < 0:
            return w0, k
    return None


def _times_resonance(g: RationalTF, w0: float, k: float, zp: float = 0.01) -> RationalTF:
    zz = zp * k
    return RationalTF(tuple(np.polymul(g.num_array, [1 / w0**2, 2 * zz / w0, 1.0])),
                      tuple(np.polymul(g.den_array, [1 / w0**2, 2 * zp / w0, 1.0])), "G*N",
                      "consistency counterexample")


def qft_counterexample_rigs(rig) -> list:
    """Rigs that a discrete-frequency QFT design condition cannot tell apart from a good design.

    Both have a zero-width uncertainty box at the rig's nominal plant (every scope sample is then
    that plant, so the QFT templates are points):

    * ``G x N``: the controller times a narrow resonance N(s) = (s^2/w0^2 + 2 zz s/w0 + 1) /
      (s^2/w0^2 + 2 zp s/w0 + 1), zp = 0.01, zz = k zp (|N(j w0)| = k), with w0 the geometric
      midpoint between two template frequencies where the nominal loop's phase lets a gain change
      enter the 2 dB M-circle, and k the gain that puts |L/(1+L)| at 3 dB with the closed loop
      still stable (``_resonance_site``): |L/(1+L)| rises between the template frequencies, where the QFT
      bounds do not look.  Omitted when no template interval offers such a phase.
    * ``0.9 F``: the pre-filter scaled by 0.9: QFT bounds constrain the spread of L/(1+L) only, not
      the pre-filter, so |T| can leave T_L..T_U while every bound is met.
    """
    import dataclasses

    nom = tuple(float(v) for v in rig.nominal())
    point = dataclasses.replace(rig, box=dataclasses.replace(rig.box, low=nom, high=nom))
    out = []
    site = _resonance_site(rig, point)
    if site is not None:
        w0, k = site
        gn = _times_resonance(rig.controller, w0, k)
        out.append((f"G x N({w0:.0f} rad/s, {20 * np.log10(k):+.1f} dB)",
                    f"zero-width box at the nominal plant; controller times a {20 * np.log10(k):+.1f} dB "
                    f"resonance at {w0:.1f} rad/s (between two template frequencies)",
                    dataclasses.replace(point, controller=gn)))
    if rig.prefilter is not None:
        f = rig.prefilter
        f9 = RationalTF(tuple(0.9 * c for c in f.num), f.den, "0.9 F", "consistency counterexample")
        out.append(("0.9 F", "zero-width box at the nominal plant; pre-filter scaled by 0.9",
                    dataclasses.replace(point, prefilter=f9)))
    return out


def _check_value(req, rig) -> tuple:
    """(value, valid) of a requirement's registered check on the rig's nominal plant."""
    from dlsq.verification.catalog import get_check

    v = _get(req, "verification")
    spec = get_check(_get(v, "check"))
    m = spec(rig, np.asarray(rig.nominal(), dtype=float)[None, :], target=_get(v, "of"),
             options=dict(_get(v, "options", default={}) or {}))
    return float(m.values[0]), bool(m.valid[0])


def _qft_design_findings(rig, derived, parents) -> list:
    dcrit = _criterion(derived)
    if dcrit is None:
        return []
    out = []
    cands = qft_counterexample_rigs(rig)
    for p in parents:
        pcrit = _criterion(p)
        if pcrit is None or _get(p, "verification", "check") is None:
            continue
        rows = []
        for name, desc, r in cands:
            dv, dok = _check_value(derived, r)
            pv, pok = _check_value(p, r)
            rows.append({"system": name, "description": desc, "derived_value": dv, "derived_valid": dok,
                         "derived_holds": dok and _holds(dcrit["op"], dv, dcrit["value"]),
                         "value": pv, "valid": pok, "holds": pok and _holds(pcrit["op"], pv, pcrit["value"])})
        breaking = [row for row in rows if row["derived_holds"] and not row["holds"]]
        if not breaking:
            continue        # no counterexample constructed: nothing proven either way, no finding
        b = min(breaking, key=lambda row: _margin(pcrit["op"], row["value"], pcrit["value"]))
        check = _get(p, "verification", "check")
        out.append({
            "derived": _get(derived, "id"), "parent": _get(p, "id"), "relation": "derived_from",
            "implied": False, "basis": "counterexample rig",
            "margin": _margin(pcrit["op"], b["value"], pcrit["value"]),
            "criterion": pcrit,
            "evidence": {"system": b["system"], "metric": check, "value": b["value"], "unit": pcrit["unit"]},
            "systems": rows,
            "note": (f"{b['system']}: {_get(derived, 'id')} holds ({_get(derived, 'verification', 'check')} = "
                     f"{b['derived_value']:.4g} {dcrit['unit']}) but {_get(p, 'id')} fails ({check} = "
                     f"{b['value']:.4g} {pcrit['unit']}, limit {pcrit['op']} {pcrit['value']:g}); the QFT bounds "
                     "are met at discrete frequencies and constrain neither the loop between them nor the pre-filter"),
        })
    return out


def analyse(rig, requirements) -> list:
    """Consistency findings, one dict per analysed (derived, parent) pair (see module docstring).

    ``{derived, parent, implied, evidence: {system, metric, value, unit}}`` plus ``relation``
    ("derived_from" or "encodes"), ``basis``, ``criterion`` (the parent's), ``note`` and details.
    """
    reqs = _reqs(requirements)
    by_check: dict = {}
    for r in reqs:
        by_check.setdefault(_get(r, "verification", "check"), []).append(r)
    out = []
    # the 2 dB M-circle and the margins it is the sufficient condition for
    for d in by_check.get("m_circle_peak", []):
        for p in by_check.get("gain_margin", []) + by_check.get("phase_margin", []):
            f = _margin_finding(d, p)
            if f is not None:
                if _get(p, "id") not in tuple(_get(d, "derived_from", default=()) or ()):
                    f["relation"] = "encodes"
                out.append(f)
    # the tracking envelope and the specifications it encodes (Sec. 3.1)
    for d in by_check.get("tracking_envelope", []):
        parents = [p for c in ENCODED_BY_ENVELOPE for p in by_check.get(c, [])
                   if _criterion(p) is not None]
        if not parents:
            continue
        systems = envelope_systems(rig, _get(d, "verification", "options", default={}))
        for p in parents:
            f = _envelope_finding(rig, d, p, systems)
            if _get(p, "id") in tuple(_get(d, "derived_from", default=()) or ()):
                f["relation"] = "derived_from"
            out.append(f)
    # the QFT design condition at discrete frequencies and the robust requirements it serves
    ids = {_get(r, "id"): r for r in reqs}
    for d in by_check.get("qft_nominal_design", []):
        parents = [ids[i] for i in tuple(_get(d, "derived_from", default=()) or ()) if i in ids]
        out.extend(_qft_design_findings(rig, d, parents))
    return out

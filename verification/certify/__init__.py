"""Certified worst cases over the continuous valve box: a proved interval [lower, upper] per metric.

For a frequency-domain requirement, :func:`certify` returns a :class:`Certificate`: an interval
that provably contains the worst value of the metric over the CONTINUOUS box of Eq. 7 (every
K_qi, omega_n, zeta in range) and every frequency of the check's band, at most ``tolerance``
wide, and the verdict it decides (the side of the interval that matters must meet the criterion;
an interval straddling the limit fails, with the reason).

    stability            zero exclusion on the line Re s = sigma (``stability``)
    m_circle_peak        \\
    tracking_envelope     | value sets of z = 1/L on parameter cells x frequency segments,
    gain_margin           | branch and bound (``bnb``, ``frequency``)
    phase_margin         /
    bandwidth            value sets of R = (1 + 1/L)/(1 + 1/L(0)) (|T|/|T(0)| = |F|/|F(0)|/|R|) on the same
                         nodes: every member stays at or above the level below the proved end (``bandwidth``)
    steady_state_error   exact: T(0) depends on K_qi only, monotonically
    qft_nominal_design   parameter-free (one nominal loop, no box to cover): decided exactly, the value
                         re-evaluated in arb ball arithmetic (``exact``); ``kind`` "exact"
    overshoot            \\ step-response difference |y_p - k y_c| <= (1/pi) int |E(jw)| dw over
    settling_time        / each cell, from the same value sets; exact centre values (``timedomain``)

``lower`` (``upper`` for the margins and the bandwidth) is a value the metric attains at an evaluated point of the
box; the other end is the proof.  Anything the machinery cannot cover -- a rig whose loop does not
factor as ``structure`` requires, a loop the box destabilises, a node budget spent before the
tolerance is met, a simulation metric -- gives ``certified: false`` with the reason, never a
bound it has not proved.  Proofs are exact in real arithmetic; floating-point evaluation is
covered by the error analysis of ``rounding`` (frequency domain) and ``step_bounds`` (time domain),
with the roots of the fixed polynomials certified in arb ball arithmetic (docs/certificates.md).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dlsq.verification.catalog import all_checks
from dlsq.verification.certify import bandwidth, bnb, exact, frequency, rounding, stability, timedomain
from dlsq.verification.certify.structure import NotCertifiable, loop_structure, tail_bound

__all__ = ["Certificate", "certify", "check_consistent", "inconsistent", "INCONSISTENT", "CERTIFIABLE",
           "DEFAULT_TOLERANCE", "MAX_NODES", "NotCertifiable", "EXACT", "KINDS"]

#: Default width of a certified interval, in the metric's unit.
DEFAULT_TOLERANCE = 0.05
#: Node budget of one branch and bound (cells x frequency segments): a cap on the cost, not part of
#: the proof (the lead-compensated rig with the paper box widened 1.5x needs ~490,000 nodes for the
#: M-circle peak and ~560,000 for the tracking envelope, ~3 s each; the default rig < 130,000)
MAX_NODES = 2_000_000
#: Checks that can be certified: those whose declaration names a certifier (``register(certifier=)``).
CERTIFIABLE = tuple(name for name, spec in all_checks().items() if spec.certifier)
#: Parameter-free checks decided exactly (``exact``): one value of the rig, no box to cover; their
#: declaration names an exact procedure (``exact.METHOD``) as certifier.
EXACT = tuple(name for name, spec in all_checks().items() if spec.certifier in exact.METHOD)
#: A certificate's ``kind``: "box" (the worst over the continuous box) or "exact" (parameter-free)
KINDS = ("box", "exact")

#: how floating point is covered: the error analysis of ``rounding`` (frequency domain) and of
#: ``step_bounds``/``timedomain`` (time domain), both with arb-certified roots (docs/certificates.md)
_FP = ("; floating point: arb-certified roots of the fixed polynomials + the tested rounding analysis "
       "of docs/certificates.md (no outward-rounded interval arithmetic)")

_METHOD = {
    "stability": "zero exclusion of 1 + 1/L on Re s = sigma over value-set polygons of parameter cells" + _FP,
    "m_circle_peak": "value-set polygons of 1/L on parameter cells x frequency segments, branch and bound" + _FP,
    "tracking_envelope": "value-set polygons of 1/L on parameter cells x frequency segments, branch and bound" + _FP,
    "gain_margin": "value-set polygons of 1/L meeting the negative real axis, branch and bound" + _FP,
    "phase_margin": "value-set polygons of 1/L meeting the unit circle, branch and bound" + _FP,
    "bandwidth": ("value-set polygons of (1 + 1/L)/(1 + 1/L(0)) on parameter cells x frequency segments: "
                  "|T|/|T(0)| proved at or above the level below the lower end, branch and bound; the upper end "
                  "is the exact metric at an evaluated member, confirmed below the level beyond rounding just "
                  "past it" + _FP),
    "steady_state_error": "exact: T(0) is monotone in K_qi (endpoints of its range)" + _FP,
    "overshoot": ("step-response difference bound (1/pi) int |E(jw)| dw over value-set polygons of parameter "
                  "cells x frequency segments + exact centre overshoot, branch and bound; floating point with "
                  "the rounding allowance of docs/certificates.md (arb-certified roots, tested error analysis)"),
    "settling_time": ("step-response difference bound (1/pi) int |E(jw)| dw over value-set polygons of "
                      "parameter cells x frequency segments + exact centre settling time in the shrunk band, "
                      "branch and bound; floating point with the rounding allowance of docs/certificates.md "
                      "(arb-certified roots, tested error analysis)"),
    **exact.METHOD,
}


@dataclass(frozen=True)
class Certificate:
    certified: bool
    method: str
    lower: float | None = None
    upper: float | None = None
    tolerance: float = DEFAULT_TOLERANCE
    cells: int = 0                    # parameter cells of the final partition
    nodes: int = 0                    # cell x frequency-segment nodes bounded
    band_rad_s: tuple | None = None
    verdict: str | None = None        # "pass" | "fail" decided by the proved worst side
    reason: str = ""
    worst_sample: tuple | None = None  # internal units, where the attained end was found
    partition: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 2)), repr=False, compare=False)
    kind: str = "box"                 # one of KINDS

    def to_json(self) -> dict:
        """The ``certificate`` entry of results.json (without the partition itself)."""
        return {"method": self.method, "lower": self.lower, "upper": self.upper,
                "tolerance": self.tolerance, "cells": self.cells, "nodes": self.nodes,
                "band_rad_s": list(self.band_rad_s) if self.band_rad_s else None,
                "verdict": self.verdict, "reason": self.reason,
                "worst_sample": list(self.worst_sample) if self.worst_sample is not None else None,
                "kind": self.kind}


def _refuse(method: str, reason: str, tol: float, kind: str = "box") -> Certificate:
    return Certificate(False, method, tolerance=tol, reason=reason, kind=kind)


#: Start of the reason of a certificate refused because something evaluated contradicts it.
INCONSISTENT = "inconsistent certificate refused"


def inconsistent(method: str, why: str, tol: float, nodes: int = 0) -> Certificate:
    """A refused certificate whose proof is contradicted by an evaluated value (a wrong proof)."""
    return Certificate(False, method, tolerance=tol, nodes=nodes, reason=f"{INCONSISTENT}: {why}")


def check_consistent(cert: Certificate, values, sense: str, what: str = "a sampled value") -> Certificate:
    """``cert``, or its refusal if any of ``values`` (valid values of the requirement evaluated in
    the run: samples, the searched point) lies outside the proved interval beyond rounding.

    The worst value w over the box is proved to lie in [lower, upper]; every evaluated value v is
    a value of the metric at a point of the box, so v <= w <= upper for a supremum ("max") and
    v >= w >= lower for an infimum ("min").  A value beyond that end means the proof is wrong."""
    if not cert.certified or cert.lower is None or cert.upper is None:
        return cert
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not v.size:
        return cert
    if sense == "min":
        k = int(np.argmin(v))
        bad = v[k] < cert.lower - 1e-9 * max(1.0, abs(cert.lower))
    else:
        k = int(np.argmax(v))
        bad = v[k] > cert.upper + 1e-9 * max(1.0, abs(cert.upper))
    if not bad:
        return cert
    return inconsistent(cert.method, f"{what} {v[k]:.9g} lies outside the proved interval "
                                     f"[{cert.lower:.9g}, {cert.upper:.9g}]", cert.tolerance, cert.nodes)


def _decide(lower, upper, criterion, sense) -> tuple[str, str]:
    """Verdict from the proved interval: the worst side must meet the criterion."""
    if criterion is None:
        return "pass", "informative requirement: no limit"
    worst, best = (upper, lower) if sense == "max" else (lower, upper)
    if bool(criterion.holds([worst])[0]):
        return "pass", f"the proved worst side {worst:.6g} meets {criterion.text()}"
    if not bool(criterion.holds([best])[0]):
        return "fail", f"every value in the proved interval violates {criterion.text()}"
    return "fail", (f"the proved interval [{lower:.6g}, {upper:.6g}] straddles the limit {criterion.text()}: "
                    "the worst case may violate it")


#: Tail handling of the unbounded band: |1/L| >= TAIL_Z beyond the last segment (<= -40 dB for the
#: M-circle quantity, >= 40 dB for the gain margin, no gain crossing).
TAIL_Z = 100.0


def _band(spec, name: str, options: dict, st, box) -> tuple[float, float, float]:
    """(0, w_end, Z): the band of the metric as segments [0, w_end] and, for the metrics defined
    over all frequencies, a proved bound |1/L| >= Z beyond w_end (Z = inf for a finite band)."""
    if name == "tracking_envelope":
        opts = {k: o.default for k, o in spec.options.items()}
        opts.update(options or {})
        hi = 2 * np.pi * float(opts["band_hz"])
        if not hi > 0:
            raise NotCertifiable(f"band [0, {hi}] rad/s is empty")
        return 0.0, hi, np.inf
    roots = np.abs(st.k.roots)
    w = max(1e5, 10.0 * float(roots.max()) if roots.size else 0.0, 10.0 * box.high_array[1])
    for _ in range(6):
        # the LAPACK roots behind the bound: each factor moves by <= eps_K |r| / (w - |r|) < eps_K / 9
        # (w >= 10 |r|), < 1e-9 over <= 40 factors (``rounding``)
        rounding.k_allowance(st, 0.0)
        z = tail_bound(st, box, w) * (1.0 - 1e-9)
        if z >= TAIL_Z:
            return 0.0, w, z
        w *= 10.0
    raise NotCertifiable("no frequency beyond which |1/L| is proved large (L not strictly proper?): "
                         "the tail of the band is not covered")


def box_cells(box) -> np.ndarray:
    return np.stack([box.low_array, box.high_array], axis=1)


def _stability(st, rig, tol, max_nodes, incumbent):
    res = stability.spectral_abscissa(st, rig, tol=tol, max_nodes=max_nodes, incumbent=incumbent)
    return res


def _steady_state(st, rig, tol):
    with np.errstate(divide="ignore", invalid="ignore"):
        g0 = complex(st.g(np.array([0j]))[0])
        f0 = complex(st.prefilter(np.array([0j]))[0]) if st.prefilter is not None else 1.0
    if not (np.isfinite(g0) and np.isfinite(f0)):
        raise NotCertifiable("K(0) or F(0) is singular")
    ks = np.array([rig.box.low_array[0], rig.box.high_array[0]])
    t0 = f0 / (1.0 + g0 / ks)
    vals = 100.0 * np.abs(1.0 - t0)
    k = int(np.argmax(vals))
    x = rig.box.low_array.copy()
    x[0] = ks[k]
    # rounding: G(0) and F(0) carry their certified roots' eps (x2 for a quotient) and 4 u per factor;
    # the few operations after that add 10 u (``rounding``)
    n = st.k.roots.size + (st.prefilter.roots.size if st.prefilter is not None else 0)
    rel = (2.0 * rounding.k_allowance(st, 0.0) + 2.0 * rounding.tf_allowance(st, "prefilter")
           + (4.0 * n + 10.0) * rounding.UNIT)
    rel *= 1.0 + abs(g0 / ks[k]) / abs(1.0 + g0 / ks[k])
    half = 100.0 * abs(t0[k]) * rel * 2.0 + rounding.UNIT * 100.0 * float(vals[k])
    return float(vals[k]) - half, float(vals[k]) + half, x


def certify(rig, spec, *, target: str, options: dict | None = None, criterion=None,
            tolerance: float | None = None, max_nodes: int | None = None, incumbent=None,
            refine: int = 1, points: int | None = None) -> Certificate:
    """Certificate of the check ``spec`` (a registry CheckSpec) on ``rig``; never raises.

    ``tolerance`` None: DEFAULT_TOLERANCE (0.1 percentage point for the overshoot, SETTLING_RTOL x
    the attained worst value for the settling time: ``timedomain``); ``max_nodes`` None: MAX_NODES
    (``timedomain.MAX_NODES`` for the step metrics).

    ``incumbent`` = (value, sample (3,), frequency or None): an attained worst value known
    beforehand (the engine's sampled/searched worst case), used as the starting best value.
    An interval that straddles the limit is refined ``refine`` times with a 5x smaller tolerance;
    if it still straddles, the certificate's verdict is "fail" with that reason.

    ``points``: the scope's point count; a check of :data:`EXACT` is decided exactly on one point
    only (``incumbent``'s sample, else the nominal; ``exact.certificate``), else refused."""
    if spec.name in EXACT:
        return exact.certificate(rig, spec, options, criterion, incumbent, points)
    timed = spec.name in timedomain.METRICS
    if tolerance is None and not timed:
        tolerance = DEFAULT_TOLERANCE
    if max_nodes is None:
        max_nodes = timedomain.MAX_NODES if timed else MAX_NODES
    cert = _certify(rig, spec, target=target, options=options, criterion=criterion, tolerance=tolerance,
                    max_nodes=max_nodes, incumbent=incumbent)
    for _ in range(refine):
        if not (cert.certified and "straddles" in cert.reason):
            break
        finer = _certify(rig, spec, target=target, options=options, criterion=criterion,
                         tolerance=cert.tolerance / 5.0, max_nodes=max_nodes, incumbent=incumbent)
        if not finer.certified:
            break
        cert = finer
    return cert


def _certify(rig, spec, *, target, options, criterion, tolerance, max_nodes, incumbent) -> Certificate:
    name = spec.name
    method = _METHOD.get(name, "")
    if name not in CERTIFIABLE:
        kind = getattr(spec, "kind", "")
        why = ("aircraft-integrated (nonlinear) simulation: no transfer-function structure to bound; "
               "sampling and search evidence only" if kind == "simulation"
               else f"no certificate procedure for the check {name!r}")
        return _refuse("none", why, tolerance)
    try:
        st = loop_structure(rig)
        # the bandwidth's tolerance is in Hz and only stability itself is needed: the default line
        stab = _stability(st, rig, DEFAULT_TOLERANCE if name in timedomain.METRICS or name == "bandwidth"
                          else tolerance, max_nodes,
                          incumbent if name == "stability" else None)
        if name == "stability":
            verdict, why = _decide(stab.lower, stab.upper, criterion, "max")
            return Certificate(True, method, stab.lower, stab.upper, tolerance, len(stab.leaves), stab.nodes,
                               None, verdict, why + f"; zero exclusion proved on Re s = {stab.line:.6g} rad/s",
                               tuple(stab.best_x), stab.leaves)
        if stab.upper >= 0:
            return _refuse(method, f"closed-loop stability over the box not proved (spectral abscissa up to "
                                   f"{stab.upper:.4g} rad/s): the metric is undefined where the loop is unstable",
                           tolerance)
        if name == "steady_state_error":
            lo, hi, x = _steady_state(st, rig, tolerance)
            verdict, why = _decide(lo, hi, criterion, "max")
            return Certificate(True, method, lo, hi, tolerance, 1, 2, (0.0, 0.0), verdict, why, tuple(x),
                               box_cells(rig.box)[None])
        if name == "bandwidth":
            return _bandwidth(st, rig, spec, target, options, criterion, tolerance, max_nodes, incumbent)
        if name in timedomain.METRICS:
            return _time_domain(st, rig, spec, name, options, criterion, tolerance, max_nodes, incumbent, stab.upper)
        return _frequency(st, rig, spec, name, options, criterion, tolerance, max_nodes, incumbent)
    except NotCertifiable as exc:
        return _refuse(method, str(exc), _tol_shown(name, tolerance))
    except Exception as exc:  # a proof that crashes proves nothing: say so, keep the qualification going
        return _refuse(method, f"certificate not computed: {type(exc).__name__}: {exc}",
                       _tol_shown(name, tolerance))


def _tol_shown(name, tolerance):
    """The tolerance a refusal reports (None: the settling time's is relative to a value not reached)."""
    if tolerance is not None:
        return tolerance
    return timedomain.DEFAULT_TOLERANCE if name == "overshoot" else None


def _time_domain(st, rig, spec, name, options, criterion, tol, max_nodes, incumbent, abscissa) -> Certificate:
    """overshoot / settling_time (``timedomain``), with the consistency check against the sampled
    worst value: a sampled value above the proved upper end refutes the proof (refused)."""
    method = _METHOD[name]
    res = timedomain.certify_step(rig, st, spec, name, options, tol=tol, max_nodes=max_nodes, incumbent=incumbent,
                                  abscissa=abscissa)
    x = tuple(res.best_x) if res.best_x is not None else None
    if not (np.isfinite(res.upper) and np.isfinite(res.lower)):
        return Certificate(False, method, None, None, res.tolerance if np.isfinite(res.tolerance) else None,
                           res.cells, res.nodes, res.band, None,
                           f"node budget ({max_nodes}) spent while part of the box has no finite bound "
                           "(the value-set cover reaches the critical point, or the shrunk band vanishes)",
                           x, res.leaves)
    if not res.complete or not res.upper - res.lower <= res.tolerance * (1 + 1e-9):
        why = (f"node budget ({max_nodes}) spent before the interval reached the tolerance"
               if not res.complete else "the interval is wider than the tolerance")
        return Certificate(False, method, res.lower, res.upper, res.tolerance, res.cells, res.nodes, res.band, None,
                           f"{why}: [{res.lower:.6g}, {res.upper:.6g}] is proved but {res.upper - res.lower:.3g} wide",
                           x, res.leaves)
    verdict, why = _decide(res.lower, res.upper, criterion, "max")
    cert = Certificate(True, method, res.lower, res.upper, res.tolerance, res.cells, res.nodes, res.band, verdict,
                       why + res.note, x, res.leaves)
    if incumbent is not None and incumbent[0] is not None:
        cert = check_consistent(cert, [float(incumbent[0])], "max", "the sampled worst value")
    return cert


def _frequency(st, rig, spec, name, options, criterion, tol, max_nodes, incumbent) -> Certificate:
    sense, _ = frequency.METRICS[name]
    method = _METHOD[name]
    lo_w, hi_w, tail = _band(spec, name, options, st, rig.box)
    if name == "tracking_envelope" and (st.lower_bound is None or st.upper_bound is None):
        raise NotCertifiable("the rig has no tracking bounds")
    sign = 1.0 if sense == "max" else -1.0
    inc = None
    if incumbent is not None and incumbent[0] is not None and np.isfinite(incumbent[0]):
        inc = (sign * float(incumbent[0]), np.asarray(incumbent[1], float), incumbent[2])
    nodes = bnb.initial_nodes(rig.box.low_array, rig.box.high_array, lo_w, hi_w)
    res = bnb.maximise(frequency.evaluator(st, name), nodes, tol=tol, max_nodes=max_nodes, incumbent=inc)
    if res.contradiction:
        return inconsistent(method, res.contradiction, tol, res.nodes)
    if not np.isfinite(res.upper) and res.upper > 0:
        raise NotCertifiable(f"the bound is infinite on part of the box and band after {res.nodes} nodes "
                             "(the cover reaches the critical point)")
    if res.upper == -np.inf and not np.isfinite(res.lower):
        raise NotCertifiable("no crossing anywhere in the box and band: the metric is +inf (no margin "
                             "to bound) for every valve")
    lower, upper = (res.lower, res.upper) if sense == "max" else (-res.upper, -res.lower)
    # beyond the last segment: |1/L| >= tail
    if name == "m_circle_peak":
        upper = max(upper, -20.0 * np.log10(tail - 1.0))
    elif name == "gain_margin":
        lower = min(lower, 20.0 * np.log10(tail))
    # the conversions to dB / degrees after the node bounds: both ends moved outward (``rounding``)
    lower, upper = rounding.outward(lower, False), rounding.outward(upper, True)
    band = (lo_w, hi_w if not np.isfinite(tail) else np.inf)
    x = tuple(res.best_x) if res.best_x is not None else None
    if lower > upper + 1e-9 * max(1.0, abs(upper)):
        attained = upper if sense == "min" else lower
        proved = lower if sense == "min" else upper
        return inconsistent(method, f"the worst value attained {attained:.9g} (sampled, searched or at a node "
                                    f"centre) lies beyond the proved bound {proved:.9g}", tol, res.nodes)
    if not res.complete or upper - lower > tol * (1 + 1e-9):
        why = (f"node budget ({max_nodes}) spent before the interval reached the tolerance"
               if not res.complete else "the tail bound beyond the last segment is wider than the tolerance")
        return Certificate(False, method, lower, upper, tol, len(res.leaves), res.nodes, band, None,
                           f"{why}: [{lower:.6g}, {upper:.6g}] is proved but {upper - lower:.3g} wide", x,
                           res.leaves)
    verdict, why = _decide(lower, upper, criterion, sense)
    return Certificate(True, method, lower, upper, tol, len(res.leaves), res.nodes, band, verdict,
                       why, x, res.leaves)


def _bandwidth(st, rig, spec, target, options, criterion, tol, max_nodes, incumbent) -> Certificate:
    """The smallest -drop_db bandwidth (Hz) over the box (``bandwidth``): lower proved, upper attained."""
    method = _METHOD["bandwidth"]
    res = bandwidth.certify_bandwidth(st, rig, spec, options, tol=tol, max_nodes=max_nodes, incumbent=incumbent,
                                      target=target)
    if res.contradiction:
        return inconsistent(method, res.contradiction, tol, res.nodes)
    x = tuple(res.best_x) if res.best_x is not None else None
    if res.lower > res.upper + 1e-9 * max(1.0, abs(res.upper)):
        return inconsistent(method, f"the bandwidth attained {res.upper:.9g} Hz (sampled, searched or at a node "
                                    f"centre) lies below the proved bound {res.lower:.9g} Hz", tol, res.nodes)
    if not res.complete or res.upper - res.lower > tol * (1 + 1e-9):
        why = (f"node budget ({max_nodes}) spent before the interval reached the tolerance"
               if not res.complete else "the interval is wider than the tolerance")
        return Certificate(False, method, res.lower, res.upper, tol, len(res.leaves), res.nodes, res.band, None,
                           f"{why}: [{res.lower:.6g}, {res.upper:.6g}] Hz is proved but {res.upper - res.lower:.3g} "
                           "wide (a node where |T| comes within the bounds' resolution of the level without "
                           "falling below it -- a tangency below the attained end -- is never cleared, whatever "
                           "the budget)",
                           x, res.leaves)
    verdict, why = _decide(res.lower, res.upper, criterion, "min")
    return Certificate(True, method, res.lower, res.upper, tol, len(res.leaves), res.nodes, res.band, verdict,
                       why, x, res.leaves)

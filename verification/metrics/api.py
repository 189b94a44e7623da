"""``evaluate(metric, open_loop=(num, den), prefilter=..., ...)``: exact metrics of any loop batch.

Input: coefficients in descending powers of s (rad/s); 1-D arrays are one loop, 2-D (n, k) arrays
a batch (rows may carry leading zeros; a single row broadcasts against a batch).  The loop is
unity feedback around L = num/den with the pre-filter F (1 when omitted): T = F L/(1+L), closed-loop
poles = roots of den + num (unreduced) and of den F.

Stability gate.  A closed-loop pole p is *marginal* if |Re p| <= ``MARGINAL_TOLERANCE`` |p|; a pole at the origin
(the polynomial's constant coefficient exactly zero) is exactly 0, so marginal.  A loop with a pole in the open
right half-plane or a marginal pole is not stable: ``stability`` is then invalid for a marginal
loop (value max Re p, which may be -3e-16) and every other metric is invalid for both.  A static
closed loop (no poles) is stable with ``stability`` -inf.

Refused loops (``screen.refusals``).  A loop with a non-finite coefficient (in its row of L or F), a
zero denominator, an improper L (deg num > deg den), an ill-posed feedback (deg(den + num) < deg den:
L(inf) = -1 exactly) or an improper pre-filter is invalid for every metric, with the reason (naming
the row for a non-finite one), and nothing of it is computed; the other rows are evaluated as if
it were absent.

A loop whose metric raises (``ValueError``, ``ArithmeticError``, ``LinAlgError``) is invalid with
the error as its reason: its chunk is re-evaluated one row at a time, the other rows unaffected.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dlsq.models.loop import Loops, feedback_loops
from dlsq.verification.cache import shared
from dlsq.verification.metrics import frequency, step_metrics
from dlsq.verification.metrics.polynomials import as_rows, degrees
from dlsq.verification.metrics.roots import batch_roots, pole_text, refine_clusters, rightmost, roots_rows
from dlsq.verification.metrics.screen import refusals
from dlsq.verification.metrics.step_response import modal_step
from dlsq.verification.registry import Domain, Option

__all__ = ["Result", "evaluate", "METRICS", "UNITS", "OPTIONS", "MARGINAL_TOLERANCE", "CHUNK_ROWS", "closed_loop_poles",
           "stability_gate"]

#: relative distance from the jw axis within which a closed-loop pole is marginal (not stable)
MARGINAL_TOLERANCE = 1e-9
#: rows evaluated together (bounds memory; larger chunks amortise per-call overhead)
CHUNK_ROWS = 2000

UNITS = {"stability": "rad/s", "bandwidth": "Hz", "steady_state_error": "%", "gain_margin": "dB",
         "phase_margin": "deg", "m_circle_peak": "dB", "overshoot": "%", "settling_time": "s",
         "tracking_envelope": "dB"}
METRICS = tuple(UNITS)
#: Each metric's options: name, type, default, meaning and domain -- the one declaration, which the
#: checks backed by a metric take theirs from (``checks.adapter.metric_check``).
OPTIONS = {
    "bandwidth": {"drop_db": Option(float, 3.0, "drop below |T(0)| that defines the bandwidth, dB",
                                    domain=Domain(gt=0))},
    "overshoot": {"reference": Option(str, "final_value", "what the peak is compared with: the final value T(0) "
                                      "or the unit command 1.0", choices=("final_value", "command"))},
    "settling_time": {"band_percent": Option(float, 2.0, "settling band about the final value, % of T(0)",
                                             domain=Domain(gt=0, lt=100), per_loop=True)},
    "tracking_envelope": {"band_hz": Option(float, 200.0, "upper end of the band where T must lie within "
                                            "T_L..T_U, Hz", domain=Domain(gt=0))},
}
_OPTIONS = {m: {k: o.default for k, o in opts.items()} for m, opts in OPTIONS.items()}


def _option_problem(metric: str, name: str, value) -> str | None:
    """Why ``value`` is not a value of the option ``name`` of ``metric`` (None: it is)."""
    opt = OPTIONS[metric][name]
    if opt.choices is not None:
        return None if value in opt.choices else f"expected one of {', '.join(map(repr, opt.choices))}"
    if opt.type in (int, float) and (isinstance(value, bool) or not isinstance(value, (int, float, np.number))):
        return f"expected a number, {opt.domain.text(name) if opt.domain else ''}".rstrip(", ")
    return opt.problem(name, value)


@dataclass(frozen=True)
class Result:
    """Per-loop metric values; every array has length n (the number of loops)."""

    metric: str
    unit: str
    value: np.ndarray          # float, in ``unit``; +inf where the metric is unbounded
    valid: np.ndarray          # bool: False where undefined (unstable or marginal closed loop, ...)
    at: np.ndarray             # rad/s (frequency metrics) or s (step metrics) of the worst point; NaN if none
    reason: tuple = ()         # per loop: why it is invalid (None where valid)
    extra: dict = field(default_factory=dict)    # further per-loop arrays (evidence)

    def __len__(self) -> int:
        return self.value.shape[0]


def closed_loop_poles(lp: Loops, pre_den) -> np.ndarray:
    """Poles of T: roots of char = den L + num L and of den F, (n, d) complex (NaN padding)."""
    # the plain roots of char are also the modal sample points of the frequency metrics (batch_roots)
    roots = _exact_origin(lp.char_poly, refine_clusters(lp.char_poly, batch_roots(lp.char_poly),
                                                        parts=(lp.open_den, lp.open_num)))
    if pre_den is not None and degrees(as_rows(pre_den)).max() > 0:
        fp = _exact_origin(as_rows(pre_den), refine_clusters(as_rows(pre_den), roots_rows(as_rows(pre_den))))
        fp = np.broadcast_to(fp, (roots.shape[0], fp.shape[1]))
        roots = np.concatenate([roots, fp], axis=1)
    return roots


def _exact_origin(poly, roots: np.ndarray) -> np.ndarray:
    """``roots`` with the m smallest set to exactly 0 in every row whose polynomial ends in m zero
    coefficients (a pole at the origin is decided exactly from the coefficients, never from the
    modulus of a computed root)."""
    p = as_rows(poly)
    nz = p != 0.0
    zeros = np.where(nz.any(axis=1), np.argmax(nz[:, ::-1], axis=1), 0)      # trailing zero coefficients
    zeros = np.broadcast_to(zeros, (roots.shape[0],))
    if not zeros.any():
        return roots
    out = np.array(roots, copy=True)
    for i in np.flatnonzero(zeros):
        mag = np.where(np.isfinite(out[i]), np.abs(out[i]), np.inf)
        out[i, np.argsort(mag, kind="stable")[:zeros[i]]] = 0.0
    return out


def stability_gate(poles: np.ndarray):
    """(rightmost pole (n,), stable (n,), marginal (n,), reasons list)."""
    with np.errstate(invalid="ignore"):
        mag = np.abs(poles)
        near = np.abs(poles.real) <= MARGINAL_TOLERANCE * mag      # a pole at the origin is exactly 0
        marginal = np.any(near & np.isfinite(mag), axis=1)
    p = rightmost(poles)
    re = np.where(np.isnan(p.real), -np.inf, p.real)
    stable = (re < 0) & ~marginal
    reasons = []
    for i in range(p.size):
        if marginal[i]:
            q = poles[i][np.argmax(np.where(near[i] & np.isfinite(mag[i]), 1, 0))]
            reasons.append(f"closed loop marginal: pole {pole_text(q)} on the jw axis (within "
                           f"{MARGINAL_TOLERANCE:g} relative)")
        elif not stable[i]:
            reasons.append(f"closed loop unstable: rightmost pole {pole_text(p[i])}")
        else:
            reasons.append(None)
    return p, stable, marginal, reasons


def _pair(x, name, *, finite=False):
    """(num, den) rows of the pair ``x``; ``finite``: non-finite coefficients or a zero den row are a
    ``ValueError`` (the bounds T_L, T_U, a specification common to every loop) -- for the loop and
    the pre-filter they make the loops that use them invalid instead (``screen.refusals``)."""
    if x is None:
        return None
    try:
        num, den = x
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (num, den) pair of coefficient arrays") from None
    num, den = as_rows(num), as_rows(den)
    if finite:
        for label, a in (("num", num), ("den", den)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} {label} has non-finite coefficients")
        if np.any(degrees(den) < 0):
            raise ValueError(f"{name} den has a zero row")
    return num, den


def _take(a, rows):
    """The rows ``rows`` of a batch ``a`` (None, or a single row used for every loop, unchanged)."""
    return a if a is None or a.shape[0] == 1 else a[rows]


def _chunk(metric, lp, fd, lower, upper, opts, fn=None):
    pre_den = fd
    fn_rows = as_rows(fn) if fn is not None else np.ones((1, 1))
    n = lp.char_poly.shape[0]
    # computed once per loop batch in a qualification run, shared read-only by every metric
    poles = shared("closed_loop_poles", None, (lp.char_poly, fd, lp.open_den, lp.open_num),
                   lambda: closed_loop_poles(lp, fd))
    p, stable, marginal, reasons = stability_gate(poles)
    expected = np.maximum(degrees(lp.char_poly), 0)
    if fd is not None:
        expected = expected + np.maximum(degrees(as_rows(fd)), 0)
    failed = np.sum(np.isfinite(poles), axis=1) < expected
    for i in np.flatnonzero(failed):
        reasons[i] = "closed-loop poles could not be computed (the scaled coefficients overflow)"
    stable = stable & ~failed
    marginal = marginal | failed
    if metric == "stability":
        valid = ~marginal
        # a static closed loop has no poles: the max over the empty set, -inf (stable)
        static = degrees(lp.char_poly) <= 0
        if pre_den is not None:
            static &= degrees(as_rows(pre_den)) <= 0
        value = np.where(static, -np.inf, p.real)
        at = np.where(static, np.nan, np.abs(p.imag))
        return value, valid, at, reasons if marginal.any() else [None] * n, {"rightmost_pole": p}
    if metric in ("overshoot", "settling_time"):
        tn, td = lp.closed_num, lp.closed_den
        improper = degrees(tn) > degrees(td)
        ok = stable & ~improper
        for i in np.flatnonzero(stable & improper):
            reasons[i] = "T is improper: no step response"
        num = np.where(improper[:, None], 0.0, tn) if tn.shape[1] <= td.shape[1] else tn[:, -td.shape[1]:]
        ms = shared("modal_step", None, (num, td), lambda: modal_step(num, td, poles))   # overshoot + settling
        zero = ms.final_value == 0
        for i in np.flatnonzero(ok & zero):
            reasons[i] = "T(0) = 0: no final value to measure from"
        rows = np.flatnonzero(ok & ~zero)
        valid = np.zeros(n, dtype=bool)
        valid[rows] = True
        if metric == "overshoot":
            value, at, peak, refused = step_metrics.overshoot(ms, rows, reference=opts["reference"])
            extra = {"peak_value": peak, "final_value": ms.final_value, "peak_time_s": at}
        else:
            value, refused = step_metrics.settling_time(
                ms, rows, band_fraction=np.asarray(opts["band_percent"], dtype=float) / 100.0)
            at, extra = value.copy(), {"final_value": ms.final_value}
        for i, why in refused.items():
            valid[i] = False
            reasons[i] = why
        return value, valid, at, reasons, extra
    if metric == "tracking_envelope":
        value, at, ok, own, extra = frequency.tracking_envelope(lp, lower, upper, band_hz=float(opts["band_hz"]),
                                                                prefilter=None if fd is None else (fn_rows, fd))
    elif metric == "bandwidth":
        value, at, ok, own, extra = frequency.bandwidth(lp, drop_db=float(opts["drop_db"]))
    else:
        value, at, ok, own, extra = getattr(frequency, metric)(lp)
    merged = [r if r is not None else o for r, o in zip(reasons, own)]
    return value, stable & ok, at, merged, extra


def evaluate(metric: str, *, open_loop, prefilter=None, lower=None, upper=None, **options) -> Result:
    """The metric ``metric`` (a registered check name, see ``METRICS``) of every loop (module docstring).

    Options (``OPTIONS``, each with its domain; a value outside it is a ``ValueError``): ``drop_db``
    (bandwidth, 3 dB, > 0), ``reference`` ("final_value" | "command", overshoot), ``band_percent``
    (settling_time, 2 %, 0 < band_percent < 100; also one value per loop, a 1-D array of length n),
    ``band_hz`` (tracking_envelope, 200 Hz, > 0; also
    needs ``lower`` and ``upper`` = (num, den) of T_L and T_U).
    """
    if metric not in UNITS:
        raise ValueError(f"unknown metric {metric!r}; expected one of {', '.join(METRICS)}")
    opts = dict(_OPTIONS.get(metric, {}))
    bad = sorted(set(options) - set(opts))
    if bad:
        raise ValueError(f"{metric}: unknown option(s) {', '.join(bad)}; expected {sorted(opts) or 'none'}")
    opts.update(options)
    per_loop = []
    for k in sorted(options):
        v = options[k]
        each = OPTIONS[metric][k].per_loop_values(v)       # one value per loop (a per_loop option)
        if each is not None:
            v = np.asarray(v, dtype=float)
            bad_v = next((float(x) for x in each if _option_problem(metric, k, float(x))), None)
            if bad_v is not None:
                raise ValueError(f"{metric}: option {k} (one per loop) has the value {bad_v!r} outside its domain "
                                 f"({_option_problem(metric, k, bad_v)})")
            opts[k] = v
            per_loop.append(k)
            continue
        why = _option_problem(metric, k, v)
        if why:   # an empty or meaningless evaluation domain is an error, never a pass
            raise ValueError(f"{metric}: option {k}={options[k]!r} outside its domain ({why})")
    num, den = _pair(open_loop, "open_loop")
    pre = _pair(prefilter, "prefilter")
    fn, fd = (None, None) if pre is None else pre
    if metric == "tracking_envelope":
        if lower is None or upper is None:
            raise ValueError("tracking_envelope needs lower=(num, den) and upper=(num, den)")
        lower, upper = _pair(lower, "lower", finite=True), _pair(upper, "upper", finite=True)
    n = max(num.shape[0], den.shape[0])
    if pre is not None and max(fn.shape[0], fd.shape[0]) not in (1, n):
        raise ValueError(f"prefilter has {max(fn.shape[0], fd.shape[0])} rows for {n} loops (one row, or one per loop)")
    num = np.broadcast_to(num, (n, num.shape[1]))
    den = np.broadcast_to(den, (n, den.shape[1]))
    for k in per_loop:
        if opts[k].shape != (n,):
            raise ValueError(f"{metric}: option {k} has {opts[k].size} values for {n} loops "
                             "(one value, or one per loop)")
    refused = refusals(num, den, pre)                 # non-finite, improper, ill-posed: never computed
    keep = np.array([r is None for r in refused], dtype=bool)
    if keep.all():
        return _evaluate_rows(metric, num, den, fn, fd, lower, upper, opts, per_loop)
    kept = np.flatnonzero(keep)
    got = _evaluate_rows(metric, num[kept], den[kept], _take(fn, kept), _take(fd, kept), lower, upper,
                         _options_of(opts, per_loop, kept), per_loop)
    # the refused rows are appended (NaN values, no evidence, as a row that raised) and put back in place
    m = n - kept.size
    order = np.argsort(np.concatenate([kept, np.flatnonzero(~keep)]), kind="stable")
    reason = [*got.reason, *(r for r in refused if r is not None)]
    extra = {k: np.concatenate([np.asarray(v), np.full(m, np.nan)])[order] for k, v in got.extra.items()}
    return Result(metric, UNITS[metric], np.concatenate([got.value, np.full(m, np.nan)])[order],
                  np.concatenate([got.valid, np.zeros(m, dtype=bool)])[order],
                  np.concatenate([got.at, np.full(m, np.nan)])[order], tuple(reason[i] for i in order), extra)


def _evaluate_rows(metric, num, den, fn, fd, lower, upper, opts, per_loop) -> Result:
    """:func:`evaluate` of well-posed rows (n, k) in chunks of CHUNK_ROWS (a pre-filter of one row
    per loop sliced with them)."""
    n = num.shape[0]
    parts = []
    for a in range(0, n, CHUNK_ROWS):
        rows = slice(a, a + CHUNK_ROWS)
        parts.extend(_guarded(metric, num[rows], den[rows], _take(fn, rows), _take(fd, rows), lower, upper,
                              _options_of(opts, per_loop, rows), per_loop))
    value = np.concatenate([np.asarray(p[0], dtype=float) for p in parts]) if parts else np.zeros(0)
    valid = np.concatenate([np.asarray(p[1], dtype=bool) for p in parts]) if parts else np.zeros(0, dtype=bool)
    at = np.concatenate([np.asarray(p[2], dtype=float) for p in parts]) if parts else np.zeros(0)
    reason = tuple(r for p in parts for r in p[3])
    keys = [k for p in parts if p[4] is not None for k in p[4]]
    keys = list(dict.fromkeys(keys))
    extra = {k: np.concatenate([_extra_column(p, k) for p in parts]) for k in keys}
    return Result(metric, UNITS[metric], value, valid, at, reason, extra)


#: what a row that the method cannot handle raises (it is then invalid, with the message as reason)
_ROW_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError, OverflowError)


def _extra_column(part, key):
    if part[4] is not None and key in part[4]:
        return np.asarray(part[4][key])
    return np.full(len(part[0]), np.nan)            # a failed row: no evidence


def _options_of(opts: dict, per_loop, rows) -> dict:
    """``opts`` for the loops ``rows`` (a slice or an index array): the one-per-loop options (names
    ``per_loop``) sliced."""
    return dict(opts, **{k: opts[k][rows] for k in per_loop})


def _guarded(metric, num, den, fn, fd, lower, upper, opts, per_loop=()):
    """The chunk's parts; if the chunk raises, every row alone, and a row that still raises is
    invalid with the error as its reason: one awkward row never aborts the batch.  ``per_loop``:
    the options given one value per loop (sliced with the rows)."""
    try:
        return [_chunk(metric, feedback_loops(num, den, fn, fd), fd, lower, upper, opts, fn)]
    except _ROW_ERRORS:
        pass
    out = []
    for i in range(num.shape[0]):
        try:
            one = slice(i, i + 1)
            fi, fdi = _take(fn, one), _take(fd, one)
            out.append(_chunk(metric, feedback_loops(num[one], den[one], fi, fdi), fdi, lower, upper,
                              _options_of(opts, per_loop, one), fi))
        except _ROW_ERRORS as e:
            why = f"{metric} could not be computed for this loop: {type(e).__name__}: {e}"
            out.append((np.array([np.nan]), np.array([False]), np.array([np.nan]), [why], None))
    return out

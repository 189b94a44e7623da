"""Certified worst overshoot and settling time of the unit-step response over the continuous box.

Bound.  T_p = F/(1 + z_p) with z_p = gamma N_p(s) G(s), N_p = 1 + beta' s + alpha' s^2, G = 1/K
(``structure``; gamma = 1/K_qi, alpha' = 1/w_n^2, beta' = 2 zeta/w_n).  For a parameter cell with
centre c, a member p of the cell and k = T_p(0)/T_c(0) = q_c/q_p, q = 1 + gamma G(0), write

    y_p(t) = k y_c(t) + e(t),   e = L^-1[E],   E(s) = (T_p(s) - k T_c(s)) / s.

With the whole box proved stable (``stability``: every pole of T_p in Re s < 0) and L strictly
proper, E is a strictly proper (relative degree >= 2) rational function analytic on Re s >= 0
(s = 0 is removable: the numerator vanishes there), so e is a sum of decaying modes, continuous
with e(0) = lim s E(s) = 0, and by Fourier inversion, for EVERY t,

    |e(t)| <= (1/2 pi) int |E(jw)| dw = (1/pi) int_0^inf |E(jw)| dw  =: E_cell.

Exact algebra gives the numerator in a form whose factors vanish with the cell's width:

    E(s) = F(s) [Delta R(s) + G(s) (A + B s)] / ((1 + z_p(s)) (1 + z_c(s))),
    Delta = (gamma_p - gamma_c)/q_p,  R(s) = (G(0) - G(s))/s,
    A = gamma_c beta'_c - k gamma_p beta'_p,  B = gamma_c alpha'_c - k gamma_p alpha'_p.

With k gamma_p = q_c/(K_qi,p + G(0)) (monotone in K_qi) the ranges of Delta, A and B over the cell
are exact interval bounds; |1 + z| >= dist(-1, hull(P)) - r on a frequency segment is the value-set
cover of ``bnb.node_geometry`` (for p and for the centre, which lies in the cell); |F|, |G| are
bounded factor by factor (``structure.Factored``) and |R| <= min((|G(0)| + |G|_max)/w1,
max_[0,w2] |G| * B_[0,w2]) (|G'| <= |G| |d log K/ds|, integrated from 0).  Segments cover [0, W];
beyond W, |E| <= (|T_p| + k |T_c|)/w with |T| <= |F|/(|z| - 1) and |z| >= C w^rho (rho = the
relative degree of L), integrated in closed form (:func:`tail_integral`).

Consequences (s = sign T(0), constant over the box):

* overshoot (reference ``final_value``): max(sup_t s y_p, |T_p(0)|) = k max(sup_t s y_c, |T_c(0)|)
  +- E_cell, hence |OS_p - OS_c| <= 100 E_cell / min_cell |T_p(0)|; (``command``):
  sup y_p <= k sup y_c + E_cell, k in [k_min, k_max];
* overshoot, cells whose centre does not overshoot: the whole-curve bound
  100 max(0, sup_t [k s (y_c(t) - T_c(0)) + min(E_0, exp(sigma t) E_sigma)]) / min |T_p(0)|
  (:func:`curve_overshoot_bound`), which tends to 0 with the cell where the plain one cannot;
* settling time: |y_p - T_p(0)| > b |T_p(0)| implies |y_c - T_c(0)| > (b - E_cell/|T_p(0)|) |T_c(0)|,
  hence t_s,p <= t_s,c(b - E_cell / min_cell |T_p(0)|), the centre's settling time in a SHRUNK band;
  on a line Re s = sigma < 0, |e(t)| <= exp(sigma t) E_cell and t_s,p <= max(t*, t_s,c(b - exp(sigma t*)
  E_cell / min |T_p(0)|)) for every t* >= 0 (``_centre_bounds``; t* = the goal, 1.1 x the best
  attained value).

The centre values come from the registered check itself (the exact kernel ``verification.metrics``),
so the certificate and the requirement share one definition.  Branch and bound on the cells (all
frequency segments evaluated for each cell) closes the gap: a cell whose upper bound is within the
tolerance of the best attained value is final; the others are bisected along the parameter axis
that moves z the most at the segment contributing most to E_cell.

Floating point (docs/certificates.md, "Rounding"): the roots of the fixed polynomials K and F are
certified by arb ball arithmetic (python-flint) and their effect on |K|, |F| is added to every
bound (:func:`root_allowance`); the value-set covers carry node_geometry's widening; cell ranges are
widened by CELL_SLACK of their operands; every product, quotient and sum in an upper bound is
multiplied by 1 + ROUND_REL.  The centre values are the kernel's, to its documented accuracy
(+ KERNEL_SLACK_PP for the overshoot).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dlsq.verification.certify.structure import NotCertifiable
from dlsq.verification.certify.step_bounds import (CELL_SLACK, KERNEL_SLACK_PP, ROUND_REL, _bisect, _check_reference,
                                                  _check_structure, _fixed, _segment_constants, _split_axes, _t0, _up,
                                                  allowances, cell_error_bounds, refine_segments, segments,
                                                  tail_integral)
from dlsq.verification.certify.step_curve import curve_overshoot_bound

__all__ = ["METRICS", "StepResult", "certify_step", "tail_integral", "cell_error_bounds", "segments",
           "DEFAULT_TOLERANCE", "SETTLING_RTOL", "MAX_NODES", "ROUND_REL", "KERNEL_SLACK_PP"]

#: check name -> the option that parameterises it
METRICS = {"overshoot": "reference", "settling_time": "band_percent"}
#: default width of the overshoot certificate (percentage points)
DEFAULT_TOLERANCE = 0.1
#: settling time: the certificate's width goal relative to the attained worst value (upper <= 1.1 x
#: an attained value, hence <= 1.1 x the true worst)
SETTLING_RTOL = 0.1
#: node budget (cells x frequency segments) of one time-domain certificate: a cap on the cost, not
#: part of the proof (the lead-compensated rig with the paper box widened 1.5x needs ~20.1 million
#: nodes, ~18 s, for its overshoot: tests/test_certify_interior.py)
MAX_NODES = 60_000_000
#: largest share of the tolerance the box-wide tail beyond W may take
TAIL_SHARE = 0.02


@dataclass
class StepResult:
    lower: float
    upper: float
    complete: bool
    cells: int
    nodes: int
    best_x: np.ndarray | None
    leaves: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 2)))
    band: tuple = (0.0, np.inf)
    tolerance: float = DEFAULT_TOLERANCE
    note: str = ""


#: where the shifted line lies between the proved abscissa and 0: settling time, overshoot curve bound.
#: The settling bound uses exp(sigma t*) E_sigma at t* ~ the worst settling time: a line nearer the
#: abscissa decays faster and its E_sigma grows (the cover comes closer to -1); 0.8 is the cheapest of
#: 0.5-0.95 on the default box at the 10 % goal (3,315 cells; 8,192 at 0.5, 10,122 at 0.95).  Any
#: fraction in (0, 1) is sound: it only chooses which proved bound is computed.
SETTLING_FRACTIONS = (0.8, 0.7, 0.85, 0.6, 0.9, 0.5, 0.4, 0.3, 0.2)
CURVE_FRACTIONS = (0.85, 0.8, 0.9, 0.75, 0.7, 0.6)
#: the whole-curve overshoot bound is used only while the best attained overshoot is at most this many
#: tolerances: above, the plain bound needs E_cell/|T(0)| <= (best + tol)/100 only, which it reaches
#: cheaply (a choice of which proved bound to compute, not of what is proved)
CURVE_BELOW = 10.0


def settling_line(st, abscissa: float, fractions=SETTLING_FRACTIONS) -> float:
    """The line Re s = sigma < 0 for the settling-time bound: half way to the proved spectral abscissa
    (and to the pre-filter's poles), kept off K's zeros (poles of G in the bound's formula); 0 if none."""
    base = float(abscissa)
    if st.prefilter is not None and st.prefilter.poles.size:
        base = max(base, float(np.max(st.prefilter.poles.real)))
    if not (np.isfinite(base) and base < 0):
        return 0.0
    for f in fractions:
        sig = f * base
        if not st.k.zeros.size or np.min(np.abs(st.k.zeros.real - sig)) >= 0.1 * abs(sig):
            return sig
    return 0.0


def certify_step(rig, st, spec, name: str, options: dict, *, tol: float | None, max_nodes: int,
                 incumbent=None, abscissa: float = 0.0) -> StepResult:
    """Certified [lower, upper] of the worst ``overshoot`` or ``settling_time`` over ``rig.box``.

    The caller must have proved every closed-loop pole of the box left of Re s = ``abscissa`` < 0
    (``stability``).  Raises NotCertifiable."""
    box = rig.box
    opts = {k: o.default for k, o in spec.options.items()}
    opts.update(options or {})
    g0, f0 = _fixed(st)
    _check_structure(st, box, g0)
    if name == "overshoot":
        _check_reference(opts, f0)
    t0_box = np.abs(_t0(np.array([box.low_array[0], box.high_array[0]]), g0, f0))
    q_box = 1.0 + g0 / np.array([box.low_array[0], box.high_array[0]])
    kmax_box = float(q_box.max() / q_box.min())
    scale = 100.0 / float(t0_box.min())            # E -> percentage points (or band fraction x 100)
    tol_os = DEFAULT_TOLERANCE if tol is None else float(tol)
    if name == "overshoot":
        tail_allow = TAIL_SHARE * tol_os / scale * np.pi
    else:
        bfrac = float(opts["band_percent"]) / 100.0
        if not bfrac > 0:
            raise NotCertifiable("settling band of 0 %: no band to shrink")
        tail_allow = 1e-3 * bfrac * float(t0_box.min()) * np.pi
    if not abscissa < 0:
        raise NotCertifiable("closed-loop stability of the box is not proved")
    sigma = settling_line(st, abscissa) if name == "settling_time" else 0.0
    segs, tail = _line(st, rig, g0, kmax_box, sigma, tail_allow)
    w1, w2 = segs.w1, segs.w2
    m = w1.size
    # overshoot: the whole-curve bound (a shifted line) for the cells the plain bound leaves open
    curve = name == "overshoot" and opts["reference"] == "final_value"
    sig_os = settling_line(st, abscissa, CURVE_FRACTIONS) if curve else 0.0
    line_os = None

    cells = np.stack([box.low_array, box.high_array], axis=1)[None].astype(float)
    best, best_x = -np.inf, None
    if incumbent is not None and incumbent[0] is not None and np.isfinite(incumbent[0]):
        best, best_x = float(incumbent[0]), np.asarray(incumbent[1], float)
    if name == "settling_time":
        best, best_x = _vertex_seed(rig, spec, opts, box, best, best_x)
    bound_done = -np.inf
    leaves, total, complete = [], 0, True
    tol_used = tol_os if name == "overshoot" else np.nan
    while len(cells):
        e_cell, wseg, (_, _, _, kmin, kmax, c) = cell_error_bounds(st, cells, segs, g0, tail)
        total += len(cells) * m
        t0min = np.minimum(np.abs(_t0(cells[:, 0, 0], g0, f0)), np.abs(_t0(cells[:, 0, 1], g0, f0))) \
            * (1.0 - CELL_SLACK)
        goal = None
        if name == "settling_time":
            def goal(v, best=best):
                b = max(best, float(np.max(v)))
                # the same expression as the finality test below (best + tol_used), so a cell whose
                # bound is the goal is final at the same floating-point value
                return b + SETTLING_RTOL * b if tol is None else b + float(tol)
        val, ub = _centre_bounds(rig, spec, name, opts, c, e_cell, t0min, kmin, kmax, sigma, goal)
        best_now = max(best, float(np.max(val)))
        if curve and sig_os < 0 and best_now <= CURVE_BELOW * tol_used:
            # cells the plain bound leaves open and whose centre does not overshoot (by more than
            # the tolerance): there OS_c + 100 E_0/|T(0)| cannot close, the whole-curve bound can
            cand = np.flatnonzero(~(ub <= best_now + tol_used) & (val <= tol_used))
            if cand.size:
                if line_os is None:
                    line_os = _line(st, rig, g0, kmax_box, sig_os, tail_allow)
                e_s, _, _ = cell_error_bounds(st, cells[cand], line_os[0], g0, line_os[1])
                total += cand.size * line_os[0].w1.size
                ub_c = curve_overshoot_bound(rig, c[cand], e_cell[cand], e_s, sig_os, kmin[cand], kmax[cand],
                                             t0min[cand], tol_used, target_pp=best_now + tol_used)
                ub[cand] = np.minimum(ub[cand], ub_c)
        k = int(np.argmax(val))
        if val[k] > best:
            best, best_x = float(val[k]), c[k]
        if name == "settling_time":
            tol_used = SETTLING_RTOL * best if tol is None else float(tol)
        done = ub <= best + tol_used
        if done.any():
            bound_done = max(bound_done, float(ub[done].max()))
            leaves.append(cells[done])
        live = ~done
        if not live.any():
            break
        if total + 2 * int(live.sum()) * m > max_nodes:
            complete = False
            bound_done = max(bound_done, float(ub[live].max()))
            leaves.append(cells[live])
            break
        lc = cells[live]
        cells = _bisect(lc, _split_axes(st, lc, 0.5 * (w1[wseg[live]] + w2[wseg[live]])))
    part = np.concatenate(leaves) if leaves else np.zeros((0, 3, 2))
    note = (f"; settling bound on the line Re s = {sigma:.6g} rad/s (|e(t)| <= exp({sigma:.4g} t) E_cell)"
            if name == "settling_time" else "")
    return StepResult(best, bound_done, complete, len(part), total, best_x, part, (0.0, np.inf), tol_used, note)


def _vertex_seed(rig, spec, opts, box, best, best_x):
    """The best of (best, the settling time at the box's 8 vertices): attained values, so a valid lower
    end.  The worst settling time of a box is often at a vertex (the default box: Kq-/wn+/zeta-, where
    the response grazes the band); the cell centres reach a vertex only in the limit, and with the 10 %
    goal a lower end short of the true worst by more than 10 % keeps cells open that could close."""
    lo, hi = box.low_array, box.high_array
    v = np.array([[(lo, hi)[(i >> k) & 1][k] for k in range(3)] for i in range(8)], float)
    m = spec(rig, v, target="closed_loop", options=opts)
    vals = np.where(m.valid, np.asarray(m.values, float), -np.inf)
    k = int(np.argmax(vals))
    if np.isfinite(vals[k]) and vals[k] > best:
        return float(vals[k]), v[k]
    return best, best_x


def _line(st, rig, g0, kmax_box, sigma, tail_allow):
    """(segment constants, tail integral) of the frequency cover on the line Re s = sigma."""
    box = rig.box
    w_end = max(1e4, 10.0 * float(np.abs(st.k.roots).max()), 10.0 * box.high_array[1])
    tail = np.inf
    for _ in range(40):
        tail = tail_integral(st, box, w_end, kmax_box, sigma)
        if tail <= tail_allow:
            break
        w_end *= 2.0
    if not tail <= tail_allow:
        raise NotCertifiable("no frequency beyond which the step-response difference is proved negligible")
    w1, w2 = refine_segments(st, box, *segments(st, box, w_end), sigma)
    return _segment_constants(st, w1, w2, g0, sigma, allowances(st, rig, sigma)), tail


def _centre_bounds(rig, spec, name, opts, c, e_cell, t0min, kmin, kmax, sigma=0.0, goal=None):
    """(attained value at each centre, upper bound over each cell).

    Settling time: |e(t)| <= exp(sigma t) E_cell (E_cell on the line Re s = sigma), decreasing in t.
    For any t* >= 0 let delta = exp(sigma t*) E_cell / min |T_p(0)| and tau = t_s,c(b - delta), the
    centre's settling time in the shrunk band.  For t > max(t*, tau): |y_c - T_c(0)| <= (b - delta)
    |T_c(0)| and |e(t)| <= exp(sigma t*) E_cell <= delta |T_p(0)|, so with y_p = k y_c + e and
    T_p(0) = k T_c(0) (k > 0): |y_p - T_p(0)| <= (b - delta) |T_p(0)| + delta |T_p(0)| = b |T_p(0)|.
    Hence t_s,p <= max(t*, tau) for EVERY t*: one kernel call per cell, with t* = the round's goal
    (the width the certificate aims at: 1.1 x the best attained value), gives the cell's bound; where
    tau > t* the bound is tau, at most t_s,c(b - exp(sigma t_s,c(b)) E_cell/min|T_p(0)|) (the bound
    with t* = t_s,c(b), a narrower band).  The kernel is asked for the shrunk band lowered by a
    relative 1e-12, far above the rounding of the few operations behind it (a narrower band only makes
    tau later)."""
    m = spec(rig, c, target="closed_loop", options=opts)
    if not np.all(m.valid):
        i = int(np.flatnonzero(~m.valid)[0])
        why = m.reasons[i] if m.reasons is not None else "invalid"
        raise NotCertifiable(f"the step metric is undefined at a cell centre {tuple(c[i])}: {why}")
    val = np.asarray(m.values, float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rel = _up(e_cell / t0min)                         # E / min |T_p(0)|
    if name == "overshoot":
        if opts["reference"] == "command":
            ysup = 1.0 + val / 100.0
            k_use = np.where(ysup >= 0, kmax, kmin)
            ub = 100.0 * (k_use * ysup + e_cell - 1.0)
        else:
            ub = val + _up(100.0 * rel)
        ub = ub + KERNEL_SLACK_PP
        return val, np.where(np.isfinite(ub), ub, np.inf)
    b = float(opts["band_percent"]) / 100.0
    # t* = the goal; without one, the centre's own settling time lowered by its rounding (a later t*
    # would claim more decay than proved: t* enters only through exp(sigma t*), and max(t*, tau) is
    # rounded up below)
    t_star = np.full(len(c), float(goal(val))) if goal is not None else np.maximum(val * (1.0 - 1e-9) - 1e-12, 0.0)
    tau = _shrunk_settling(rig, spec, opts, c, b, rel, sigma, t_star)
    return val, np.maximum(tau, t_star)


def _shrunk_settling(rig, spec, opts, c, b, rel, sigma, t_from):
    """t_s,c(b - exp(sigma t_from) E/min|T_p(0)|) per cell (inf where the shrunk band vanishes),
    widened for the kernel's rounding.

    The band is used as computed, lowered by a relative 1e-12: b - x and the products around it are
    a few correctly rounded operations (relative error ~1e-16 of b each), and the exponential is
    within a few ulps, inside the 1e-12 of ``_up`` on x.  (It was rounded down to one of ~90 fixed
    levels before, which lost up to half of the margin E/|T(0)| the cell is allowed near the band.)"""
    with np.errstate(over="ignore", invalid="ignore"):
        shrunk = b - _up(rel * np.exp(sigma * t_from))
    ub = np.full(len(c), np.inf)
    sel = np.flatnonzero(np.isfinite(shrunk) & (shrunk > 0))
    if sel.size:
        # one call, one band per cell (never above the shrunk band; the band is a per-loop option,
        # each value checked against its domain)
        o = dict(opts, band_percent=100.0 * shrunk[sel] * (1.0 - 1e-12))
        mm = spec(rig, c[sel], target="closed_loop", options=o)
        v = np.where(mm.valid, np.asarray(mm.values, float), np.inf)
        ub[sel] = v * (1.0 + 1e-9) + 1e-12
    return ub

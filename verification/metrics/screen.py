"""Which loops of a batch are well-posed inputs for the metrics (vectorised over the batch).

A loop is refused -- every metric of it invalid, with the reason, nothing computed -- when

* a coefficient of its row is not finite (NaN or +-inf): the reason names the row index, the
  array (``open_loop num``, ``prefilter den``, ...), what is non-finite and the power of s;
* the denominator row of L (or F) is zero: L (or F) is undefined;
* L is improper, deg num > deg den: L/(1+L) is not a proper transfer function (e.g. an
  "overshoot" of 183 % at t = 0 would be the formal response of an improper T);
* the feedback is ill-posed: deg(den + num) < deg den, i.e. 1 + L = (den + num)/den loses its
  leading term.  With L proper this happens only when deg num = deg den and the leading
  coefficients cancel, L(inf) = -1: 1 + L vanishes at s -> inf and (1 + L)^(-1) is improper;
* the pre-filter F is improper (deg num F > deg den F): T = F L/(1+L) needs F realised on its
  own on the command path (its poles are poles of T), so F must be proper; the certificates
  refuse such an F for the same reason (``certify.step_bounds``).

Degrees are those of ``polynomials.degrees``: leading zeros are padding, a coefficient is absent
only if it is exactly 0.0.  The ill-posedness test is the same rule applied to den + num summed in
floating point, the characteristic polynomial every metric uses: its leading coefficient is
exactly zero iff lead(num) = -lead(den) exactly (IEEE addition of two floats gives 0 only for exact
negatives, with gradual underflow), so the decision is exact on the float coefficients (which are
exact rationals).  A near cancellation, lead(num) = -(1 + delta) lead(den) with delta != 0, is a
well-posed loop: its closed loop has a pole near -(next coefficient of den + num)/(delta lead(den)),
large but finite, and the stability gate decides it like any other pole.  No tolerance is applied:
any threshold would refuse loops that are well-posed and whose metrics are well defined.

Rows broadcast: a single row (of num, den or F) is used for every loop, and its problem is then
every loop's, reported with the index 0 of that one row.
"""
from __future__ import annotations

import numpy as np

from dlsq.verification.metrics.polynomials import degrees, leading

__all__ = ["refusals"]


def _nonfinite_text(name: str, row: int, coef: np.ndarray) -> str:
    """``row 3 of open_loop num has non-finite coefficients: nan at s^2, +inf at s^0``."""
    k = coef.size
    bad = [f"{'nan' if np.isnan(c) else ('+inf' if c > 0 else '-inf')} at s^{k - 1 - j}"
           for j, c in enumerate(coef.tolist()) if not np.isfinite(c)]
    return f"non-finite input: row {row} of {name} has non-finite coefficients: {', '.join(bad)}"


def _rows(a: np.ndarray, n: int) -> np.ndarray:
    """Index of the row of ``a`` used by each of the n loops (all 0 for a single row)."""
    return np.zeros(n, dtype=np.intp) if a.shape[0] == 1 else np.arange(n)


def _screen_pair(name: str, num: np.ndarray, den: np.ndarray, n: int, reasons: list, *, feedback: bool) -> None:
    """Add the reasons of the pair ``name`` = (num, den) (rows broadcast to n loops) to ``reasons``."""
    rn, rd = _rows(num, n), _rows(den, n)
    fin_n = np.all(np.isfinite(num), axis=1)[rn]
    fin_d = np.all(np.isfinite(den), axis=1)[rd]
    with np.errstate(invalid="ignore", over="ignore"):
        dn = degrees(np.where(np.isfinite(num), num, 1.0))[rn]
        dd = degrees(np.where(np.isfinite(den), den, 1.0))[rd]
    finite = fin_n & fin_d
    zero_den = finite & (dd < 0)
    improper = finite & ~zero_den & (dn > dd)
    bad = ~finite | zero_den | improper
    ill = np.zeros(n, dtype=bool)
    char_deg = np.zeros(n, dtype=np.intp)
    if feedback:
        same = finite & ~bad & (dn == dd)
        if same.any():                        # only deg num = deg den can cancel the leading term
            idx = np.flatnonzero(same)
            ln, ld = leading(num[rn[idx]]), leading(den[rd[idx]])
            cancel = (ln + ld) == 0.0          # exact: IEEE a + b == 0 iff a == -b
            ill[idx[cancel]] = True
            if cancel.any():
                k = max(num.shape[1], den.shape[1])
                pn = np.zeros((idx.size, k))
                pd = np.zeros((idx.size, k))
                pn[:, k - num.shape[1]:] = num[rn[idx]]
                pd[:, k - den.shape[1]:] = den[rd[idx]]
                char_deg[idx] = degrees(pn + pd)
    for i in np.flatnonzero(bad | ill):
        parts = []
        if not fin_n[i]:
            parts.append(_nonfinite_text(f"{name} num", int(rn[i]), num[rn[i]]))
        if not fin_d[i]:
            parts.append(_nonfinite_text(f"{name} den", int(rd[i]), den[rd[i]]))
        if zero_den[i]:
            parts.append(f"{'open loop' if feedback else 'pre-filter'} undefined: row {int(rd[i])} of {name} den "
                         "is zero")
        if improper[i]:
            what = "open loop L" if feedback else "pre-filter F"
            parts.append(f"improper {what}: deg num {int(dn[i])} > deg den {int(dd[i])} (a proper "
                         f"{'L' if feedback else 'F'} is required)")
        if ill[i]:
            cd = int(char_deg[i])
            drop = ("den + num is the zero polynomial (L = -1)" if cd < 0
                    else f"deg(den + num) {cd} < deg den {int(dd[i])}")
            parts.append(f"ill-posed feedback: 1 + L loses its leading term (L(inf) = -1 exactly, lead num = "
                         f"-lead den): {drop}")
        reasons[i] = "; ".join(p for p in ([reasons[i]] if reasons[i] else []) + parts)


def refusals(num: np.ndarray, den: np.ndarray, pre=None) -> list:
    """Per loop (n = the broadcast row count of num, den and F): the reason it is refused (module
    docstring), or None.  ``num``, ``den``: (n or 1, k) rows; ``pre``: None or (num F, den F)."""
    n = max(num.shape[0], den.shape[0], 1 if pre is None else max(pre[0].shape[0], pre[1].shape[0]))
    reasons = [None] * n
    _screen_pair("open_loop", num, den, n, reasons, feedback=True)
    if pre is not None:
        _screen_pair("prefilter", pre[0], pre[1], n, reasons, feedback=False)
    return reasons

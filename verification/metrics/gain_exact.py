"""Gain crossings |L(jw)| = 1 decided exactly, for the loops where floats cannot decide them.

The float coefficients are exact rationals, so g(u) = |num(jw)|^2 - |den(jw)|^2 (u = w^2) has exact
rational coefficients (``_abs2_exact``, FLINT ``fmpq_poly``).  Its distinct real positive roots
are all the gain crossings: a root of odd multiplicity is a sign change of |L| - 1, one of even
multiplicity a point where |L| touches 1 (a gain crossing by the definition of docs/metrics.md).
``fmpq_poly.complex_roots`` (Arb, via python-flint) returns certified, disjoint enclosures of the
distinct roots of the square-free factors, with multiplicities; real roots are returned with an
imaginary part exactly 0, so "real" is decided, not estimated, and nothing is missed or spurious.
The enclosures are computed to ``EXACT_BITS`` bits, far below the 1e-16 of the float result.

Used by :func:`verification.metrics.frequency.phase_margin` for the rows it routes here (|L| flat
at 1, a crossing whose float position is uncertain, see ``frequency.CROSSING_ERROR``): a Python
call per such row, never on the common path.
"""
from __future__ import annotations

import numpy as np

__all__ = ["exact_gain_crossings", "EXACT_BITS"]

#: bits of the certified root enclosures (relative accuracy 2^-EXACT_BITS ~ 3e-39)
EXACT_BITS = 128


def _abs2_exact(coef_desc):
    """|p(jw)|^2 = E(u)^2 + u O(u)^2 as an exact ``fmpq_poly`` in u (coefficients: descending floats)."""
    import flint

    a = [flint.fmpq(*float(x).as_integer_ratio()) for x in reversed(list(coef_desc))]    # ascending in s
    even = flint.fmpq_poly([a[i] * (-1) ** (i // 2) for i in range(0, len(a), 2)] or [0])
    odd = flint.fmpq_poly([a[i] * (-1) ** (i // 2) for i in range(1, len(a), 2)] or [0])
    u = flint.fmpq_poly([0, 1])
    return even * even + u * odd * odd


def _value_at(coef_desc, s):
    """p(s) by Horner in Arb (``s`` an ``acb`` ball, exact rational coefficients)."""
    import flint

    out = flint.acb(0)
    for x in np.asarray(coef_desc, dtype=float).tolist():
        out = out * s + flint.acb(flint.fmpq(*x.as_integer_ratio()))
    return out


def exact_gain_crossings(num_desc, den_desc):
    """[(w, L(jw))] at every w > 0 (rad/s, sorted) where |num(jw)| = |den(jw)| exactly, for one loop's
    float coefficient rows (descending, leading zeros allowed); None if |L(jw)| = 1 identically.

    L(jw) (a Python complex) is evaluated in Arb at the EXACT_BITS-bit root, so the sign of its
    imaginary part -- which side of the branch cut of the phase margin's (-180, 180] the crossing
    is on, for L within 1e-16 of +1 -- is decided to that precision; an imaginary part whose ball
    contains 0 (|angle L| below ~2^-EXACT_BITS, e.g. L = +1 exactly at a rational root) is 0."""
    import flint

    g = _abs2_exact(np.asarray(num_desc, dtype=float)) - _abs2_exact(np.asarray(den_desc, dtype=float))
    if g == 0:
        return None
    coeffs = g.coeffs()                                     # ascending; the factor u^m is w = 0, not w > 0
    low = next(i for i, c in enumerate(coeffs) if c != 0)
    g = flint.fmpq_poly(coeffs[low:])
    if g.degree() < 1:
        return []
    out = []
    with flint.ctx.workprec(EXACT_BITS):
        for root, _mult in g.complex_roots():
            if root.imag == 0 and root.real > 0:            # certified real (Arb) and positive
                w = root.real.sqrt()
                lv = _value_at(num_desc, flint.acb(0, w)) / _value_at(den_desc, flint.acb(0, w))
                im = 0.0 if lv.imag.contains(0) else float(lv.imag.mid())
                out.append((float(w.mid()), complex(float(lv.real.mid()), im)))
    return sorted(out, key=lambda p: p[0])

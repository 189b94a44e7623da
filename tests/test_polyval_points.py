"""The few-point Horner paths (Python floats) give numpy's batched values bit for bit."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dlsq.verification.metrics import polynomials as P

_special = st.sampled_from([0.0, -0.0, np.inf, -np.inf, np.nan, 1e300, -1e-300, 5e-324])
_coef = st.one_of(st.floats(allow_nan=False, allow_infinity=False, width=64), _special)
_freq = st.one_of(st.floats(min_value=0.0, max_value=1e30), st.sampled_from([0.0, np.inf, np.nan, 1e300, 5e-324]))


def _bits(z: np.ndarray):
    """Real and imaginary parts as integers, every NaN the same (a NaN's payload carries nothing)."""
    out = []
    for part in (z.real, z.imag):
        out.append(np.where(np.isnan(part), 0.0, part).view(np.int64).tolist())
        out.append(np.isnan(part).tolist())
    return out


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 3), st.integers(1, 22), st.data())
def test_few_points_match_the_batched_evaluation_bit_for_bit(n, k, data):
    p = np.array(data.draw(st.lists(_coef, min_size=n * k, max_size=n * k)), dtype=float).reshape(n, k)
    m = data.draw(st.integers(1, P.SCALAR_POINTS))
    w = np.array(data.draw(st.lists(_freq, min_size=m, max_size=m)), dtype=float)
    rows = np.array(data.draw(st.lists(st.integers(0, n - 1), min_size=m, max_size=m)), dtype=np.intp)
    pad = P.SCALAR_POINTS + 1                   # more points than the scalar path takes: numpy's path
    wp, rp = np.concatenate([w, np.ones(pad)]), np.concatenate([rows, np.zeros(pad, dtype=np.intp)])
    with np.errstate(all="ignore"):
        assert _bits(P.polyval_jw(p, rows, w)) == _bits(P.polyval_rows(p, rows, 1j * w))
        assert _bits(P.polyval_jw_accurate(p, rows, w)) == _bits(P.polyval_jw_accurate(p, rp, wp)[:m])

"""``mp``: mpmath, imported on first use.

The metrics need extended precision only for features within working precision of a degeneracy
(a zero on the jw axis, a cluster of roots): most runs never touch mpmath, whose import (~20 ms)
every ``dlsq`` start would otherwise pay.  ``mp.mpf(...)``, ``mp.workdps(...)`` etc. are the
module's own attributes.
"""
from __future__ import annotations

__all__ = ["mp"]


class _Mpmath:
    """mpmath's attributes, the module imported at the first access."""

    def __getattr__(self, attr):
        import mpmath

        return getattr(mpmath, attr)


mp = _Mpmath()

"""The catalogue of checks: the built-in check modules, imported by name, and look-up by check name.

Importing this module registers every built-in check (each module's ``@register`` decorators run on
import).  A missing module is an ``ImportError`` here, never a silently smaller catalogue.
"""
from __future__ import annotations

from dlsq.verification.checks import frequency, measured, poles, qft, simulation, step
from dlsq.verification.registry import CheckSpec, registered

__all__ = ["get_check", "all_checks", "BUILTIN_MODULES"]

#: The modules whose checks ship with the suite (imported above for their registrations).
BUILTIN_MODULES = (poles, frequency, step, simulation, qft, measured)


def get_check(name: str) -> CheckSpec:
    """The registered check ``name``; ``KeyError`` naming the registered ones otherwise."""
    checks = registered()
    try:
        return checks[name]
    except KeyError:
        raise KeyError(f"unknown check {name!r}; registered: {', '.join(sorted(checks))}") from None


def all_checks() -> dict[str, CheckSpec]:
    """Every registered check, by name."""
    return registered()

"""Units accepted in rig files and their conversion to the suite's internal units.

Internal units (US customary, as the paper): length in, force lbf, pressure psi, time s,
mass lbf*s^2/in, angular frequency rad/s, valve current mA, amplifier command V.
Conversions happen once, at load; the physics never sees a unit string.
"""
from __future__ import annotations

import math

__all__ = ["DIMENSIONS", "convert", "units_for", "internal_unit"]

_G0_IN_S2 = 386.08858  # standard gravity, in/s^2 (lbm -> lbf*s^2/in)
_IN = 0.0254
_LBF = 4.4482216152605

# dimension -> {unit: factor to internal unit}
DIMENSIONS: dict[str, dict[str, float]] = {
    "dimensionless": {"1": 1.0, "-": 1.0},
    "area": {"in^2": 1.0, "m^2": 1.0 / _IN**2, "cm^2": 1e-4 / _IN**2},
    "volume": {"in^3": 1.0, "m^3": 1.0 / _IN**3, "cm^3": 1e-6 / _IN**3},
    "length": {"in": 1.0, "m": 1.0 / _IN, "mm": 1e-3 / _IN},
    "force": {"lbf": 1.0, "N": 1.0 / _LBF, "kN": 1e3 / _LBF},
    "pressure": {"psi": 1.0, "Pa": 1.0 / 6894.757293168, "MPa": 1e6 / 6894.757293168,
                 "bar": 1e5 / 6894.757293168},
    "stiffness": {"lbf/in": 1.0, "N/m": _IN / _LBF, "kN/mm": 1e6 * _IN / _LBF},
    "damping": {"lbf*s/in": 1.0, "N*s/m": _IN / _LBF},
    "mass": {"lbf*s^2/in": 1.0, "lbm": 1.0 / _G0_IN_S2, "kg": 2.2046226218 / _G0_IN_S2},
    "frequency": {"rad/s": 1.0, "Hz": 2.0 * math.pi},
    "flow_gain": {"in^3/s/mA": 1.0},
    "leakage": {"in^3/s/psi": 1.0},
    "current": {"mA": 1.0, "A": 1e3},
    "amplifier_gain": {"mA/V": 1.0},
    "inertia": {"lbf*in*s^2": 1.0, "slug*ft^2": 12.0, "kg*m^2": 8.850745791},
    "bulk_modulus": {"psi": 1.0, "Pa": 1.0 / 6894.757293168, "MPa": 1e6 / 6894.757293168,
                     "bar": 1e5 / 6894.757293168},
    # aircraft stability and control derivatives (Eq. 13), internal per second and per degree of
    # surface deflection as the paper states them; x per rad is x pi/180 per deg
    "rate": {"1/s": 1.0},
    "rate_squared": {"1/s^2": 1.0},
    "rate_per_deflection": {"(rad/s)/deg": 1.0, "(rad/s)/rad": math.pi / 180.0},
    "acceleration_per_deflection": {"(rad/s^2)/deg": 1.0, "(rad/s^2)/rad": math.pi / 180.0},
}


def internal_unit(dimension: str) -> str:
    """The suite's internal unit of ``dimension`` (the one whose factor is 1): what a parameter's
    ``value``/``low``/``high`` are in."""
    return next(u for u, f in DIMENSIONS[dimension].items() if f == 1.0)


def units_for(dimension: str) -> list[str]:
    return sorted(DIMENSIONS[dimension])


def convert(value: float, unit: str, dimension: str) -> float:
    """Convert ``value`` in ``unit`` to the internal unit of ``dimension``.

    Raises ``ValueError`` naming the accepted units when ``unit`` does not fit.
    """
    table = DIMENSIONS[dimension]
    if unit not in table:
        raise ValueError(f"unit {unit!r} is not a {dimension} unit; accepted: {', '.join(sorted(table))}")
    return float(value) * table[unit]

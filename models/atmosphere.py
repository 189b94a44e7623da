"""International Standard Atmosphere (ISA, ICAO Doc 7488) troposphere, and the flight condition
(true airspeed, dynamic pressure) of a Mach number and altitude.

    T = T0 - L h,   p = p0 (T/T0)^(g0/(R L)),   rho = p/(R T),   a = sqrt(gamma R T)
    V = M a,        q_bar = rho V^2 / 2 = (gamma/2) p M^2

SI inside, internal units (in, s, psi) out.  Valid from sea level to the tropopause (11 km).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Atmosphere", "FlightCondition", "isa", "flight_condition", "G0_M_S2", "G0_IN_S2"]

T0_K = 288.15            # ISA sea-level temperature
P0_PA = 101325.0         # ISA sea-level pressure
LAPSE_K_M = 0.0065       # ISA troposphere lapse rate
R_J_KG_K = 287.05287     # specific gas constant of dry air
GAMMA = 1.4              # ratio of specific heats of air
G0_M_S2 = 9.80665        # standard gravity
G0_IN_S2 = G0_M_S2 / 0.0254
TROPOPAUSE_M = 11000.0
_PA_PER_PSI = 6894.757293168


@dataclass(frozen=True)
class Atmosphere:
    altitude_m: float
    temperature_k: float
    pressure_pa: float
    density_kg_m3: float
    speed_of_sound_m_s: float


@dataclass(frozen=True)
class FlightCondition:
    """The flight condition in internal units (in, s, psi) with its SI atmosphere."""

    mach: float
    atmosphere: Atmosphere
    speed_in_s: float            # true airspeed V_T
    dynamic_pressure_psi: float  # q_bar

    @property
    def speed_ft_s(self) -> float:
        return self.speed_in_s / 12.0

    @property
    def speed_over_g_s(self) -> float:
        """V_T / g0 (s): turns a flight-path rate (rad/s) into a load factor (g)."""
        return self.speed_in_s / G0_IN_S2


def isa(altitude_m: float) -> Atmosphere:
    """ISA troposphere at ``altitude_m`` (0 <= h <= 11,000 m)."""
    h = float(altitude_m)
    if not math.isfinite(h) or h < 0.0 or h > TROPOPAUSE_M:
        raise ValueError(f"altitude_m must lie in [0, {TROPOPAUSE_M:g}] m (ISA troposphere). Found: {altitude_m!r}")
    t = T0_K - LAPSE_K_M * h
    p = P0_PA * (t / T0_K) ** (G0_M_S2 / (R_J_KG_K * LAPSE_K_M))
    rho = p / (R_J_KG_K * t)
    return Atmosphere(h, t, p, rho, math.sqrt(GAMMA * R_J_KG_K * t))


def flight_condition(mach: float, altitude_m: float) -> FlightCondition:
    """V_T = M a and q_bar = rho V_T^2 / 2 at the ISA altitude."""
    m = float(mach)
    if not math.isfinite(m) or m <= 0.0:
        raise ValueError(f"mach must be a positive finite number. Found: {mach!r}")
    atm = isa(altitude_m)
    v = m * atm.speed_of_sound_m_s
    q = 0.5 * atm.density_kg_m3 * v**2
    return FlightCondition(m, atm, v / 0.0254, q / _PA_PER_PSI)

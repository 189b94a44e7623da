"""Pitch-axis airframe (Nam & Hong 2002, Eq. 13) and the taileron hinge moment (Eq. 1).

Short-period model, Mach 0.9 at sea level, alpha in rad, q in rad/s, delta in **deg**::

    d/dt [alpha, q] = [[Z_w, 1], [M_alpha, M_q]] [alpha, q] + [Z_delta/V_T, M_delta] delta      (Eq. 13)

Sign reading (docs/paper-readings.md, section 1): the extracted text lost the minus signs; Z_w and M_q are read as
negative, M_alpha positive (the paper calls the aircraft statically unstable) and Z_delta/V_T,
M_delta negative (a positive, trailing-edge-down deflection gives a nose-down moment).

Normal load factor (increment from the 1 g trim, positive nose-up, in g)::

    n_z = V_T (q - alpha_dot) / g0 = (V_T / g0) (-Z_w alpha - (Z_delta/V_T) delta)

i.e. V_T/g0 times the flight-path rate gamma_dot = q - alpha_dot.  With the signs above the
direct lift of the taileron opposes the manoeuvre: n_z/delta has a right-half-plane zero, the
non-minimum-phase dip of Fig. 9.

Hinge moment (Eq. 1), with the sign of Eq. 6 (positive M_h opposes positive DDV travel)::

    M_h = q_bar S c_bar (C_h_alpha alpha + C_h_delta delta_rad)          [lbf in]
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ShortPeriod", "HingeMoment", "DEG_PER_RAD"]

DEG_PER_RAD = 180.0 / math.pi


@dataclass(frozen=True)
class ShortPeriod:
    """Eq. 13 derivatives (alpha rad, q rad/s, delta deg) and V_T/g0 of the flight condition."""

    z_w: float               # 1/s
    m_alpha: float           # 1/s^2
    m_q: float               # 1/s
    z_delta_over_v: float    # (rad/s) per deg
    m_delta: float           # (rad/s^2) per deg
    speed_over_g_s: float    # V_T / g0, s

    @property
    def a(self) -> np.ndarray:
        return np.array([[self.z_w, 1.0], [self.m_alpha, self.m_q]])

    @property
    def b(self) -> np.ndarray:
        """Input column per deg of taileron deflection."""
        return np.array([self.z_delta_over_v, self.m_delta])

    @property
    def nz_row(self) -> np.ndarray:
        """n_z = nz_row . [alpha, q] + nz_delta * delta_deg  (g)."""
        return self.speed_over_g_s * np.array([-self.z_w, 0.0])

    @property
    def nz_delta(self) -> float:
        return -self.speed_over_g_s * self.z_delta_over_v

    def open_loop_poles(self) -> np.ndarray:
        """Roots of s^2 - (Z_w + M_q) s + (Z_w M_q - M_alpha), the analytic quadratic."""
        tr = self.z_w + self.m_q
        det = self.z_w * self.m_q - self.m_alpha
        disc = complex(tr**2 - 4.0 * det) ** 0.5
        return np.array([(tr + disc) / 2.0, (tr - disc) / 2.0])

    def trim(self, nz_g: float) -> np.ndarray:
        """Steady [alpha, q, delta_deg] that holds the load-factor increment ``nz_g``."""
        m = np.zeros((3, 3))
        m[:2, :2] = self.a
        m[:2, 2] = self.b
        m[2, :2] = self.nz_row
        m[2, 2] = self.nz_delta
        return np.linalg.solve(m, np.array([0.0, 0.0, float(nz_g)]))


@dataclass(frozen=True)
class HingeMoment:
    """Eq. 1 with q_bar from the flight condition; S, c_bar of the main wing (as the paper defines)."""

    dynamic_pressure_psi: float
    wing_area_in2: float
    mean_chord_in: float
    ch_alpha_per_rad: float
    ch_delta_per_rad: float
    horn_radius_in: float

    @property
    def scale_lbf_in(self) -> float:
        """q_bar S c_bar (lbf in)."""
        return self.dynamic_pressure_psi * self.wing_area_in2 * self.mean_chord_in

    @property
    def per_alpha(self) -> float:
        """dM_h/d alpha (lbf in per rad)."""
        return self.scale_lbf_in * self.ch_alpha_per_rad

    @property
    def per_delta_deg(self) -> float:
        """dM_h/d delta (lbf in per deg)."""
        return self.scale_lbf_in * self.ch_delta_per_rad / DEG_PER_RAD

    def moment(self, alpha_rad, delta_deg):
        return self.per_alpha * np.asarray(alpha_rad) + self.per_delta_deg * np.asarray(delta_deg)

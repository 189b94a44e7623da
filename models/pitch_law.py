"""Pitch control law of Fig. 1 (Nam & Hong 2002): n_z command, integral G_I/s, n_z gain G_nz,
pitch-rate gain G_q and a phase-advance filter (PAF).  The paper gives no gains; ours are designed
by ``models.pitch_design.design_pitch_law`` (LQR-informed, rounded, lead filter;
docs/integrated-simulation.md).

    u_c       = G_nz n_z + G_q q - G_I xi,       xi_dot = n_cmd - n_z
    delta_cmd = PAF(s) u_c,                      PAF(s) = (s/w_z + 1) / (s/w_p + 1)   [deg]

The law's sign makes positive gains negative feedback for an airframe with M_delta < 0 (Eq. 13):
a nose-up demand first drives the taileron trailing edge up (delta < 0).

PAF realisation (one state w):  w_dot = -w_p w + u_c,  delta_cmd = (w_p/w_z) (u_c + (w_z - w_p) w).
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PitchLaw"]


@dataclass(frozen=True)
class PitchLaw:
    g_nz: float          # deg per g
    g_q: float           # deg per rad/s
    g_i: float           # deg per (g s)
    paf_zero: float      # w_z, rad/s
    paf_pole: float      # w_p, rad/s

    @property
    def paf_high_frequency_gain(self) -> float:
        return self.paf_pole / self.paf_zero

    def paf_freqresp(self, omega_rad_s):
        import numpy as np

        s = 1j * np.asarray(omega_rad_s, dtype=float)
        return (s / self.paf_zero + 1.0) / (s / self.paf_pole + 1.0)

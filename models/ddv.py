"""Simplified DDV taileron actuator (Nam & Hong 2002, Eqs. 2-6, Fig. 3) with inner and outer loops.

Inner loop (Eq. 2 closed by the spool-position feedback K_fv; coil inductance, back EMF and flow
forces folded into the closed-loop spool response, an assumption)::

    x_v / x_c = w_s^2 / (s^2 + 2 zeta_s w_s s + w_s^2),      x_c = K_out (y_cmd - Y_P/B)   [mA]

Outer loop: ram-position (LVDT, Y_P/B) feedback with proportional gain K_out.  Flow (Eq. 3, the
linear part K_q x_v; DDV chambers leak-free) into a tandem piston of area A per hydraulic system:

    z_dot = K_qD x_v / A          (z: the piston position with incompressible oil, rigid structure)

Chamber compliance (Eq. 3/5, trapped-oil stiffness K_ACT1 + K_ACT2), body compliance K_B (Eq. 4)
and rod stiffness K_RD are massless springs in series, so the DDV pushes the horn with

    F_D = K_EFF (z - y_s),        1/K_EFF = 1/K_B + 1/(K_ACT1 + K_ACT2) + 1/K_RD        (Eq. 8)

and the LVDT reads Y_P/B = z - F_D/(K_ACT1 + K_ACT2); the absolute ram position is
Y_P = y_s + F_D/K_RD.  With z frozen this is exactly the spring K_EFF of Eq. 8.  The surface
(Eq. 6) is the rig's equivalent mass M_L at the horn radius with damping B_L.

The ram loop's velocity constant K_a = K_out K_qD / A (1/s) sets the ram (LVDT) loop's bandwidth.
The surface behind K_B, K_RD and the damping B_L is slower whatever K_a: with an ideal ram loop
delta/delta_cmd = K2/(M_L s^2 + B_L s + K2), K2 = (1/K_B + 1/K_RD)^-1 (docs/integrated-simulation.md).
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["DDVActuator"]


@dataclass(frozen=True)
class DDVActuator:
    piston_area_in2: float         # A, per hydraulic system (tandem)
    flow_gain: float               # K_qD, in^3/s per mA of spool opening, per system
    spool_frequency_rad_s: float   # w_s, closed inner (spool) loop
    spool_damping: float           # zeta_s
    outer_loop_gain: float         # K_out, mA per in of ram-position error

    @property
    def velocity_constant(self) -> float:
        """K_a = K_out K_qD / A (1/s): the ram loop's crossover for an ideal spool."""
        return self.outer_loop_gain * self.flow_gain / self.piston_area_in2

    def chamber_compliance(self, chamber_stiffness: float) -> float:
        """C = A^2 / K_ACT (in^3/psi) = V_t/(4 beta) of one system: the Eq. 3 compliance the
        trapped-oil stiffness implies."""
        return self.piston_area_in2**2 / chamber_stiffness

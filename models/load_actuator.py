"""Linear force dynamics of the load actuator (Fig. 4c with Eqs. 3-8), batched over valve samples.

Signal chain (internal units in, lbf, s, psi, mA, V):

    u [V] --K_sv--> i [mA] --Eq.7--> Q_L [in^3/s]
    Q_L = A dY_P/dt + (V_t/(4 beta)) dP_L/dt + C_l P_L,   C_l = K_c + C_ip + C_ep/2   (Eq. 3/5)
    F   = A P_L = K_RL (Y_P - x_A)            (massless piston; F is the load-cell force)
    F   = (M_L s^2 + c s + K_EFF) x_A          (surface mass on the DDV's stiffness, Fig. 4c)
    1/K_EFF = 1/K_B + 1/(K_ACT1 + K_ACT2) + 1/K_RD                                  (Eq. 8)

Eliminating Y_P, x_A and P_L, with Z(s) = M_L s^2 + c s + K_EFF and C_t = V_t/(4 beta):

    F/Q_L = A K_RL Z / (A^2 s (Z + K_RL) + K_RL Z (C_t s + C_l))

and the plant seen by the controller is P(s) = F/u = K_sv * (Q_L/i)(s) * (F/Q_L)(s).

Load-actuator displacement per volt (the model check of Fig. 5), in in/V.  Boundary condition
assumed: the rig as coupled for the force tests -- the load actuator's rod (stiffness K_RL) on the
surface mass M_L, held by the DDV actuator with its spool still (K_EFF of Eq. 8), no force loop
closed (the servo amplifier is driven directly by the test voltage).  The piston displacement is
Y_P = F/K_RL + x_A = F (Z + K_RL)/(K_RL Z), so the factor Z cancels:

    Y_P/Q_L = A (Z + K_RL) / (A^2 s (Z + K_RL) + K_RL Z (C_t s + C_l))
    Y_P/u   = K_sv * (Q_L/i)(s) * (Y_P/Q_L)(s)

With a free rod (Z -> 0: no mass, damping or stiffness behind it) Y_P/Q_L -> 1/(A s), the
unloaded actuator's integrator.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .servo_valve import as_samples, valve_freqresp, valve_num_den
from .tf import polymul_batch

__all__ = ["LoadActuator", "effective_stiffness", "plant_num_den", "plant_freqresp", "plant_control",
           "displacement_num_den", "displacement_freqresp"]


def effective_stiffness(k_b: float, k_act1: float, k_act2: float, k_rd: float) -> float:
    """Eq. 8: the DDV actuator with its spool held still, as one spring (lbf/in)."""
    return 1.0 / (1.0 / k_b + 1.0 / (k_act1 + k_act2) + 1.0 / k_rd)


@dataclass(frozen=True)
class LoadActuator:
    """Load-actuator and coupling parameters in internal units (see module docstring)."""

    piston_area: float            # A, in^2
    total_volume: float           # V_t, in^3
    bulk_modulus: float           # beta, psi
    internal_leakage: float       # C_ip, in^3/s/psi
    external_leakage: float       # C_ep, in^3/s/psi
    flow_pressure_coefficient: float  # K_c at null, in^3/s/psi
    surface_mass: float           # M_L, lbf*s^2/in
    surface_damping: float        # c, lbf*s/in
    backup_stiffness: float       # K_B, lbf/in
    chamber_stiffness_1: float    # K_ACT1, lbf/in
    chamber_stiffness_2: float    # K_ACT2, lbf/in
    ddv_rod_stiffness: float      # K_RD, lbf/in
    rod_stiffness: float          # K_RL, lbf/in
    amplifier_gain: float         # K_sv, mA/V
    supply_pressure: float        # P_S, psi
    rated_current: float          # spool-travel limit expressed as valve current, mA

    @property
    def effective_stiffness(self) -> float:
        return effective_stiffness(self.backup_stiffness, self.chamber_stiffness_1,
                                   self.chamber_stiffness_2, self.ddv_rod_stiffness)

    @property
    def oil_compliance(self) -> float:
        """C_t = V_t / (4 beta), in^3/psi."""
        return self.total_volume / (4.0 * self.bulk_modulus)

    @property
    def leakage(self) -> float:
        """C_l = K_c + C_ip + C_ep/2, in^3/s/psi."""
        return self.flow_pressure_coefficient + self.internal_leakage + 0.5 * self.external_leakage

    @property
    def max_force(self) -> float:
        """Stall force A * P_S, lbf."""
        return self.piston_area * self.supply_pressure

    def force_per_flow_num_den(self) -> tuple[np.ndarray, np.ndarray]:
        """F/Q_L as (num, den) coefficient arrays, descending powers of s (rad/s)."""
        a, krl, ct, cl = self.piston_area, self.rod_stiffness, self.oil_compliance, self.leakage
        z = np.array([self.surface_mass, self.surface_damping, self.effective_stiffness])
        num = a * krl * z
        zk = z + np.array([0.0, 0.0, krl])
        den = a**2 * np.polymul(zk, [1.0, 0.0]) + krl * np.polymul(z, [ct, cl])
        return num, den

    def force_per_flow_freqresp(self, omega_rad_s) -> np.ndarray:
        s = 1j * np.asarray(omega_rad_s, dtype=float)
        a, krl, ct, cl = self.piston_area, self.rod_stiffness, self.oil_compliance, self.leakage
        z = self.surface_mass * s**2 + self.surface_damping * s + self.effective_stiffness
        return a * krl * z / (a**2 * s * (z + krl) + krl * z * (ct * s + cl))

    def displacement_per_flow_num_den(self) -> tuple[np.ndarray, np.ndarray]:
        """Y_P/Q_L (in per in^3/s) as (num, den), descending powers of s (module docstring)."""
        a, krl, ct, cl = self.piston_area, self.rod_stiffness, self.oil_compliance, self.leakage
        z = np.array([self.surface_mass, self.surface_damping, self.effective_stiffness])
        zk = z + np.array([0.0, 0.0, krl])
        den = a**2 * np.polymul(zk, [1.0, 0.0]) + krl * np.polymul(z, [ct, cl])
        return a * zk, den

    def displacement_per_flow_freqresp(self, omega_rad_s) -> np.ndarray:
        """Y_P/Q_L at j omega (any array shape), in/(in^3/s)."""
        s = 1j * np.asarray(omega_rad_s, dtype=float)
        a, krl, ct, cl = self.piston_area, self.rod_stiffness, self.oil_compliance, self.leakage
        z = self.surface_mass * s**2 + self.surface_damping * s + self.effective_stiffness
        return a * (z + krl) / (a**2 * s * (z + krl) + krl * z * (ct * s + cl))


def plant_num_den(act: LoadActuator, samples) -> tuple[np.ndarray, np.ndarray]:
    """P(s) = F/u for a batch: num (n, 3), den (n, 6), descending powers of s in rad/s."""
    vnum, vden = valve_num_den(samples)
    fnum, fden = act.force_per_flow_num_den()
    num = polymul_batch(act.amplifier_gain * vnum, fnum)
    den = polymul_batch(vden, fden)
    return num, den


def plant_freqresp(act: LoadActuator, samples, omega_rad_s) -> np.ndarray:
    """P(j omega) for every sample and frequency, (n, m) complex, lbf/V. Factor-wise (well conditioned)."""
    return act.amplifier_gain * valve_freqresp(samples, omega_rad_s) * act.force_per_flow_freqresp(omega_rad_s)[None, :]


def displacement_num_den(act: LoadActuator, samples) -> tuple[np.ndarray, np.ndarray]:
    """Y_P/u (in/V, Fig. 5 path) for a batch: num (n, 3), den (n, 6), descending powers of s in rad/s."""
    vnum, vden = valve_num_den(samples)
    ynum, yden = act.displacement_per_flow_num_den()
    return polymul_batch(act.amplifier_gain * vnum, ynum), polymul_batch(vden, yden)


def displacement_freqresp(act: LoadActuator, samples, omega_rad_s) -> np.ndarray:
    """Y_P/u at j omega for every sample and frequency, (n, m) complex, in/V (Fig. 5 path)."""
    return (act.amplifier_gain * valve_freqresp(samples, omega_rad_s)
            * act.displacement_per_flow_freqresp(omega_rad_s)[None, :])


def plant_control(act: LoadActuator, sample):
    """P(s) of one sample as a python-control TransferFunction."""
    import control

    num, den = plant_num_den(act, as_samples(sample)[:1])
    return control.tf(num[0].tolist(), den[0].tolist())

"""Nonlinear load-actuator elements for time simulation (Fig. 4c, Eq. 3).

The linear Eq. 7 gain K_qi is the no-load flow gain, so the square-root law is written as

    Q_L = K_qi * x_v * sqrt((P_S - sign(x_v) P_L) / P_S)

with x_v the spool opening expressed as equivalent valve current (mA).  Its linearisation at
P_L = 0 is exactly Q_L = K_qi x_v, i.e. the linear model; the flow-pressure slope at null is 0
(leakage K_c is modelled separately, as in the linear model).
"""
from __future__ import annotations

import numpy as np

__all__ = ["servo_valve_flow", "spool_limit"]


def spool_limit(spool_mA, rated_current_mA):
    """Spool-travel limit: the opening saturates at the rated current (mA)."""
    return np.clip(spool_mA, -rated_current_mA, rated_current_mA)


def servo_valve_flow(spool_mA, load_pressure_psi, flow_gain, supply_pressure_psi):
    """Square-root orifice flow (in^3/s).  The radicand is clipped at 0: no flow once |P_L| reaches P_S
    on the driving side (the pressure limit)."""
    xv = np.asarray(spool_mA, dtype=float)
    pl = np.asarray(load_pressure_psi, dtype=float)
    radicand = np.clip((supply_pressure_psi - np.sign(xv) * pl) / supply_pressure_psi, 0.0, None)
    return flow_gain * xv * np.sqrt(radicand)

"""Nonlinear load-actuator force loop for time simulation (Fig. 4c, Eqs. 3, 5-8).

The linear Eq. 7 gain K_qi is the no-load flow gain, so the square-root law is written as

    Q_L = K_qi * x_v * sqrt((P_S - sign(x_v) P_L) / P_S)

with x_v the spool opening expressed as equivalent valve current (mA).  Its linearisation at
P_L = 0 is exactly Q_L = K_qi x_v, i.e. the linear model; the flow-pressure slope at null is 0
(leakage K_c is modelled separately, as in the linear model).

State of the load actuator (``STATE_NAMES``, one column per sample in batch form):

    0  spool      x_v      mA   spool opening as equivalent current (Eq. 7 second-order lag)
    1  spool_rate dx_v/dt  mA/s
    2  pressure   P_L      psi  load pressure
    3  position   x_A      in   surface (flywheel) displacement at the horn radius
    4  velocity   dx_A/dt  in/s

Equations (exactly the mechanics of :mod:`models.load_actuator`; massless piston, so the piston
position Y_P = x_A + A P_L / K_RL is algebraic):

    d2x_v/dt2 = omega_n^2 (i - x_v) - 2 zeta omega_n dx_v/dt,        i = K_sv u     (Eq. 7)
    Q_L       = servo_valve_flow(spool_limit(x_v, i_rated), P_L, K_qi, P_S)          (Eq. 3)
    (C_t + A^2/K_RL) dP_L/dt = Q_L - A dx_A/dt - C_l P_L                           (Eq. 3/5)
    M_L d2x_A/dt2 = A P_L - c dx_A/dt - K_EFF (x_A - y_D)                           (Eq. 6/8)
    F = A P_L  (load-cell force)

with C_t = V_t/(4 beta), C_l = K_c + C_ip + C_ep/2 and y_D the DDV piston position (0 when the
DDV spool is held still, the configuration of the qualification).  The pressure limit: P_L is held
inside [-P_S, P_S] (its rate is zeroed at the limit when it pushes outward; the square-root law
already gives no flow there on the driving side).  The spool-travel limit acts on the opening
that meters flow; a hard stop with rebound of the spool state is not modelled.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .load_actuator import LoadActuator
from .servo_valve import as_samples
from .tf import RationalTF, controllable_canonical

__all__ = [
    "servo_valve_flow", "spool_limit", "STATE_NAMES", "force_loop_rhs", "load_force",
    "linearise", "LinearModel", "ForceLoopSimulation", "simulate_force_loop",
]

#: Order of the load-actuator state vector (see module docstring).
STATE_NAMES = ("spool_mA", "spool_rate_mA_s", "load_pressure_psi", "surface_position_in",
               "surface_velocity_in_s")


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


def force_loop_rhs(state, command_V, actuator: LoadActuator, samples, base_position_in=0.0,
                   linear: bool = False) -> np.ndarray:
    """Time derivative of the load-actuator state (pure function, no hidden state).

    ``state`` (5,) or (5, n) in the order of ``STATE_NAMES``; ``command_V`` the servo-amplifier
    command u (V), scalar or (n,); ``samples`` (n, 3) valve parameters (``SAMPLE_COLUMNS``, rad/s);
    ``base_position_in`` y_D.  ``linear=True`` replaces the square-root flow, spool and pressure
    limits by the linear law Q_L = K_qi x_v (the model of :func:`models.plant_num_den`).
    Returns an array shaped like ``state``.
    """
    x = np.asarray(state, dtype=float)
    one = x.ndim == 1
    x2 = x[:, None] if one else x
    p = as_samples(samples)
    kq, wn, z = p[:, 0], p[:, 1], p[:, 2]
    a = actuator
    xv, xv_dot, pl, xa, va = x2
    i = a.amplifier_gain * np.asarray(command_V, dtype=float)
    xv_ddot = wn**2 * (i - xv) - 2.0 * z * wn * xv_dot
    if linear:
        q = kq * xv
    else:
        q = servo_valve_flow(spool_limit(xv, a.rated_current), pl, kq, a.supply_pressure)
    cap = a.oil_compliance + a.piston_area**2 / a.rod_stiffness
    pl_dot = (q - a.piston_area * va - a.leakage * pl) / cap
    if not linear:
        ps = a.supply_pressure
        pl_dot = np.where(((pl >= ps) & (pl_dot > 0)) | ((pl <= -ps) & (pl_dot < 0)), 0.0, pl_dot)
    va_dot = (a.piston_area * pl - a.surface_damping * va
              - a.effective_stiffness * (xa - base_position_in)) / a.surface_mass
    out = np.stack(np.broadcast_arrays(xv_dot, xv_ddot, pl_dot, va, va_dot))
    return out[:, 0] if one else out


def load_force(state, actuator: LoadActuator, linear: bool = False) -> np.ndarray:
    """Load-cell force F = A P_L (lbf); P_L clipped to +-P_S unless ``linear``."""
    pl = np.asarray(state, dtype=float)[2]
    if not linear:
        pl = np.clip(pl, -actuator.supply_pressure, actuator.supply_pressure)
    return actuator.piston_area * pl


@dataclass(frozen=True)
class LinearModel:
    """dx/dt = A x + B u, F = C x (+ D u), u in V, F in lbf; state order ``STATE_NAMES``."""

    a: np.ndarray   # (5, 5)
    b: np.ndarray   # (5, 1)
    c: np.ndarray   # (1, 5)
    d: np.ndarray   # (1, 1)

    def freqresp(self, omega_rad_s) -> np.ndarray:
        """C (jw I - A)^-1 B + D at each frequency, (m,) complex."""
        w = np.asarray(omega_rad_s, dtype=float)
        eye = np.eye(self.a.shape[0])
        return np.array([(self.c @ np.linalg.solve(1j * wk * eye - self.a, self.b) + self.d)[0, 0] for wk in w])


def linearise(actuator: LoadActuator, sample, step: float = 1e-6) -> LinearModel:
    """Central finite-difference Jacobians of :func:`force_loop_rhs` (nonlinear form) at rest.

    The operating point is x = 0, u = 0.  Each state is perturbed by ``step`` times a scale
    typical of its magnitude (1 mA, 1 mA/s, 1 psi, 1e-5 in, 1e-3 in/s) so that the square-root law
    is probed in its small-signal region on both sides of null.
    """
    p = as_samples(sample)[:1]
    scale = np.array([1.0, 1.0, 1.0, 1e-5, 1e-3])
    n = len(STATE_NAMES)
    a = np.zeros((n, n))
    for k in range(n):
        dx = np.zeros(n)
        dx[k] = step * scale[k]
        fp = force_loop_rhs(dx, 0.0, actuator, p)
        fm = force_loop_rhs(-dx, 0.0, actuator, p)
        a[:, k] = (fp - fm) / (2 * dx[k])
    du = step
    b = ((force_loop_rhs(np.zeros(n), du, actuator, p) - force_loop_rhs(np.zeros(n), -du, actuator, p))
         / (2 * du))[:, None]
    c = np.zeros((1, n))
    for k in range(n):
        dx = np.zeros(n)
        dx[k] = step * scale[k]
        c[0, k] = (load_force(dx, actuator) - load_force(-dx, actuator)) / (2 * dx[k])
    return LinearModel(a, b, c, np.zeros((1, 1)))


def _realise(tf: RationalTF | None):
    """Controllable-canonical (A, B, C, D) of a proper RationalTF (identity when None)."""
    if tf is None:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    if tf.num_array.size > tf.den_array.size:
        raise ValueError(f"{tf.name or 'transfer function'} must be proper. Found num degree > den degree")
    a, b, c, d = controllable_canonical(tf.num_array, tf.den_array)
    return a, b[:, None], c[None, :], np.array([[d]])


@dataclass(frozen=True)
class ForceLoopSimulation:
    """Time histories of the force loop, arrays (n_samples, n_times) except ``t`` (n_times,)."""

    t: np.ndarray
    command_lbf: np.ndarray        # (n_times,) force demand r(t)
    force_lbf: np.ndarray          # F = A P_L, the load-cell force
    valve_current_mA: np.ndarray   # i = K_sv u
    spool_mA: np.ndarray           # x_v (unclipped state)
    load_pressure_psi: np.ndarray
    linear: bool


def simulate_force_loop(rig, samples, command_lbf, t_end_s: float = 0.1, dt_s: float = 5e-5,
                        linear: bool = False) -> ForceLoopSimulation:
    """Closed force loop u = G (F r - F_meas) around the load actuator, fixed-step RK4.

    ``command_lbf`` is a scalar (a step of that size at t = 0) or a callable r(t) (lbf).  The
    controller ``rig.controller`` and pre-filter ``rig.prefilter`` (none for the lead rig) are
    realised in controllable-canonical state space; all samples are integrated together.
    The loop starts at rest.  Deterministic (fixed step, no adaptive control).
    """
    p = as_samples(samples)
    n = p.shape[0]
    act = rig.actuator
    ag, bg, cg, dg = _realise(rig.controller)
    af, bf, cf, df = _realise(rig.prefilter)
    ng, nf = ag.shape[0], af.shape[0]
    r_of_t = command_lbf if callable(command_lbf) else (lambda t, a=float(command_lbf): a)

    def rhs(t, xp, xg, xf):
        r = r_of_t(t)
        ref = (cf @ xf)[0] + df[0, 0] * r if nf else r
        e = ref - load_force(xp, act, linear)
        u = (cg @ xg)[0] + dg[0, 0] * e
        return (force_loop_rhs(xp, u, act, p, linear=linear), ag @ xg + bg @ e[None, :],
                af @ xf + bf * r if nf else xf, u)

    steps = int(round(t_end_s / dt_s))
    t = np.arange(steps + 1) * dt_s
    xp = np.zeros((5, n))
    xg = np.zeros((ng, n))
    xf = np.zeros((nf, n))
    force = np.zeros((n, steps + 1))
    cur = np.zeros((n, steps + 1))
    spool = np.zeros((n, steps + 1))
    pres = np.zeros((n, steps + 1))
    for k in range(steps + 1):
        tk = t[k]
        k1 = rhs(tk, xp, xg, xf)
        force[:, k] = load_force(xp, act, linear)
        cur[:, k] = act.amplifier_gain * k1[3]
        spool[:, k] = xp[0]
        pres[:, k] = xp[2]
        if k == steps:
            break
        h = dt_s
        k2 = rhs(tk + h / 2, xp + h / 2 * k1[0], xg + h / 2 * k1[1], xf + h / 2 * k1[2])
        k3 = rhs(tk + h / 2, xp + h / 2 * k2[0], xg + h / 2 * k2[1], xf + h / 2 * k2[2])
        k4 = rhs(tk + h, xp + h * k3[0], xg + h * k3[1], xf + h * k3[2])
        xp = xp + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        xg = xg + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        xf = xf + h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        if not linear:
            xp[2] = np.clip(xp[2], -act.supply_pressure, act.supply_pressure)
    command = np.array([r_of_t(tk) for tk in t], dtype=float)
    return ForceLoopSimulation(t, command, force, cur, spool, pres, linear)

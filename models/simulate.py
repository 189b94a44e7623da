"""Time simulation of the aircraft-integrated load simulator (Nam & Hong 2002, Sec. 4.2, Fig. 9).

``simulate(rig, samples, variant=...)`` runs a step n_z command (``command_g``, from a trimmed
1 g flight: all states are increments and start at zero) for every valve sample at once:

* ``linear``: the coupled model of ``models.integrated`` discretised exactly (zero-order hold via
  the matrix exponential of [[A, B], [0, 0]] dt, batched over samples).  The input is a step, so
  the samples on the output grid are exact whatever ``dt_s``.
* ``nonlinear``: the load valve's flow is the square-root law at the supply pressure with the
  spool-travel limit at the rated current (``models.nonlinear``, Eq. 3 / Fig. 4c); the rest is
  linear.  Integrated by ``scipy.integrate.solve_ivp`` (Radau, analytic sparse Jacobian) on all
  samples stacked, with ``rtol`` and an absolute tolerance per state of ``atol`` times that state's
  peak magnitude in the linear run (states span 1e-3 rad to 1e4 lbf).  Zero trim load pressure is
  assumed (the increment starts from an unloaded valve).

Results are cached per (physics of the rig, samples, variant, settings) within a process.
"""
from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass, field, fields

import numpy as np

from .integrated import F, XV, integrated_model
from .nonlinear import servo_valve_flow, spool_limit
from .servo_valve import as_samples

__all__ = [
    "VARIANTS", "DEFAULTS", "physics_key", "SimulationResult", "SimulationError", "simulate", "simulate_force_source",
    "clear_cache",
]

VARIANTS = ("linear", "nonlinear")
#: default settings: 3 s covers the short-period transient and the integrator's settling
DEFAULTS = {"duration_s": 3.0, "dt_s": 1e-3, "command_g": 1.0, "rtol": 1e-6, "atol": 1e-6}

TRACES = ("nz_g", "alpha_rad", "q_rad_s", "delta_deg", "delta_cmd_deg", "ddv_travel_in", "ddv_lvdt_in",
          "load_travel_in", "load_piston_in", "force_lbf", "force_command_lbf", "moment_demand_lbf_in",
          "moment_replicated_lbf_in", "load_pressure_psi", "valve_spool_mA")


class SimulationError(RuntimeError):
    """The stiff solver did not reach the end of the simulation."""


@dataclass(frozen=True)
class SimulationResult:
    """Per-sample time histories, arrays (n, m) on ``time_s`` (m,).  Signs: see models.integrated."""

    variant: str
    samples: np.ndarray
    time_s: np.ndarray
    command_g: float
    duration_s: float
    dt_s: float
    rtol: float
    atol: float
    closed_loop_poles: np.ndarray      # linearised coupled model (n, N), rad/s
    nz_g: np.ndarray
    alpha_rad: np.ndarray
    q_rad_s: np.ndarray
    delta_deg: np.ndarray              # surface (flywheel) deflection
    delta_cmd_deg: np.ndarray          # pitch-law output, the DDV command
    ddv_travel_in: np.ndarray          # DDV ram Y_P (absolute), DDV sign
    ddv_lvdt_in: np.ndarray            # Y_P/B, what the DDV loop measures
    load_travel_in: np.ndarray         # x_A, the load actuator's horn travel, load-actuator sign
    load_piston_in: np.ndarray         # Y_L, load-actuator piston, load-actuator sign
    force_lbf: np.ndarray              # load-cell force F
    force_command_lbf: np.ndarray      # F_cmd = M_h / R_H
    moment_demand_lbf_in: np.ndarray   # M_h of Eq. 1
    moment_replicated_lbf_in: np.ndarray  # F * R_H
    load_pressure_psi: np.ndarray
    valve_spool_mA: np.ndarray
    horn_radius_in: float
    solver: dict = field(default_factory=dict)
    #: per sample: the variant's model was integrated.  False only for the nonlinear variant's samples
    #: whose linearised loop is unstable: their rows hold the (diverging) linear solution instead.
    integrated: np.ndarray | None = None

    def __post_init__(self):
        if self.integrated is None:
            object.__setattr__(self, "integrated", np.ones(self.samples.shape[0], dtype=bool))
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v.setflags(write=False)

    @property
    def max_pole_real(self) -> np.ndarray:
        """Rightmost closed-loop pole real part per sample (rad/s); < 0 means stable."""
        return self.closed_loop_poles.real.max(axis=1)

    @property
    def stable(self) -> np.ndarray:
        return self.max_pole_real < 0.0

    def __len__(self) -> int:
        return self.samples.shape[0]


def _check_settings(variant, duration_s, dt_s, command_g, rtol, atol):
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}. Found: {variant!r}")
    for name, v in (("duration_s", duration_s), ("dt_s", dt_s), ("rtol", rtol), ("atol", atol)):
        number = not isinstance(v, bool) and isinstance(v, (int, float, np.floating, np.integer))
        if not number or not math.isfinite(v) or v <= 0:
            raise ValueError(f"{name} must be a positive finite number. Found: {name}={v!r}")
    if dt_s > duration_s:
        raise ValueError(f"dt_s must not exceed duration_s. Found: dt_s={dt_s!r}, duration_s={duration_s!r}")
    if duration_s / dt_s > 2e6:
        raise ValueError("duration_s/dt_s gives more than 2e6 output points. "
                         f"Found: duration_s={duration_s!r}, dt_s={dt_s!r}")
    number = not isinstance(command_g, bool) and isinstance(command_g, (int, float, np.floating, np.integer))
    if not number or not math.isfinite(command_g):
        raise ValueError(f"command_g must be a finite number (g). Found: command_g={command_g!r}")
    if rtol >= 1.0:
        raise ValueError(f"rtol must be below 1. Found: rtol={rtol!r}")


def physics_key(rig) -> str:
    """SHA-256 of everything in the rig the simulation depends on (the cache key's rig part)."""
    pre = None if rig.prefilter is None else (rig.prefilter.num, rig.prefilter.den)
    text = repr((rig.actuator, rig.controller.num, rig.controller.den, pre, rig.aircraft))
    return hashlib.sha256(text.encode()).hexdigest()


_CACHE: "OrderedDict[tuple, SimulationResult]" = OrderedDict()
_CACHE_SIZE = 8
_STATES: "OrderedDict[tuple, np.ndarray]" = OrderedDict()   # full linear state histories (large): few
_STATES_SIZE = 4


def clear_cache() -> None:
    _CACHE.clear()
    _STATES.clear()


def simulate(rig, samples, *, variant: str = "linear", duration_s: float = DEFAULTS["duration_s"],
             dt_s: float = DEFAULTS["dt_s"], command_g: float = DEFAULTS["command_g"],
             rtol: float = DEFAULTS["rtol"], atol: float = DEFAULTS["atol"]) -> SimulationResult:
    """Step n_z command of ``command_g`` for every valve sample (n, 3); see the module docstring.

    Output grid: t_k = k dt_s, k = 0 .. ceil(duration_s/dt_s).  ``rtol``/``atol`` act on the
    nonlinear variant only (the linear one is exact on the grid).
    """
    _check_settings(variant, duration_s, dt_s, command_g, rtol, atol)
    x = as_samples(samples)
    if not np.all(np.isfinite(x)) or np.any(x <= 0):
        raise ValueError("samples must be finite and positive (flow gain, natural frequency in rad/s, damping). "
                         f"Found: {x.tolist()}")
    key = (physics_key(rig), x.shape, x.tobytes(), variant, float(duration_s), float(dt_s), float(command_g),
           float(rtol), float(atol))
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit
    if variant == "linear":
        res = _simulate_linear(rig, x, float(duration_s), float(dt_s), float(command_g), float(rtol), float(atol))
    else:
        res = _simulate_nonlinear(rig, x, float(duration_s), float(dt_s), float(command_g), float(rtol), float(atol))
    _CACHE[key] = res
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return res


def _grid(duration_s, dt_s):
    steps = int(math.ceil(duration_s / dt_s - 1e-9))
    return np.arange(steps + 1) * dt_s


def _result(rig, model, x, states, t, variant, duration_s, dt_s, command_g, rtol, atol, solver,
            integrated=None) -> SimulationResult:
    with np.errstate(over="ignore", invalid="ignore"):        # diverging (unstable) samples may overflow
        traces = {name: states @ model.outputs[name] for name in TRACES}
    return SimulationResult(variant=variant, samples=x.copy(), time_s=t, command_g=command_g, duration_s=duration_s,
                            dt_s=dt_s, rtol=rtol, atol=atol, closed_loop_poles=model.poles(),
                            horn_radius_in=rig.aircraft.hinge.horn_radius_in, solver=solver, integrated=integrated,
                            **traces)


def _simulate_linear(rig, x, duration_s, dt_s, command_g, rtol, atol) -> SimulationResult:
    model = integrated_model(rig, x)
    states = _linear_states(rig, x, duration_s, dt_s, command_g, model)
    return _result(rig, model, x, states, _grid(duration_s, dt_s), "linear", duration_s, dt_s, command_g, rtol,
                   atol, {"method": "zero-order-hold matrix exponential (exact for a step)"})


def simulate_force_source(rig, samples, lag_s: float, *, duration_s: float = DEFAULTS["duration_s"],
                          dt_s: float = DEFAULTS["dt_s"], command_g: float = DEFAULTS["command_g"]) -> SimulationResult:
    """Linear simulation with the load actuator idealised as a force source F' = (F_cmd - F)/lag_s
    on the same surface (``models.integrated``, ``load_model="force_source"``).  Not a rig
    configuration: the limit of a rigid, infinitely fast load actuator as ``lag_s -> 0``, for tests."""
    _check_settings("linear", duration_s, dt_s, command_g, 1e-6, 1e-6)
    x = as_samples(samples)
    model = integrated_model(rig, x, load_model="force_source", force_lag_s=lag_s)
    t = _grid(duration_s, dt_s)
    states = _propagate(model, t.size, dt_s, command_g)
    return _result(rig, model, x, states, t, "force_source", duration_s, dt_s, command_g, 0.0, 0.0,
                   {"method": "zero-order-hold matrix exponential", "lag_s": float(lag_s)})


def _propagate(model, steps: int, dt_s: float, command_g: float) -> np.ndarray:
    """Exact ZOH propagation of x' = A x + b n_cmd from x(0) = 0: states (n, steps, N)."""
    import scipy.linalg        # here, not at import: only the simulations need it (CLI start-up time)
    from threadpoolctl import threadpool_limits

    n, N = model.a.shape[0], model.n_states
    aug = np.zeros((n, N + 1, N + 1))
    aug[:, :N, :N] = model.a * dt_s
    aug[:, :N, N] = model.b_cmd * dt_s
    # one BLAS thread, whatever the caller's: the exponential's products are split differently by
    # a BLAS's threads (~1e-8 of a hinge moment), and a result cached under one setting (inside
    # qualify, which computes with one thread as its workers do) must equal a fresh one under another
    with threadpool_limits(limits=1):
        e = scipy.linalg.expm(aug)
    phi, gam = e[:, :N, :N], e[:, :N, N] * command_g
    out = np.zeros((n, steps, N))
    xk = np.zeros((n, N))
    with np.errstate(over="ignore", invalid="ignore"):         # an unstable sample may overflow; flagged by its poles
        for k in range(1, steps):
            xk = np.einsum("nij,nj->ni", phi, xk) + gam
            out[:, k] = xk
    return out


def _valve_flow(model, act, xs):
    """Nonlinear valve flow and its partial derivatives w.r.t. the spool state and the force state."""
    kq = model.flow_gain
    xv = xs[:, XV]
    xl = spool_limit(xv, act.rated_current)
    pl = xs[:, F] / act.piston_area
    q = servo_valve_flow(xl, pl, kq, act.supply_pressure)
    r = np.clip((act.supply_pressure - np.sign(xl) * pl) / act.supply_pressure, 0.0, None)
    sr = np.sqrt(r)
    inside = np.abs(xv) < act.rated_current
    dq_dxv = np.where(inside, kq * sr, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        dq_dpl = np.where(r > 1e-12, kq * xl * (-np.sign(xl) / act.supply_pressure) / (2.0 * sr), 0.0)
    return q, dq_dxv, dq_dpl / act.piston_area


def _simulate_nonlinear(rig, x, duration_s, dt_s, command_g, rtol, atol) -> SimulationResult:
    model = integrated_model(rig, x)
    t = _grid(duration_s, dt_s)
    lin_states = _linear_states(rig, x, duration_s, dt_s, command_g, model)
    stable = model.poles().real.max(axis=1) < 0.0
    states = lin_states.copy()
    solver = {"method": "Radau", "nfev": 0, "njev": 0, "nlu": 0, "message": "no stable sample to integrate"}
    if stable.any():
        idx = np.flatnonzero(stable)
        sub = integrated_model(rig, x[idx]) if idx.size < x.shape[0] else model
        states[idx], solver = _radau(rig, sub, lin_states[idx], t, command_g, rtol, atol)
    if not stable.all():
        solver["not_integrated"] = int((~stable).sum())
    return _result(rig, model, x, states, t, "nonlinear", duration_s, dt_s, command_g, rtol, atol, solver,
                   integrated=stable)


def _radau(rig, model, lin_states, t, command_g, rtol, atol):
    import scipy.sparse        # here, not at import: scipy.integrate/sparse cost ~0.3 s of every CLI start
    from scipy.integrate import solve_ivp

    act = rig.actuator
    n, N = model.a.shape[0], model.n_states
    a = model.a
    h = model.flow_coefficient
    kq = model.flow_gain
    bc = model.b_cmd * command_g

    def rhs(_t, y):
        xs = y.reshape(n, N)
        dx = np.einsum("nij,nj->ni", a, xs) + bc
        q, _, _ = _valve_flow(model, act, xs)
        dx[:, F] += h * (q - kq * xs[:, XV])          # replace the linear flow K_qi x_v by the nonlinear one
        return dx.ravel()

    def jac(_t, y):
        xs = y.reshape(n, N)
        _, dxv, df = _valve_flow(model, act, xs)
        blocks = a.copy()
        blocks[:, F, XV] += h * (dxv - kq)
        blocks[:, F, F] += h * df
        return scipy.sparse.block_diag(list(blocks), format="csc")

    # absolute tolerance per state, scaled by the state's peak in the exact linear run
    scale = np.abs(lin_states).max(axis=1)                      # (n, N)
    atol_vec = atol * np.maximum(scale, 1e-12 * max(scale.max(), 1.0))
    try:
        sol = solve_ivp(rhs, (0.0, float(t[-1])), np.zeros(n * N), method="Radau", t_eval=t, rtol=rtol,
                        atol=atol_vec.ravel(), jac=jac)
    except (RuntimeError, ValueError, FloatingPointError) as exc:
        raise SimulationError(f"nonlinear simulation failed: {exc}") from exc
    if sol.status != 0 or sol.y.shape[1] != t.size or not np.all(np.isfinite(sol.y)):
        t_fail = sol.t[-1] if sol.t.size else 0.0
        raise SimulationError(f"nonlinear simulation failed at t = {t_fail:.4g} s: {sol.message}")
    states = sol.y.reshape(n, N, t.size).transpose(0, 2, 1)
    return states, {"method": "Radau", "nfev": int(sol.nfev), "njev": int(sol.njev), "nlu": int(sol.nlu),
                    "message": str(sol.message)}


def _linear_states(rig, x, duration_s, dt_s, command_g, model):
    """Exact ZOH propagation x_{k+1} = Phi x_k + Gamma n_cmd (states (n, m, N)), cached."""
    key = ("states", physics_key(rig), x.shape, x.tobytes(), duration_s, dt_s, command_g)
    hit = _STATES.get(key)
    if hit is None:
        hit = _propagate(model, _grid(duration_s, dt_s).size, dt_s, command_g)
        _STATES[key] = hit
        while len(_STATES) > _STATES_SIZE:
            _STATES.popitem(last=False)
    return hit

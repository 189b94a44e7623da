"""Aircraft-integrated model of Nam & Hong (2002) Sec. 4.2: airframe (Eq. 13) + pitch law (Fig. 1)
+ DDV taileron actuator (Eqs. 2-6) + load actuator with its QFT force loop (Fig. 3, Eqs. 7, 10, 11).

This module assembles the coupled linear state-space model, batched over valve samples, from the
rig file's optional ``aircraft:`` section (parsed by ``models.aircraft_section``).
Time simulation lives in ``models.simulate``.

Geometry and signs.  ``y_s`` is the horn (surface) travel in the DDV's sign (positive = positive
taileron deflection, delta_deg = (180/pi) y_s / R_H).  The load actuator works in the opposite sign
(Fig. 4B): its horn coordinate is x_A = -y_s and its positive force F pushes towards +x_A, i.e. it
opposes positive DDV travel, as the hinge moment does in Eq. 6.  Hence F_cmd = M_h / R_H.

Surface (Eq. 6):      M_L y_s'' = F_D - B_L y_s' - F,       F_D = K_EFF (z - y_s)       (see models.ddv)
Load actuator (massless piston, Fig. 4c; C_t = V_t/(4 beta), C_l = K_c + C_ip + C_ep/2):
                      F = A P_L = K_RL (Y_L - x_A),  Q_L = A Y_L' + C_t P_L' + C_l P_L
                  =>  F' = (Q_L + A y_s' - (C_l/A) F) / (A/K_RL + C_t/A)
Valve (Eq. 7 as spool dynamics): x_v'' + 2 zeta w_n x_v' + w_n^2 x_v = w_n^2 K_sv u,  Q_L = K_qi x_v
                      (nonlinear variant: Q_L from models.nonlinear, applied in models.simulate)
Force loop:           u = G(s) (F_ref - F),  F_ref = F(s) F_cmd     (Eq. 10 and 11)

With z frozen the load path u -> F is exactly ``models.load_actuator.plant_num_den``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .aircraft import DEG_PER_RAD
from .aircraft_section import AircraftConfig
from .servo_valve import as_samples
from .tf import controllable_canonical

__all__ = [
    "IntegratedModel", "ForceLoop", "force_loop", "integrated_model",
    "load_path",
    "LoadPath", "STATE_NAMES", "PitchLoopMargins", "pitch_loop", "pitch_loop_margins",
]

# --- the coupled linear model ------------------------------------------------------------------

_FIXED = ("alpha", "q", "xi", "paf", "spool", "spool_rate", "ddv_z", "y_s", "y_s_rate", "force",
          "valve_spool", "valve_spool_rate")
AL, Q, XI, W, SV, SVD, Z, YS, YSD, F, XV, XVD = range(len(_FIXED))
#: names of the fixed states; the controller's and pre-filter's states follow (``ctrl0``, ``pre0`` ...)
STATE_NAMES = _FIXED


def _ss(tf) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Controllable-canonical realisation of a RationalTF; (A, B, C, D).

    The realisation of ``scipy.signal.tf2ss``: its ``normalize`` (leading zeros of the denominator
    dropped, leading numerator coefficients of magnitude <= 1e-14 after division by the
    denominator's lead dropped), then ``models.tf.controllable_canonical``; written out because
    importing scipy.signal costs ~0.5 s of every qualification that simulates.
    tests/test_sim_model.py checks it equals tf2ss's output exactly."""
    num = np.atleast_1d(np.asarray(tf.num_array, dtype=float))
    den = np.atleast_1d(np.asarray(tf.den_array, dtype=float))
    if not np.any(den != 0):
        raise ValueError("Denominator must have at least one nonzero element.")
    den = den[int(np.argmax(den != 0)):]
    lead = 0
    while lead < num.size - 1 and abs(num[lead] / den[0]) <= 1e-14:
        lead += 1
    a, b, c, d = controllable_canonical(num[lead:], den)
    if den.size == 1:                  # tf2ss gives a static gain one zero state
        return np.zeros((1, 1)), np.zeros(1), np.zeros(1), d
    return a, b, c, d


@dataclass(frozen=True)
class LoadPath:
    """Load actuator + surface + DDV springs, the frozen-DDV sub-model (states y_s, y_s', F, x_v, x_v').

    ``a`` (n, 5, 5); inputs ``b_u`` (n, 5) for the controller output u [V] and ``b_z`` (n, 5) for the
    DDV piston position z [in]; ``c_force`` (5,) reads F.
    """

    a: np.ndarray
    b_u: np.ndarray
    b_z: np.ndarray
    c_force: np.ndarray


_LP = (YS, YSD, F, XV, XVD)


def load_path(rig, samples) -> LoadPath:
    """Eq. 6-8 mechanics and the load actuator (module docstring), batched over valve samples."""
    x = as_samples(samples)
    act = rig.actuator
    n = x.shape[0]
    kq, wn, zt = x[:, 0], x[:, 1], x[:, 2]
    a_ = np.zeros((n, 5, 5))
    bu = np.zeros((n, 5))
    bz = np.zeros((n, 5))
    ysi, ydi, fi, xvi, xdi = range(5)
    A, krl, ml = act.piston_area, act.rod_stiffness, act.surface_mass
    h = 1.0 / (A / krl + act.oil_compliance / A)
    keff = act.effective_stiffness
    a_[:, ysi, ydi] = 1.0
    a_[:, ydi, ysi] = -keff / ml
    a_[:, ydi, ydi] = -act.surface_damping / ml
    a_[:, ydi, fi] = -1.0 / ml
    bz[:, ydi] = keff / ml
    a_[:, fi, xvi] = h * kq
    a_[:, fi, ydi] = h * A
    a_[:, fi, fi] = -h * act.leakage / A
    a_[:, xvi, xdi] = 1.0
    a_[:, xdi, xvi] = -wn**2
    a_[:, xdi, xdi] = -2.0 * zt * wn
    bu[:, xdi] = wn**2 * act.amplifier_gain
    c = np.zeros(5)
    c[fi] = 1.0
    return LoadPath(a_, bu, bz, c)


@dataclass(frozen=True)
class ForceLoop:
    """The load simulator's force loop with the DDV piston as an input (Fig. 3, lower part).

    States: the five of :class:`LoadPath`, then G(s)'s, then F(s)'s (controllable canonical forms).
    Inputs ``b_fcmd`` (n, k) for the force command F_cmd [lbf] and ``b_z`` (n, k) for the DDV
    piston z [in]; ``c_force`` (k,) reads the load-cell force F.  With z = 0, F/F_cmd is the
    closed loop T = F(s) L/(1 + L) of ``models.loop``.
    """

    a: np.ndarray
    b_fcmd: np.ndarray
    b_z: np.ndarray
    c_force: np.ndarray


def force_loop(rig, samples) -> ForceLoop:
    """Load path + force controller G (Eq. 10, or any proper G such as Eq. 12) on F_ref - F, with the
    pre-filter F(s) (Eq. 11, optional), batched."""
    x = as_samples(samples)
    n = x.shape[0]
    lp = load_path(rig, x)
    ga, gb, gc, gd = _ss(rig.controller)
    if rig.prefilter is not None:
        pa, pb, pc, pd = _ss(rig.prefilter)
    else:
        pa, pb, pc, pd = np.zeros((0, 0)), np.zeros(0), np.zeros(0), 1.0
    ng, npf = ga.shape[0], pa.shape[0]
    k = 5 + ng + npf
    gi, pi = np.arange(5, 5 + ng), np.arange(5 + ng, k)
    a = np.zeros((n, k, k))
    a[:, :5, :5] = lp.a
    bf = np.zeros((n, k))
    bz = np.zeros((n, k))
    bz[:, :5] = lp.b_z
    # pre-filter: x_p' = A_p x_p + B_p F_cmd, F_ref = C_p x_p + D_p F_cmd
    a[:, pi[:, None], pi[None, :]] = pa
    bf[:, pi] = pb
    # controller: x_g' = A_g x_g + B_g (F_ref - F), u = C_g x_g + D_g (F_ref - F)  (Eq. 12's lead is biproper)
    a[:, gi[:, None], pi[None, :]] = np.outer(gb, pc)
    a[:, gi, 2] -= gb
    a[:, gi[:, None], gi[None, :]] += ga
    bf[:, gi] += gb * pd
    # valve amplifier: u -> x_v''
    bu = lp.b_u[:, 4][:, None]
    a[:, 4, gi] += bu * gc[None, :]
    a[:, 4, pi] += bu * (gd * pc)[None, :]
    a[:, 4, 2] -= bu[:, 0] * gd
    bf[:, 4] += bu[:, 0] * gd * pd
    c = np.zeros(k)
    c[2] = 1.0
    return ForceLoop(a, bf, bz, c)


@dataclass(frozen=True)
class IntegratedModel:
    """Coupled linear model, batched: x' = a x + b_cmd n_cmd (n_cmd in g).

    ``a = a_open + b_v c_dcmd`` (outer product per sample): the loop broken at the DDV command
    (``b_v`` injects delta_cmd in deg, ``c_dcmd`` reads the law's output) gives the pitch loop seen at
    the actuator input.  ``outputs[name]`` (n, N) rows read named signals as ``outputs[name] @ x``.
    ``flow`` describes where the valve flow enters (for the nonlinear variant).
    """

    a: np.ndarray
    a_open: np.ndarray
    b_cmd: np.ndarray
    b_v: np.ndarray
    c_dcmd: np.ndarray
    outputs: dict
    state_names: tuple
    flow_coefficient: np.ndarray   # (n,) h: dF/dt per unit flow Q_L (lbf/s per in^3/s)
    flow_gain: np.ndarray          # (n,) K_qi, in^3/s/mA

    @property
    def n_states(self) -> int:
        return self.a.shape[-1]

    def poles(self) -> np.ndarray:
        """Closed-loop eigenvalues (n, N), rad/s."""
        return np.linalg.eigvals(self.a)


def _require_aircraft(rig) -> AircraftConfig:
    if rig.aircraft is None:
        from .errors import InputError

        raise InputError.single(rig.file, None, "aircraft", "the rig has no 'aircraft:' section",
                                None, "an aircraft section (see docs/integrated-simulation.md)")
    return rig.aircraft


def integrated_model(rig, samples, *, load_model: str = "hydraulic",
                     force_lag_s: float | None = None) -> IntegratedModel:
    """Assemble the coupled model for every valve sample.

    ``load_model="force_source"`` (tests only) replaces the load actuator by an idealised force
    source F' = (F_cmd - F)/force_lag_s acting on the same surface: the limit of a perfect, rigid,
    infinitely fast load actuator as ``force_lag_s -> 0``.
    """
    ac = _require_aircraft(rig)
    if load_model not in ("hydraulic", "force_source"):
        raise ValueError(f"load_model must be 'hydraulic' or 'force_source'. Found: {load_model!r}")
    x = as_samples(samples)
    n = x.shape[0]
    act, air, hm, law, ddv = rig.actuator, ac.airframe, ac.hinge, ac.law, ac.ddv
    fl = force_loop(rig, x)
    ng = _ss(rig.controller)[0].shape[0]          # same realisation as in force_loop
    npf = fl.a.shape[-1] - 5 - ng
    G0 = len(_FIXED)
    P0 = G0 + ng
    N = P0 + npf
    names = _FIXED + tuple(f"ctrl{i}" for i in range(ng)) + tuple(f"pre{i}" for i in range(npf))

    def row():
        return np.zeros(N)

    kdeg = DEG_PER_RAD / hm.horn_radius_in          # deg of surface per in of horn travel
    e = np.eye(N)
    nz = air.nz_row[0] * e[AL] + air.nz_delta * kdeg * e[YS]
    delta = kdeg * e[YS]
    m_dem = hm.per_alpha * e[AL] + hm.per_delta_deg * delta
    f_cmd = m_dem / hm.horn_radius_in
    keff = act.effective_stiffness
    kact = act.chamber_stiffness_1 + act.chamber_stiffness_2
    f_ddv = keff * (e[Z] - e[YS])
    lvdt = e[Z] - f_ddv / kact
    u_c = law.g_nz * nz + law.g_q * e[Q] - law.g_i * e[XI]
    c_dcmd = law.paf_high_frequency_gain * (u_c + (law.paf_zero - law.paf_pole) * e[W])

    a = np.zeros((N, N))
    b_cmd = row()
    b_v = row()
    # airframe, Eq. 13, driven by the actual surface deflection
    a[AL, AL], a[AL, Q], a[AL, YS] = air.z_w, 1.0, air.z_delta_over_v * kdeg
    a[Q, AL], a[Q, Q], a[Q, YS] = air.m_alpha, air.m_q, air.m_delta * kdeg
    # pitch law, Fig. 1
    a[XI] = -nz
    b_cmd[XI] = 1.0
    a[W] = u_c
    a[W, W] -= law.paf_pole
    # DDV inner (spool) and outer (ram LVDT) loops; b_v carries delta_cmd [deg] -> y_cmd [in]
    ws, zs = ddv.spool_frequency_rad_s, ddv.spool_damping
    a[SV, SVD] = 1.0
    a[SVD] = -ws**2 * ddv.outer_loop_gain * lvdt
    a[SVD, SV] -= ws**2
    a[SVD, SVD] -= 2.0 * zs * ws
    b_v[SVD] = ws**2 * ddv.outer_loop_gain * hm.horn_radius_in / DEG_PER_RAD
    a[Z, SV] = ddv.flow_gain / ddv.piston_area_in2
    a = np.broadcast_to(a, (n, N, N)).copy()
    # force loop (surface mass, DDV springs, load actuator, valve, G(s), F(s)): inputs F_cmd and z
    S = np.array(_LP + tuple(range(G0, N)))
    a[:, S[:, None], S[None, :]] = fl.a
    a[:, S, Z] += fl.b_z
    a[:, S, :] += fl.b_fcmd[:, :, None] * f_cmd[None, None, :]
    lp = load_path(rig, x)
    h = lp.a[:, 2, 3] / x[:, 0]                  # dF/dt per unit flow
    if load_model == "force_source":
        if force_lag_s is None or not (force_lag_s > 0 and math.isfinite(force_lag_s)):
            raise ValueError(f"force_lag_s must be a positive finite number. Found: {force_lag_s!r}")
        a[:, F, :] = (f_cmd - e[F])[None, :] / force_lag_s
    a_open = a.copy()
    a = a_open + b_v[None, :, None] * c_dcmd[None, None, :]

    outputs = {
        "nz_g": nz, "alpha_rad": e[AL], "q_rad_s": e[Q], "delta_deg": delta, "delta_cmd_deg": c_dcmd,
        "ddv_travel_in": e[YS] + f_ddv / act.ddv_rod_stiffness,        # absolute ram Y_P
        "ddv_lvdt_in": lvdt,                                            # Y_P/B
        "load_travel_in": -e[YS],                                        # x_A, load actuator's sign
        "load_piston_in": -e[YS] + e[F] / act.rod_stiffness,             # Y_L
        "force_lbf": e[F], "force_command_lbf": f_cmd,
        "moment_demand_lbf_in": m_dem, "moment_replicated_lbf_in": hm.horn_radius_in * e[F],
        "load_pressure_psi": e[F] / act.piston_area, "valve_spool_mA": e[XV],
    }
    return IntegratedModel(a, a_open, np.broadcast_to(b_cmd, (n, N)).copy(), b_v, c_dcmd,
                           {k: v.copy() for k, v in outputs.items()}, names, h, x[:, 0].copy())


# --- the pitch loop broken at the actuator input -----------------------------------------------

@dataclass(frozen=True)
class PitchLoopMargins:
    """Stability margins of L(s) = -c_dcmd (sI - A_open)^-1 b_v (loop broken at the DDV command).

    The airframe is unstable, so the loop is conditionally stable: it has an upper gain margin
    (gain increase to instability, dB > 0) and a lower one (gain reduction, dB < 0).
    """

    upper_gain_margin_db: float | None     # None when no -180 deg crossing with |L| < 1
    lower_gain_margin_db: float | None     # None when no -180 deg crossing with |L| > 1
    phase_margin_deg: float | None         # the smallest over the gain crossovers
    gain_crossover_rad_s: float | None
    closed_loop_poles: np.ndarray

    @property
    def stable(self) -> bool:
        return bool(np.all(self.closed_loop_poles.real < 0))


def pitch_loop(rig, sample):
    """The pitch loop at the actuator input for one valve sample, as a python-control StateSpace."""
    import control

    m = integrated_model(rig, as_samples(sample)[:1])
    return control.ss(m.a_open[0], m.b_v[:, None], -m.c_dcmd[None, :], 0.0)


def pitch_loop_margins(rig, sample) -> PitchLoopMargins:
    """Gain and phase margins at the actuator input (python-control ``stability_margins``)."""
    import control

    loop = pitch_loop(rig, sample)
    with np.errstate(over="ignore", invalid="ignore"):   # python-control's polynomial search overflows harmlessly
        gm, pm, _, _, wgc, _ = control.stability_margins(loop, returnall=True)
    gm = np.atleast_1d(np.asarray(gm, dtype=float))
    pm = np.atleast_1d(np.asarray(pm, dtype=float))
    wgc = np.atleast_1d(np.asarray(wgc, dtype=float))
    up = gm[np.isfinite(gm) & (gm > 1.0)]
    lo = gm[np.isfinite(gm) & (gm > 0.0) & (gm < 1.0)]
    ok = np.isfinite(pm)
    k = int(np.argmin(np.abs(pm[ok]))) if ok.any() else None
    m = integrated_model(rig, as_samples(sample)[:1])
    return PitchLoopMargins(
        float(20.0 * np.log10(up.min())) if up.size else None,
        float(20.0 * np.log10(lo.max())) if lo.size else None,
        float(pm[ok][k]) if k is not None else None,
        float(wgc[ok][k]) if k is not None and wgc.size == pm.size else None,
        m.poles()[0],
    )

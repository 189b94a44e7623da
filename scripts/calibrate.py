#!/usr/bin/env python3
"""Calibrate the load-actuator parameters that Nam & Hong (2002) do not give.

The paper's own evidence about its design (docs/calibration.md, items a-e):

  a. the nominal loop L0 = G P0 at 10 rad/s sits on its tracking bound (how G's DC gain was set);
  b. all 8 extreme cases are closed-loop stable with G (default rig) and with K (lead rig);
  c. the 8 extreme closed loops lie almost within T_L/T_U up to 200 Hz, leaving them slightly
     around 10 Hz and above 200 Hz;
  d. the 904 rad/s template slightly penetrates the 2 dB M-circle;
  e. the lead design K meets the specs on its mid-value plant but spreads far more over the 8
     cases (step overshoot / settling) than the QFT design.

Free parameters (log-scaled, physical bounds): amplifier gain K_sv, surface mass M_L, surface
damping c, oil volume V_t, internal leakage C_ip.  Everything the paper prints (G, F, K, T_L,
T_U, the Eq. 7 ranges, K_RL, P_S) is never touched.  The optimiser is Nelder-Mead from fixed
starting points (deterministic, no random draws).

Usage:
    python3 scripts/calibrate.py            # fit, print residuals, write models/calibration_result.json
    python3 scripts/calibrate.py --write-rigs   # ... and write the fitted values into both rig files
    python3 scripts/calibrate.py --evaluate     # no fit: evaluate the rig files as they are
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import expm
from scipy.optimize import minimize

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dlsq import models  # noqa: E402
from dlsq.models.nonlinear import _realise, linearise  # noqa: E402

RESULT_PATH = ROOT / "models" / "calibration_result.json"
SENSITIVITY_PATH = ROOT / "models" / "calibration_sensitivity_relaxed_a.json"
RIG_FILES = (ROOT / "models" / "rigs" / "nam-hong-2002.yaml", ROOT / "models" / "rigs" / "nam-hong-2002-lead.yaml")

#: Free parameters: name -> (low, high, unit) physical bounds (see docs/calibration.md for why).
FREE = {
    "surface_mass": (0.1, 20.0, "lbf*s^2/in"),
    "surface_damping": (10.0, 5000.0, "lbf*s/in"),
    "total_volume": (5.0, 60.0, "in^3"),
    "flow_pressure_coefficient": (1.0e-6, 1.0e-3, "in^3/s/psi"),
    "backup_stiffness": (1.0e4, 2.0e6, "lbf/in"),
}
#: Solved, not searched: K_sv puts L0(j10) exactly on its tracking bound (item a).
SOLVED = {"amplifier_gain": (0.1, 30.0, "mA/V")}
#: Fixed starting points in the unit cube of log-parameters (deterministic multi-start).
STARTS = ((0.5, 0.5, 0.5, 0.5, 0.5), (0.3, 0.7, 0.4, 0.3, 0.3), (0.7, 0.3, 0.6, 0.6, 0.15))

A_SCALE_DB = 0.1            # item a residual scale (dB) of the primary fit (there a is solved exactly anyway)
A_SCALE_RELAXED_DB = 1.0    # ... of the --relax-a sensitivity run
KSV_START_UNIT = 0.596      # K_sv = 3 mA/V (the provisional value) in the log unit interval of SOLVED
MAXFEV = 300

TEMPLATE_FREQS = (10, 17.5, 30.8, 54.1, 95.1, 293.2, 514.8, 904, 1198, 1587.4, 2103.5, 2787.5, 3693.8, 4894.7)
STABILITY_MARGIN_RAD_S = 20.0   # b: every closed-loop pole at Re(s) <= -20 rad/s (settles within ~0.2 s)
STEP_T_END, STEP_DT = 0.2, 5e-5


# ----------------------------------------------------------------------------- tracking bound
def tracking_bound_db(rig, omega_rad_s: float, phases_deg) -> np.ndarray:
    """Magnitude (dB) of the tracking bound at ``omega`` for each nominal-loop phase (shared QFT code)."""
    from dlsq.models.qft import tracking_bound

    return np.asarray(tracking_bound(rig, omega_rad_s, np.atleast_1d(np.asarray(phases_deg, float))), dtype=float)


# ----------------------------------------------------------------------------- step responses
@dataclass(frozen=True)
class StepMetrics:
    overshoot_pct: np.ndarray     # (n,) peak over final value, %
    settling_s: np.ndarray        # (n,) last exit from the +-2 % band of the final value (<= window)
    settled: np.ndarray           # (n,) bool: inside the band at the end of the window
    steady_error_pct: np.ndarray  # (n,) |1 - T(0)| in %


def _step_of(a, b, c, t):
    """y(t) = c x(t) for dx/dt = a x + b, x(0) = 0.  Modal form when the eigenvectors are well
    conditioned (fast, exact); exact zero-order-hold recursion with expm otherwise."""
    lam, vec = np.linalg.eig(a)
    if np.linalg.cond(vec) < 1e8 and np.all(np.abs(lam) > 1e-9):
        bt = np.linalg.solve(vec, b.astype(complex))
        ct = c @ vec
        return np.real(((ct * bt / lam)[None, :] * (np.exp(np.outer(t, lam)) - 1.0)).sum(axis=1))
    n = a.shape[0]
    dt = t[1] - t[0]
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n] = a * dt, b * dt
    e = expm(big)
    phi, gam = e[:n, :n], e[:n, n]
    x = np.zeros(n)
    y = np.empty(t.size)
    for k in range(t.size):
        y[k] = c @ x
        x = phi @ x + gam
    return y


def step_metrics(rig, samples) -> StepMetrics:
    """Linear unit-step responses of T = F L/(1+L) (L/(1+L) without pre-filter), exact
    zero-order-hold discretisation of the physical state space (well conditioned)."""
    ag, bg, cg, dg = _realise(rig.controller)
    af, bf, cf, df = _realise(rig.prefilter)
    ng, nf = ag.shape[0], af.shape[0]
    steps = int(round(STEP_T_END / STEP_DT))
    t = np.arange(steps + 1) * STEP_DT
    ys = []
    for s in models.as_samples(samples):
        lm = linearise(rig.actuator, s)
        ap, bp, cp = lm.a, lm.b, lm.c
        n = 5 + ng + nf
        a = np.zeros((n, n))
        b = np.zeros((n, 1))
        # u = Cg xg + Dg (Cf xf + Df r - Cp xp)
        a[:5, :5] = ap - bp @ dg @ cp
        a[:5, 5:5 + ng] = bp @ cg
        a[5:5 + ng, :5] = -bg @ cp
        a[5:5 + ng, 5:5 + ng] = ag
        if nf:
            a[:5, 5 + ng:] = bp @ dg @ cf
            a[5:5 + ng, 5 + ng:] = bg @ cf
            a[5 + ng:, 5 + ng:] = af
            b[5 + ng:] = bf
        b[:5] += bp @ dg * df[0, 0]
        b[5:5 + ng] += bg * df[0, 0]
        ys.append(_step_of(a, b[:, 0], np.concatenate([cp[0], np.zeros(ng + nf)]), t))
    y = np.array(ys)
    lp = rig.loops(samples)
    tdc = lp.closed_num[:, -1] / lp.closed_den[:, -1]
    os_ = 100 * (y.max(axis=1) / tdc - 1.0)
    outside = np.abs(y / tdc[:, None] - 1.0) > 0.02
    last = np.where(outside.any(axis=1), t[np.minimum(outside.shape[1] - 1,
                                                      outside.shape[1] - np.argmax(outside[:, ::-1], axis=1))], 0.0)
    return StepMetrics(np.maximum(os_, 0.0), last, ~outside[:, -1], 100 * np.abs(1 - tdc))


# ----------------------------------------------------------------------------- evidence a-e
def _db(x):
    return 20 * np.log10(np.abs(x))


def _box_grid(rig, n=5):
    g = np.linspace(0.0, 1.0, n)
    return rig.box.to_unit(np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3))


def _bandwidth_hz(rig, sample):
    w = np.logspace(0, 4, 2000)
    t = np.abs(rig.frequency_response(sample[None], w).closed_loop[0])
    below = np.nonzero(t < abs(t[0]) / math.sqrt(2))[0]
    return w[below[0]] / (2 * math.pi) if below.size else math.inf


def evidence(rig, lead) -> dict:
    """The quantities of items a-e for a rig (QFT G, F) and its lead twin (K, no F)."""
    out = {}
    # a: nominal loop at 10 rad/s against its tracking bound
    l0 = rig.frequency_response(rig.nominal()[None], [10.0]).open_loop[0, 0]
    ph = float(np.degrees(np.angle(l0)))
    bound = float(tracking_bound_db(rig, 10.0, [ph])[0])
    out["a_L0_10_db"] = float(_db(l0))
    out["a_L0_10_phase_deg"] = ph
    out["a_bound_10_db"] = bound
    out["a_L0_minus_bound_db"] = float(_db(l0)) - bound
    # b: explicit stability of the 8 extreme cases
    v = rig.box.vertices()
    for key, r in (("G", rig), ("K", lead)):
        roots = [np.roots(c) for c in r.loops(v).char_poly]
        out[f"b_rightmost_pole_{key}_rad_s"] = float(max(np.max(z.real) for z in roots))
    # c: closed-loop excursion outside T_L/T_U (dB, > 0 means outside) for the 8 vertices
    w = 2 * np.pi * np.logspace(-1, np.log10(800), 500)
    t = _db(rig.frequency_response(v, w).closed_loop)
    exc = np.maximum(t - _db(rig.upper_bound.freqresp(w)), _db(rig.lower_bound.freqresp(w)) - t).max(axis=0)
    f = w / (2 * np.pi)
    near10 = (f >= 5) & (f <= 20)
    out["c_excursion_near_10hz_db"] = float(exc[near10].max())
    out["c_excursion_elsewhere_below_200hz_db"] = float(exc[(f <= 200) & ~near10].max())
    out["c_excursion_above_200hz_db"] = float(exc[f > 200].max())
    out["c_worst_below_200hz_at_hz"] = float(f[f <= 200][np.argmax(exc[f <= 200])])
    # d: M-circle at the template frequencies, over a 5^3 grid of the box
    grid = _box_grid(rig)
    comp = _db(rig.frequency_response(grid, np.array(TEMPLATE_FREQS, float)).complementary).max(axis=0)
    i904 = TEMPLATE_FREQS.index(904)
    out["d_max_comp_904_db"] = float(comp[i904])
    out["d_max_comp_other_templates_db"] = float(np.delete(comp, i904).max())
    # e: lead on its mid plant vs its spread over the 8 cases, against QFT's spread
    mid = lead.nominal()
    sm_mid = step_metrics(lead, mid[None])
    sm_k = step_metrics(lead, v)
    sm_g = step_metrics(rig, v)
    out["e_lead_mid_overshoot_pct"] = float(sm_mid.overshoot_pct[0])
    out["e_lead_mid_settling_s"] = float(sm_mid.settling_s[0])
    out["e_lead_mid_settled"] = int(sm_mid.settled[0])
    out["e_lead_mid_steady_error_pct"] = float(sm_mid.steady_error_pct[0])
    out["e_lead_mid_bandwidth_hz"] = float(_bandwidth_hz(lead, mid))
    out["e_lead_max_overshoot_pct"] = float(sm_k.overshoot_pct.max())
    out["e_lead_max_settling_s"] = float(sm_k.settling_s.max())
    out["e_lead_unsettled_cases"] = int(np.sum(~sm_k.settled))
    out["e_qft_unsettled_cases"] = int(np.sum(~sm_g.settled))
    out["e_qft_max_overshoot_pct"] = float(sm_g.overshoot_pct.max())
    out["e_qft_max_settling_s"] = float(sm_g.settling_s.max())
    return out


def _hinge(x):
    return max(0.0, x)


def residuals(ev: dict, a_scale_db: float = A_SCALE_DB) -> dict:
    """Normalised residuals (0 = reproduced; each scale says what '1' means)."""
    return {
        # a: on the bound (scale a_scale_db)
        "a": ev["a_L0_minus_bound_db"] / a_scale_db,
        # b: hard constraint, scale 5 rad/s
        "b_G": 10 * _hinge(ev["b_rightmost_pole_G_rad_s"] + STABILITY_MARGIN_RAD_S) / 5.0,
        "b_K": 10 * _hinge(ev["b_rightmost_pole_K_rad_s"] + STABILITY_MARGIN_RAD_S) / 5.0,
        # c: "almost within" below 200 Hz (0.25 dB allowed) except a slight (0.05-1 dB) exit near 10 Hz,
        #    and out of the bounds above 200 Hz (at least 0.5 dB)
        "c_elsewhere": _hinge(ev["c_excursion_elsewhere_below_200hz_db"] - 0.25) / 0.25,
        "c_near10_low": _hinge(0.05 - ev["c_excursion_near_10hz_db"]) / 0.05,
        "c_near10_high": _hinge(ev["c_excursion_near_10hz_db"] - 1.0) / 0.25,
        "c_above200": _hinge(0.5 - ev["c_excursion_above_200hz_db"]) / 0.5,
        # d: "slightly penetrates": 2.0-2.5 dB at 904 rad/s, the other templates outside the 2 dB circle
        "d_904": (ev["d_max_comp_904_db"] - 2.25) / 0.25,
        "d_other": _hinge(ev["d_max_comp_other_templates_db"] - 2.0) / 0.25,
        # e: lead meets the specs on its mid plant ...
        "e_mid_overshoot": _hinge(ev["e_lead_mid_overshoot_pct"] - 1.5) / 0.5,
        "e_mid_steady": _hinge(ev["e_lead_mid_steady_error_pct"] - 1.0) / 0.2,
        "e_mid_bandwidth": _hinge(35.0 - ev["e_lead_mid_bandwidth_hz"]) / 2.0,
        # ... but spreads far more over the 8 cases: max overshoot >= 3x QFT's and >= 3 %
        "e_spread": _hinge(max(3.0, 3.0 * ev["e_qft_max_overshoot_pct"]) - ev["e_lead_max_overshoot_pct"]) / 1.0,
    }


def objective_value(res: dict) -> float:
    return float(sum(v * v for v in res.values()))


# ----------------------------------------------------------------------------- fit
def solve_amplifier_gain(rig) -> float:
    """K_sv that puts |L0(j10)| on the 10 rad/s tracking bound (item a), exact in one step."""
    l0 = rig.frequency_response(rig.nominal()[None], [10.0]).open_loop[0, 0]
    bound = float(tracking_bound_db(rig, 10.0, [np.degrees(np.angle(l0))])[0])
    return rig.actuator.amplifier_gain * 10 ** ((bound - float(_db(l0))) / 20)


def _rigs_with(base, lead, values: dict):
    r = base.with_actuator(**values)
    if "amplifier_gain" not in values:
        ksv = solve_amplifier_gain(r)
        r = r.with_actuator(amplifier_gain=ksv)
    return r, lead.with_actuator(**{**values, "amplifier_gain": r.actuator.amplifier_gain})


def _space(relax_a: bool) -> dict:
    return {**FREE, **SOLVED} if relax_a else FREE


def _from_unit(u, relax_a=False):
    out = {}
    for (k, (lo, hi, _)), x in zip(_space(relax_a).items(), np.clip(u, 0.0, 1.0)):
        out[k] = float(math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo))))
    return out


def _to_unit(values, relax_a=False):
    return np.array([(math.log(values[k]) - math.log(lo)) / (math.log(hi) - math.log(lo))
                     for k, (lo, hi, _) in _space(relax_a).items()])


def fit(base, lead, relax_a=False, verbose=True):
    """Deterministic multi-start bounded Nelder-Mead.  ``relax_a``: K_sv searched too and item a
    weighted like the others (scale A_SCALE_RELAXED_DB) instead of solved exactly."""
    space = _space(relax_a)
    a_scale = A_SCALE_RELAXED_DB if relax_a else A_SCALE_DB

    def f(u):
        r, l = _rigs_with(base, lead, _from_unit(u, relax_a))
        lo, hi, _ = SOLVED["amplifier_gain"]
        ksv = r.actuator.amplifier_gain
        penalty = (100 * math.log(lo / ksv)) ** 2 if ksv < lo else (100 * math.log(ksv / hi)) ** 2 if ksv > hi else 0.0
        try:
            return objective_value(residuals(evidence(r, l), a_scale)) + penalty
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            return 1e6
    best = None
    starts = [tuple(s) + ((KSV_START_UNIT,) if relax_a else ()) for s in STARTS]
    for start in starts:
        res = minimize(f, np.array(start), method="Nelder-Mead", bounds=[(0, 1)] * len(space),
                       options={"xatol": 1e-4, "fatol": 1e-6, "maxfev": MAXFEV})
        if verbose:
            print(f"start {start}: objective {res.fun:.6g} after {res.nfev} evaluations", flush=True)
        if best is None or res.fun < best.fun:
            best = res
    values = _from_unit(best.x, relax_a)
    values["amplifier_gain"] = _rigs_with(base, lead, values)[0].actuator.amplifier_gain
    return values, best, starts


def _fmt(v: float) -> str:
    return f"{v:.6g}" if abs(v) >= 1e-3 else f"{v:.4e}"


#: Source strings written next to the calibrated values (the "why" is in docs/calibration.md).
SOURCES = {
    "surface_mass": "calibrated: scripts/calibrate.py, objective a-e (docs/calibration.md); M_L = J/R_H^2, flywheel inertia at the horn radius",
    "surface_damping": "calibrated: scripts/calibrate.py, objective a-e (docs/calibration.md); B_L of Eq. 6 with the held DDV's damping",
    "total_volume": "calibrated: scripts/calibrate.py, objective a-e (docs/calibration.md); both chambers plus manifold",
    "flow_pressure_coefficient": "calibrated: scripts/calibrate.py, objective a-e (docs/calibration.md); K_c at null",
    "backup_stiffness": "calibrated: scripts/calibrate.py, objective a-e (docs/calibration.md); backup structure K_B (Eq. 4, 8)",
    "amplifier_gain": "calibrated: scripts/calibrate.py, solved so that L0(j10) = G P0 sits on its tracking bound (item a, Sec. 3.2)",
}


def write_rig_values(values: dict, files=RIG_FILES) -> None:
    """Targeted line edits of ``  <name>: {value: X, unit: U, source: "..."}`` in the
    load_actuator section of each rig file; every other line stays as it is."""
    for path in files:
        text = path.read_text(encoding="utf-8")
        for k, v in values.items():
            pat = re.compile(rf'^(  {k}: \{{value: )([^,]+)(, unit: [^,]+, source: )"[^"\n]*"(\}})\s*$', re.M)
            text, n = pat.subn(lambda m: f'{m.group(1)}{_fmt(v)}{m.group(3)}"{SOURCES[k]}"{m.group(4)}', text)
            if n != 1:
                raise SystemExit(f"{path}: expected one line for load_actuator.{k}, found {n}")
        path.write_text(text, encoding="utf-8")


def apply_result(path: Path) -> dict:
    """Write the values of a stored result into both rig files (no fit)."""
    stored = json.loads(path.read_text(encoding="utf-8"))
    values = {k: e["value"] for k, e in {**stored["free_parameters"], **stored["solved_parameters"]}.items()}
    write_rig_values(values)
    return values


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evaluate", action="store_true", help="evaluate the rig files, no fit")
    ap.add_argument("--write-rigs", action="store_true", help="write fitted values into both rig files")
    ap.add_argument("--relax-a", action="store_true",
                    help=f"sensitivity run: K_sv searched, item a weighted at {A_SCALE_RELAXED_DB} dB "
                         f"(writes {SENSITIVITY_PATH.name}; never the rig files)")
    ap.add_argument("--apply", type=Path, metavar="RESULT_JSON",
                    help="write the values stored in RESULT_JSON into both rig files, then evaluate")
    args = ap.parse_args(argv)
    if args.apply:
        print("applied:", json.dumps(apply_result(args.apply), indent=1))
        args.evaluate = True
    base, lead = models.load_rig(RIG_FILES[0]), models.load_rig(RIG_FILES[1])
    a_scale = A_SCALE_RELAXED_DB if args.relax_a else A_SCALE_DB
    if args.evaluate:
        values = {k: getattr(base.actuator, k) for k in (*FREE, *SOLVED)}
        opt = starts = None
    else:
        values, opt, starts = fit(base, lead, relax_a=args.relax_a)
        # the rounded values that go into the files; K_sv re-solved after rounding the others so
        # that item a holds for exactly the values written
        values = {k: float(_fmt(v)) for k, v in values.items() if k in _space(args.relax_a)}
        if not args.relax_a:
            values["amplifier_gain"] = float(_fmt(_rigs_with(base, lead, values)[0].actuator.amplifier_gain))
    r, l = _rigs_with(base, lead, values)
    ev = evidence(r, l)
    res = residuals(ev, a_scale)
    print("values:", json.dumps(values, indent=1))
    print("evidence:", json.dumps(ev, indent=1))
    print("residuals:", json.dumps(res, indent=1))
    print(f"objective: {objective_value(res):.6g}")
    if not args.evaluate:
        out = {
            "script": "scripts/calibrate.py" + (" --relax-a" if args.relax_a else ""),
            "free_parameters": {k: {"value": values[k], "unit": v[2], "bounds": list(v[:2])}
                                for k, v in _space(args.relax_a).items()},
            "solved_parameters": {} if args.relax_a else
            {k: {"value": values[k], "unit": SOLVED[k][2], "rule": "item a exactly"} for k in SOLVED},
            "a_scale_db": a_scale,
            "optimiser": {"method": "Nelder-Mead (scipy), bounded, log-scaled unit cube", "starts": [list(s) for s in starts],
                          "max_evaluations_per_start": MAXFEV, "best_run_evaluations": int(opt.nfev),
                          "message": str(opt.message)},
            "evidence": ev,
            "residuals": res,
            "objective": objective_value(res),
        }
        path = SENSITIVITY_PATH if args.relax_a else RESULT_PATH
        path.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {path.relative_to(ROOT)}")
        if args.write_rigs and not args.relax_a:
            write_rig_values(values)
            print("wrote", ", ".join(str(p.relative_to(ROOT)) for p in RIG_FILES))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""``dlsq calibrate``: global, seeded search of the load-actuator parameters the paper leaves out.

Free parameters (``FREE``) are searched in log scale inside physical bounds, each with its reason;
``FIXED`` are assumptions written into the rig with theirs.  The objective is the weighted sum of
squares of the named residuals of ``dlsq.verification.calibration.evidence.RESIDUALS`` (each with its sentence of
Nam & Hong 2002 and its scale); a *priority* (``PRIORITIES``) is a set of weights on them.  The
search is ``scipy.optimize.differential_evolution`` with a fixed seed, ``updating='deferred'`` and
a vectorised objective (one call evaluates the whole population), so the result is deterministic.
What the calibration never touches: G, F, K, T_L, T_U, the Eq. 7 ranges, K_RL, P_S, A.
"""
from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dlsq.models.rig import RIGS_DIR, load_rig
from dlsq.verification.calibration.evidence import RESIDUALS, BoundTable, Candidates, cost, evaluate, residuals

__all__ = ["Bound", "FREE", "FIXED", "PRIORITIES", "DE_SETTINGS", "fit", "evaluate_values", "summary",
           "write_rig_values", "RESULT_PATH", "round_value", "integrated_evidence", "dump", "shipped_rig_files",
           "yaml_number",
           "free_bounds"]

#: the shipped calibration record: rig data, so it lives beside the rig files in models/
RESULT_PATH = RIGS_DIR.parent / "calibration_result.json"


@dataclass(frozen=True)
class Bound:
    low: float
    high: float
    unit: str
    reason: str


#: Searched parameters: physical bounds and why (docs/calibration.md, section 2, says more).
FREE = {
    "amplifier_gain": Bound(2.0, 16.0, "mA/V",
                            "servo-amplifier transconductance: the valve's 40 mA rated current is reached with "
                            "2.5-20 V of controller output (a +/-10 V output stage reaches it at >= 4 mA/V)"),
    "surface_mass": Bound(0.03, 5.0, "lbf*s^2/in",
                          "moving mass at the actuator junction: from the load actuator's own piston, rod, load "
                          "cell and rod end (about 12 lb = 0.03 lbf s^2/in) to a fighter taileron's inertia "
                          "J ~ 10 slug ft^2 at R_H = 5 in (J/R_H^2 ~ 5 lbf s^2/in)"),
    "surface_damping": Bound(10.0, 2000.0, "lbf*s/in",
                             "B_L of Eq. 6: bearing and seal friction (tens of lbf s/in) up to the viscous "
                             "damping of the held DDV actuator"),
    "total_volume": Bound(10.0, 40.0, "in^3",
                          "both chambers of a 3.5 in^2 actuator with a +/-1.25 in to +/-5 in stroke, plus 1-5 in^3 "
                          "of manifold between valve and ports"),
    "flow_pressure_coefficient": Bound(5.0e-5, 1.0e-3, "in^3/s/psi",
                                       "valve null K_c = K_qi/K_p: K_p from the catalogue minimum null pressure "
                                       "gain (30 % of P_S per 1 % rated current, 2250 psi/mA) to 20x it"),
    "backup_stiffness": Bound(2.0e4, 2.0e6, "lbf/in",
                              "backup structure K_B emulating the airframe attachment: from a soft fitting to a "
                              "steel backup stiffer than the DDV's oil (Eq. 4, 8)"),
}
#: Assumed, not searched (value, unit, source written into the rig file).
FIXED = {
    "bulk_modulus": (2.0e5, "psi",
                     "assumption: MIL-PRF-5606 at 3000 psi and 40 C (isothermal secant ~2.2e5 psi), derated 10 % "
                     "for steel tubing and manifold; no hoses on the load actuator"),
    "internal_leakage": (1.0e-6, "in^3/s/psi",
                         "assumption: cross-port leakage of low-friction piston seals, 0.18 in^3/min at 3000 psi"),
}

_ALL = tuple(RESIDUALS)
_HEAD = ("i_tracking", "ii_within", "ii_above200", "iv_mid_bandwidth", "iv_mid_overshoot", "iv_mid_error",
         "iv_spread_overshoot", "iv_spread_settling")
#: name -> (description, weights on the squared residuals; absent = 1)
PRIORITIES = {
    "headline": ("the seven tracking bounds, Fig. 7 and Fig. 8 first (x10), the rest x1",
                 {k: 10.0 for k in _HEAD}),
    "equal": ("every claim weighted alike", {}),
    "margins": ("the M-circle claim of Fig. 6 first (x10)", {"iii_904": 10.0, "iii_other": 10.0}),
    "no-lead": ("the lead-controller claims (iv) ignored (x0): what the QFT evidence alone asks for",
                {k: 0.0 for k in _ALL if k.startswith("iv_")}),
}
#: Optimiser settings (recorded in every result).
DE_SETTINGS = {"strategy": "best1bin", "popsize": 12, "maxiter": 60, "tol": 1e-8, "mutation": [0.5, 1.0],
               "recombination": 0.7, "init": "sobol", "updating": "deferred", "vectorized": True, "polish": False}


def round_value(v: float) -> float:
    """The value as written into a rig file: 6 significant figures."""
    return float(f"{v:.6g}")


def _rigs(qft_rig="nam-hong-2002", lead_rig="nam-hong-2002-lead"):
    return load_rig(qft_rig), load_rig(lead_rig)


def _candidates(rig, cols: dict, fixed: dict | None = None) -> Candidates:
    n = len(next(iter(cols.values())))
    fixed = fixed if fixed is not None else {k: v[0] for k, v in FIXED.items()}
    return Candidates.from_rig(rig, n, **{k: np.full(n, v) for k, v in fixed.items()}, **cols)


def _unit_to_values(x) -> dict:
    """Log-scaled columns (k, n) -> parameter arrays."""
    return {k: np.exp(x[i]) for i, k in enumerate(FREE)}


def free_bounds(overrides: dict | None = None) -> dict:
    """FREE with some (low, high) replaced, for sensitivity runs (``--bound NAME=LOW,HIGH``)."""
    out = dict(FREE)
    for k, (lo, hi) in (overrides or {}).items():
        if k not in FREE:
            raise ValueError(f"unknown free parameter {k!r}; expected one of {sorted(FREE)}")
        if not 0 < lo < hi:
            raise ValueError(f"bound of {k} must satisfy 0 < low < high; got {lo}, {hi}")
        out[k] = Bound(lo, hi, FREE[k].unit, f"sensitivity run: bounds [{lo:g}, {hi:g}] instead of "
                       f"[{FREE[k].low:g}, {FREE[k].high:g}]")
    return out


def fit(priority: str = "headline", *, seed: int = 1, maxiter: int | None = None, popsize: int | None = None,
        rigs=None, bounds: BoundTable | None = None, progress=None, bound_overrides: dict | None = None) -> dict:
    """Run differential evolution under ``priority``; return the JSON-ready result (rounded values).

    ``progress(generation, maxiter)`` is called after each generation."""
    from scipy.optimize import differential_evolution

    if priority not in PRIORITIES:
        raise ValueError(f"unknown priority {priority!r}; expected one of {sorted(PRIORITIES)}")
    free = free_bounds(bound_overrides)
    rig, lead = rigs or _rigs()
    table = bounds if bounds is not None else BoundTable.build(rig)
    weights = PRIORITIES[priority][1]
    settings = dict(DE_SETTINGS)
    settings.update({k: v for k, v in (("maxiter", maxiter), ("popsize", popsize)) if v})

    def objective(x):
        x = np.asarray(x, float).reshape(len(FREE), -1)
        with np.errstate(all="ignore"):
            return cost(residuals(evaluate(rig, lead, _candidates(rig, _unit_to_values(x)), table)), weights)

    box = [(math.log(b.low), math.log(b.high)) for b in free.values()]
    t0 = time.process_time()
    generation = [0]

    def step(*_a, **_k):
        generation[0] += 1
        progress(generation[0], int(settings["maxiter"]))

    with np.errstate(over="ignore", invalid="ignore"):    # inf energies of broken candidates in DE's spread test
        res = differential_evolution(objective, box, seed=seed, **settings, callback=step if progress else None)
    cpu = time.process_time() - t0
    values = {k: round_value(float(np.exp(v))) for k, v in zip(FREE, res.x)}
    out = evaluate_values(values, priority=priority, rigs=(rig, lead), bounds=table, free=free)
    out["optimiser"] = {"method": "scipy.optimize.differential_evolution, log-scaled bounds", "seed": seed,
                        **settings, "mutation": list(settings["mutation"]), "nfev": int(res.nfev),
                        "nit": int(res.nit), "message": str(res.message), "best_cost_unrounded": float(res.fun),
                        "cpu_s": round(cpu, 1),
                        "nfev_note": "vectorised objective: nfev counts calls, each evaluating the whole population"}
    return out


def _jsonable(v):
    a = np.asarray(v)
    return a.tolist() if a.ndim else float(a)


def evaluate_values(values: dict, *, priority: str = "headline", rigs=None, bounds: BoundTable | None = None,
                    fixed: dict | None = None, free: dict | None = None) -> dict:
    """Evidence, residuals and cost of one parameter set (free values; ``fixed`` default FIXED)."""
    rig, lead = rigs or _rigs()
    table = bounds if bounds is not None else BoundTable.build(rig)
    fixed = fixed if fixed is not None else {k: v[0] for k, v in FIXED.items()}
    cand = _candidates(rig, {k: np.array([v]) for k, v in values.items()}, fixed)
    ev = evaluate(rig, lead, cand, table)
    res = residuals(ev)
    weights = PRIORITIES[priority][1]
    free = free if free is not None else FREE
    return {
        "tool": "dlsq calibrate",
        "priority": priority,
        "priority_description": PRIORITIES[priority][0],
        "weights": {k: weights.get(k, 1.0) for k in RESIDUALS},
        "free_parameters": {k: {"value": values[k], "unit": b.unit, "bounds": [b.low, b.high],
                                "on_bound": _on_bound(values[k], b)} for k, b in free.items() if k in values},
        "fixed_parameters": {k: {"value": fixed[k], "unit": FIXED[k][1]} for k in FIXED},
        "evidence": {k: _jsonable(np.asarray(v)[0]) for k, v in ev.items()},
        "residuals": {k: float(v[0]) for k, v in res.items()},
        "residual_sources": {k: {"paper": s, "scale": sc} for k, (s, sc, _) in RESIDUALS.items()},
        "cost": float(cost(res, weights)[0]),
        "cost_equal_weights": float(cost(res)[0]),
    }


def integrated_evidence(rig, stiff_factor: float = 2.0) -> dict:
    """Items (vii) and (viii), Sec. 4.2 (Fig. 9), on the rig as it is (pitch law of its file).

    (vii) 'the DDV and the load actuator move almost the same distance' and the replicated hinge
    moment follows the demand with a small spread over the 8 cases; (viii) 'a stiffer connection than
    K_RL = 100,000 lbf/in is expected to give a larger mismatch' (K_RL x ``stiff_factor``).  Not in
    the search's objective (a simulation per candidate); reported for the chosen sets."""
    from dlsq.models.simulate import simulate
    from dlsq.models.simulation_metrics import replication_error, replication_spread, travel_mismatch

    v = rig.box.vertices()
    lin = simulate(rig, v, variant="linear")
    nl = simulate(rig, v, variant="nonlinear")
    ref = simulate(rig, rig.nominal()[None], variant="nonlinear")
    stiff = rig.with_actuator(rod_stiffness=stiff_factor * rig.actuator.rod_stiffness)
    nls = simulate(stiff, v, variant="nonlinear")
    peak, peak_stiff = replication_error(nl).peak_pct.max(), replication_error(nls).peak_pct.max()
    return {"vii_travel_mismatch_max_pct": float(travel_mismatch(lin).max()),
            "vii_replication_peak_error_max_pct": float(peak),
            "vii_replication_rms_error_max_pct": float(replication_error(nl).rms_pct.max()),
            "vii_spread_max_pct": float(replication_spread(nl, ref).max()),
            "viii_stiff_rod_factor": stiff_factor,
            "viii_replication_peak_error_stiff_rod_max_pct": float(peak_stiff),
            "viii_stiffer_rod_larger_mismatch": bool(peak_stiff > peak)}


def _on_bound(v: float, b: Bound, rel: float = 0.01) -> str:
    """'low'/'high' within 1 % (in log terms of the range) of a bound, 'below'/'above' outside, else ''."""
    span = math.log(b.high / b.low)
    x = math.log(v / b.low) / span
    return "below" if x < 0 else "above" if x > 1 else "low" if x < rel else "high" if x > 1 - rel else ""


#: source text written next to each calibrated value
def _source(name: str, result: dict) -> str:
    b = FREE[name]
    return (f"calibrated: dlsq calibrate (priority {result['priority']}, seed {result['optimiser']['seed']}; "
            f"docs/calibration.md), bounds [{b.low:g}, {b.high:g}] {b.unit}: {b.reason}")


def yaml_number(v: float) -> str:
    """6 significant figures in a form YAML 1.1 reads as a float (``1.0e-06``, not ``1e-06``)."""
    t = f"{v:.6g}"
    if "e" in t:
        m, e = t.split("e")
        t = f"{m if '.' in m else m + '.0'}e{e}"
    return t


def write_rig_values(result: dict, files) -> None:
    """Targeted line edits of ``  <name>: {value: X, unit: U, source: "..."}`` in each rig file."""
    entries = {k: (e["value"], _source(k, result)) for k, e in result["free_parameters"].items()}
    entries.update({k: (v, src) for k, (v, _, src) in FIXED.items()})
    for path in files:
        text = Path(path).read_text(encoding="utf-8")
        for k, (v, src) in entries.items():
            pat = re.compile(rf'^(  {k}: \{{value: )([^,]+)(, unit: [^,]+, source: )"[^"\n]*"(\}})\s*$', re.M)
            text, n = pat.subn(lambda m, v=v, src=src: f'{m.group(1)}{yaml_number(v)}{m.group(3)}"{src}"{m.group(4)}',
                               text)
            if n != 1:
                raise ValueError(f"{path}: expected one line for load_actuator.{k}, found {n}")
        Path(path).write_text(text, encoding="utf-8")


def summary(result: dict) -> str:
    """Human-readable lines: values (with bound flags), residuals, cost."""
    lines = [f"priority {result['priority']}: {result['priority_description']}"]
    for k, e in result["free_parameters"].items():
        flag = {"": "", "low": "  ON LOW BOUND", "high": "  ON HIGH BOUND", "below": "  BELOW THE BOUNDS",
                "above": "  ABOVE THE BOUNDS"}[e["on_bound"]]
        lines.append(f"  {k:27s} {e['value']:<12.6g} {e['unit']:12s} [{e['bounds'][0]:g}, {e['bounds'][1]:g}]{flag}")
    for k, v in result["evidence"].items():
        lines.append(f"  {k:40s} {np.round(v, 3).tolist() if isinstance(v, list) else round(v, 4)}")
    lines.append("  residuals: " + ", ".join(f"{k} {v:.3g}" for k, v in result["residuals"].items()))
    lines.append(f"  cost {result['cost']:.6g} (equal weights {result['cost_equal_weights']:.6g})")
    for k, v in result.get("integrated", {}).items():
        lines.append(f"  {k:40s} {v if isinstance(v, bool) else round(v, 4)}")
    if "optimiser" in result:
        o = result["optimiser"]
        lines.append(f"  optimiser: seed {o['seed']}, popsize {o['popsize']}, maxiter {o['maxiter']}, nit {o['nit']}, "
                     f"population evaluations {o['nfev']}, {o['cpu_s']} s CPU")
    return "\n".join(lines)


def shipped_rig_files():
    return [RIGS_DIR / "nam-hong-2002.yaml", RIGS_DIR / "nam-hong-2002-lead.yaml"]


def dump(result: dict, path: Path) -> None:
    tmp = Path(str(path) + ".tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    tmp.replace(path)

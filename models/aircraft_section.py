"""The optional ``aircraft:`` section of a rig file (Nam & Hong 2002, Sec. 4.2, Eq. 13, Fig. 1).

``parse_aircraft_section`` (called by ``models.rig``) validates the airframe, flight condition,
pitch law and DDV actuator parameters -- each with its unit and source -- into an
:class:`AircraftConfig` that ``models.integrated`` turns into the coupled model.
"""
from __future__ import annotations

from dataclasses import dataclass

from .aircraft import HingeMoment, ShortPeriod
from .atmosphere import FlightCondition, flight_condition
from .ddv import DDVActuator
from .parameters import parameter
from .pitch_law import PitchLaw

__all__ = ["AircraftConfig", "parse_aircraft_section", "SECTION_PARAMS", "SECTION_KEYS"]

# --- the aircraft section of a rig file --------------------------------------------------------

#: section -> {parameter: (dimension, rule)}; rule: "signed", "positive", "nonnegative"
SECTION_PARAMS = {
    "flight_condition": {"mach": ("dimensionless", "positive"), "altitude": ("length", "nonnegative")},
    "short_period": {"z_w": ("rate", "signed"), "m_alpha": ("rate_squared", "signed"),
                     "m_q": ("rate", "signed"), "z_delta_over_v": ("rate_per_deflection", "signed"),
                     "m_delta": ("acceleration_per_deflection", "signed")},
    "hinge_moment": {"wing_area": ("area", "positive"), "mean_chord": ("length", "positive"),
                     "ch_alpha": ("dimensionless", "signed"), "ch_delta": ("dimensionless", "signed"),
                     "horn_radius": ("length", "positive")},
    "pitch_law": {"g_nz": ("dimensionless", "nonnegative"), "g_q": ("dimensionless", "nonnegative"),
                  "g_i": ("dimensionless", "positive"), "paf_zero": ("frequency", "positive"),
                  "paf_pole": ("frequency", "positive")},
    "ddv": {"piston_area": ("area", "positive"), "flow_gain": ("flow_gain", "positive"),
            "spool_frequency": ("frequency", "positive"), "spool_damping": ("dimensionless", "positive"),
            "outer_loop_gain": ("dimensionless", "positive")},
}
SECTION_KEYS = set(SECTION_PARAMS) | {"description"}


@dataclass(frozen=True)
class AircraftConfig:
    """The parsed ``aircraft:`` section: flight condition, airframe, hinge moment, law, DDV."""

    flight: FlightCondition
    airframe: ShortPeriod
    hinge: HingeMoment
    law: PitchLaw
    ddv: DDVActuator
    description: str = ""
    parameters: tuple = ()       # tuple[models.rig.Parameter, ...] with provenance


def _signedparameter(ctx, raw, path: str, dimension: str):
    """``models.parameters.parameter`` whose value may be negative (stability derivatives)."""
    return parameter(ctx, raw, path, dimension, uncertain=False, signed=True)


def parse_aircraft_section(raw, ctx, prefix: str = "aircraft") -> AircraftConfig | None:
    """Validate the ``aircraft:`` section (problems go to ``ctx`` as file:line:field issues)."""
    if not ctx.keys(raw, prefix, SECTION_KEYS, set(SECTION_PARAMS)):
        return None
    values: dict[str, dict[str, float]] = {}
    params = []
    complete = True
    for sec, spec in SECTION_PARAMS.items():
        if sec not in raw:
            complete = False
            continue
        spath = f"{prefix}.{sec}"
        if not ctx.keys(raw[sec], spath, set(spec), set(spec)):
            complete = False
            continue
        values[sec] = {}
        for name, (dim, rule) in spec.items():
            if name not in raw[sec]:
                complete = False
                continue
            path = f"{spath}.{name}"
            if rule == "signed":
                p = _signedparameter(ctx, raw[sec][name], path, dim)
            else:
                p = parameter(ctx, raw[sec][name], path, dim, uncertain=False)
                if p is not None and rule == "positive" and p.value <= 0:
                    ctx.err(f"{path}.value", "must be positive", p.given, "a number > 0")
                    p = None
            if p is None:
                complete = False
                continue
            values[sec][name] = p.value
            params.append(p)
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        ctx.err(f"{prefix}.description", "must be a string", desc, "text")
        complete = False
    if not complete:
        return None
    fc_v, sp, hm, pl, dv = (values[k] for k in SECTION_PARAMS)
    altitude_m = fc_v["altitude"] * 0.0254          # internal unit is in; ISA works in m
    try:
        fc = flight_condition(fc_v["mach"], altitude_m)
    except ValueError as exc:
        ctx.err(f"{prefix}.flight_condition.altitude", str(exc), raw["flight_condition"]["altitude"].get("value"),
                "an altitude in the ISA troposphere, 0 to 11,000 m")
        return None
    if pl["paf_pole"] <= pl["paf_zero"]:
        ctx.err(f"{prefix}.pitch_law.paf_pole", "a phase-advance filter needs its pole above its zero",
                raw["pitch_law"]["paf_pole"].get("value"), "paf_pole > paf_zero")
        return None
    return AircraftConfig(
        flight=fc,
        airframe=ShortPeriod(sp["z_w"], sp["m_alpha"], sp["m_q"], sp["z_delta_over_v"], sp["m_delta"],
                             fc.speed_over_g_s),
        hinge=HingeMoment(fc.dynamic_pressure_psi, hm["wing_area"], hm["mean_chord"], hm["ch_alpha"],
                          hm["ch_delta"], hm["horn_radius"]),
        law=PitchLaw(pl["g_nz"], pl["g_q"], pl["g_i"], pl["paf_zero"], pl["paf_pole"]),
        ddv=DDVActuator(dv["piston_area"], dv["flow_gain"], dv["spool_frequency"], dv["spool_damping"],
                        dv["outer_loop_gain"]),
        description=desc,
        parameters=tuple(params),
    )

"""Rig configuration: YAML -> validated, unit-converted, frozen :class:`Rig`.

Every parameter carries a value (or, for the uncertain valve parameters, a range), a unit and a
source.  All problems in a file are collected and raised together as one :class:`InputError`
whose issues name the file, the line, the field, the value and what was expected.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any


from dlsq.input_limits import is_yaml_name

from .errors import InputError, Issue
from .aircraft_section import parse_aircraft_section
from .references import parse_references
from .load_actuator import LoadActuator
from .loop import FrequencyResponse, Loops, build_loops, frequency_response
from .tf import RationalTF, first_order, second_order
from .uncertainty import UncertaintyBox
from .parameters import IssueCollector, Parameter, parameter
from .units import DIMENSIONS
from .yamlsrc import load_yaml

__all__ = ["Parameter", "Rig", "load_rig", "rig_path", "resolve_rig", "available_rigs", "parse_override", "RIGS_DIR",
           "SHIPPED_SET"]

RIGS_DIR = Path(__file__).resolve().parent / "rigs"

#: servo-valve parameter -> dimension (all uncertain: ``range``)
VALVE_PARAMS = {"flow_gain": "flow_gain", "natural_frequency": "frequency", "damping": "dimensionless"}
#: load-actuator parameter -> dimension (all fixed: ``value``)
ACTUATOR_PARAMS = {
    "piston_area": "area",
    "total_volume": "volume",
    "bulk_modulus": "bulk_modulus",
    "internal_leakage": "leakage",
    "external_leakage": "leakage",
    "flow_pressure_coefficient": "leakage",
    "surface_mass": "mass",
    "surface_damping": "damping",
    "backup_stiffness": "stiffness",
    "chamber_stiffness_1": "stiffness",
    "chamber_stiffness_2": "stiffness",
    "ddv_rod_stiffness": "stiffness",
    "rod_stiffness": "stiffness",
    "amplifier_gain": "amplifier_gain",
    "supply_pressure": "pressure",
    "rated_current": "current",
}
TF_KEYS = {"name", "source", "unit", "frequency_unit", "gain", "zeros", "poles"}
TOP_KEYS = {"rig", "title", "description", "nominal", "servo_valve", "load_actuator",
            "controller", "prefilter", "tracking_bounds", "requirements"}
#: ``requirements: shipped`` in a rig file: the rig's requirement set is the shipped Nam & Hong
#: (2002) set (``dlsq.paper_requirements``); any other value is a folder relative to the rig file.
SHIPPED_SET = "shipped"
#: Where a rig *name* is looked up first: ``models/rigs`` of the working folder (a checkout), then
#: the installed package's ``RIGS_DIR``.
WORKING_TREE_RIGS = Path("models") / "rigs"
#: Optional sections and their parsers: (raw, ctx: IssueCollector, prefix: str) -> frozen object or None.
OPTIONAL_SECTIONS = {"aircraft": parse_aircraft_section, "references": parse_references}


@dataclass(frozen=True)
class Rig:
    name: str
    title: str
    description: str
    file: str
    nominal_kind: str                 # "min" (QFT, Sec. 3.2) or "mid" (lead design, Eq. 12)
    box: UncertaintyBox
    actuator: LoadActuator
    controller: RationalTF
    prefilter: RationalTF | None
    lower_bound: RationalTF           # T_L, Eq. 9
    upper_bound: RationalTF           # T_U, Eq. 9
    parameters: tuple = ()            # tuple[Parameter, ...], for provenance tables
    overrides: tuple = ()             # ("path", "value") pairs that were applied
    override_file_values: tuple = ()  # ("path", value in the file before the override), same order
    aircraft: Any = None              # parsed by models.integrated when present
    sha256: str = ""
    #: the requirement set the rig declares (``requirements:``): SHIPPED_SET, an absolute folder
    #: path, or None (the rig declares none)
    requirements: str | None = None
    #: the rig's source and its numbering of the report's figures and cited equations
    #: (``references:``, models.references.References), or None: the report then cites none
    references: Any = None

    def nominal(self):
        return self.box.nominal_qft() if self.nominal_kind == "min" else self.box.nominal_mid()

    def loops(self, samples) -> Loops:
        return build_loops(self.actuator, self.controller, self.prefilter, samples)

    def frequency_response(self, samples, omega_rad_s) -> FrequencyResponse:
        return frequency_response(self.actuator, self.controller, self.prefilter, samples, omega_rad_s)

    def with_actuator(self, **changes) -> "Rig":
        import dataclasses

        return dataclasses.replace(self, actuator=dataclasses.replace(self.actuator, **changes))


def _factor(ctx: IssueCollector, raw, path: str, scale: float):
    if isinstance(raw, dict) and set(raw) == {"corner"}:
        a = ctx.number(raw["corner"], f"{path}.corner", positive=True)
        return None if a is None else first_order(a * scale)
    if isinstance(raw, dict) and set(raw) == {"wn", "zeta"}:
        wn = ctx.number(raw["wn"], f"{path}.wn", positive=True)
        z = ctx.number(raw["zeta"], f"{path}.zeta", positive=True)
        return None if wn is None or z is None else second_order(wn * scale, z)
    ctx.err(path, "unknown factor", raw, "{corner: a} for (s/a + 1) or {wn: w, zeta: z} for (s^2/w^2 + 2 z s/w + 1)")
    return None


def _tf(ctx: IssueCollector, raw, path: str) -> RationalTF | None:
    if not ctx.keys(raw, path, TF_KEYS, {"name", "source", "gain", "frequency_unit", "zeros", "poles"}):
        return None
    fu = raw.get("frequency_unit")
    if fu is not None and fu not in DIMENSIONS["frequency"]:
        ctx.err(f"{path}.frequency_unit", "unknown unit", fu, "rad/s or Hz")
        return None
    gain = ctx.number(raw.get("gain"), f"{path}.gain", positive=True) if "gain" in raw else None
    if fu is None or gain is None:
        return None
    scale = DIMENSIONS["frequency"][fu]
    facs = {}
    for key in ("zeros", "poles"):
        items = raw.get(key)
        if not isinstance(items, list):
            ctx.err(f"{path}.{key}", "must be a list of factors", items, "a list (may be empty)")
            return None
        facs[key] = [_factor(ctx, it, f"{path}.{key}.{i}", scale) for i, it in enumerate(items)]
        if any(f is None for f in facs[key]):
            return None
    if "name" not in raw or "source" not in raw:
        return None  # already reported as a missing field by ctx.keys (no KeyError traceback)
    return RationalTF.from_factors(gain, facs["zeros"], facs["poles"], name=str(raw["name"]), source=str(raw["source"]))


def parse_override(text: str) -> tuple[list[str], Any]:
    """``'load_actuator.rod_stiffness=200000'`` -> (['load_actuator', 'rod_stiffness'], 200000)."""
    if "=" not in text:
        raise InputError.single("--set", None, text, "override must look like path.to.field=value", text,
                                "e.g. load_actuator.rod_stiffness=200000")
    key, _, val = text.partition("=")
    parts = [p for p in key.strip().split(".") if p]
    from .yamlsrc import loads_yaml

    try:                          # the one bounded YAML reader (aliases limited, no recursion)
        value, _ = loads_yaml(val, f"--set {text}")
    except InputError as exc:
        if "alias" in exc.issues[0].message or "nested" in exc.issues[0].message:
            raise InputError.single("--set", None, key.strip() or text, exc.issues[0].message, val,
                                    "a plain value, e.g. 200000") from None
        value = val
    if isinstance(value, str):
        try:                      # YAML 1.1 reads '2e-4' (no dot) as a string; a user means the number
            value = float(value)
        except ValueError:
            pass
    return parts, value


def _apply_override(data: dict, parts: list[str], value, file: str):
    """Set the field at ``parts`` to ``value``; returns the value the file gave it."""
    node = data
    text = ".".join(parts)
    for i, p in enumerate(parts[:-1]):
        key: Any = int(p) if isinstance(node, list) and p.isdigit() else p
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            missing = ".".join(parts[:i + 1])
            raise InputError.single("--set", None, text, f"unknown override path (no '{missing}' in {file})",
                                    text, "a dotted path to an existing field") from None
    last: Any = parts[-1] if parts else ""
    if isinstance(node, list) and str(last).isdigit():
        last = int(last)
        if last >= len(node):
            raise InputError.single("--set", None, text, "unknown override path", text, "an existing list index")
    elif not isinstance(node, dict) or last not in node:
        raise InputError.single("--set", None, text, f"unknown override path (no such field in {file})", text,
                                "a dotted path to an existing field")
    target = node[last]
    if isinstance(target, dict) and "value" in target:
        old, target["value"] = target["value"], value   # section.param=number sets the parameter's value
    elif isinstance(target, dict) and "range" in target:
        old, target["range"] = target["range"], value
    else:
        old, node[last] = target, value
    return copy.deepcopy(old)


def _refuse_repeated_overrides(parsed) -> None:
    """A rig field set twice (``--set X=1 --set X=2``), or a field and a part of it
    (``--set a.b=... --set a.b.value=...``), is an error naming both: which one would win is not
    something a record should have to say."""
    issues = []
    for i, ((parts_i, _), ov_i) in enumerate(parsed):
        for (parts_j, _), ov_j in parsed[:i]:
            n = min(len(parts_i), len(parts_j))
            if [str(p) for p in parts_i[:n]] == [str(p) for p in parts_j[:n]]:
                text_i = ov_i if isinstance(ov_i, str) else ".".join(map(str, parts_i))
                text_j = ov_j if isinstance(ov_j, str) else ".".join(map(str, parts_j))
                issues.append(Issue("--set", None, ".".join(map(str, parts_i)),
                                    f"the same rig field is set twice: --set {text_j} and --set {text_i}",
                                    None, "each rig field set at most once"))
                break
    if issues:
        raise InputError(issues)


def _rig_dirs(cwd: Path | None = None) -> list[tuple[Path, str]]:
    """Folders a rig name is looked up in, with how to say where a rig came from."""
    local = (cwd or Path.cwd()) / WORKING_TREE_RIGS
    tree = "./models/rigs of the working folder"
    if local.is_dir() and local.resolve() != RIGS_DIR:
        return [(local.resolve(), tree), (RIGS_DIR, "the installed dlsq package")]
    if local.is_dir():                 # an editable install run in its checkout: the same folder
        return [(RIGS_DIR, tree)]
    return [(RIGS_DIR, "the installed dlsq package")]


def available_rigs(cwd: Path | None = None) -> list[str]:
    return sorted({p.stem for d, _ in _rig_dirs(cwd) for p in d.glob("*.yaml")})


def resolve_rig(name_or_path, cwd: Path | None = None) -> tuple[Path, str]:
    """(rig file, where it was found): a path to a YAML file as given, or a rig name looked up in
    ``./models/rigs`` of the working folder first (a checkout: the working tree's file, so its
    version state is the checkout's), then in the installed package."""
    p = Path(name_or_path)
    if is_yaml_name(p.name) or p.exists():
        if not p.exists():
            raise InputError.single(p, None, "--rig", "rig file not found", str(p), "an existing YAML file")
        return p, "the path given"
    for d, why in _rig_dirs(cwd):
        cand = d / f"{name_or_path}.yaml"
        if cand.exists():
            return cand, why
    raise InputError.single("--rig", None, "--rig", "unknown rig", str(name_or_path),
                            f"one of {available_rigs(cwd)} (from ./models/rigs and the installed package) "
                            "or a path to a rig YAML file (--rig PATH)")


def rig_path(name_or_path) -> Path:
    """A rig name (``nam-hong-2002``, from ./models/rigs or the installed package: :func:`resolve_rig`)
    or a path to a YAML file."""
    return resolve_rig(name_or_path)[0]


def _declared_requirements(ctx: IssueCollector, raw, path: Path) -> str | None:
    """The rig's ``requirements:`` (SHIPPED_SET or a folder relative to the rig file), checked."""
    if raw is None:
        return None
    if not isinstance(raw, str) or not raw.strip():
        ctx.err("requirements", "must be a folder or 'shipped'", raw,
                f"'{SHIPPED_SET}' or a folder of requirement files relative to the rig file")
        return None
    if raw.strip() == SHIPPED_SET:
        return SHIPPED_SET
    folder = (path.resolve().parent / raw.strip()).resolve()
    if not folder.is_dir():
        ctx.err("requirements", "requirement folder not found", raw,
                f"'{SHIPPED_SET}' or an existing folder relative to the rig file ({folder})")
        return None
    return str(folder)


def _blame_overrides(issues: list, applied: list) -> list:
    """Issues at an overridden field name the override (``--set path=value``), not the file's line."""
    import dataclasses

    out = []
    for issue in issues:
        hit = next((ov for ov in applied if issue.field == ov[0] or issue.field.startswith(ov[0] + ".")), None)
        if hit is not None:
            text = hit[2] if len(hit) > 2 else f"{hit[0]}={hit[1]}"
            issue = dataclasses.replace(issue, line=None, origin=f"--set {text}")
        out.append(issue)
    return out


def load_rig(name_or_path="nam-hong-2002", overrides=(), *, warnings: list | None = None) -> Rig:
    """Load, validate and convert a rig.  ``overrides`` are ``'path=value'`` strings (CLI ``--set``);
    an invalid overridden value is reported as ``--set path=value: ...``.  Warnings (e.g. an
    assumption without its reason) are appended to ``warnings`` when given."""
    import hashlib

    path = rig_path(name_or_path)
    data, lines = load_yaml(path)
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    applied, file_values = [], []
    parsed = [(parse_override(ov) if isinstance(ov, str) else ov, ov) for ov in overrides]
    _refuse_repeated_overrides(parsed)
    if isinstance(data, dict):
        for (parts, value), ov in parsed:
            file_values.append((".".join(parts), _apply_override(data, parts, value, str(path))))
            applied.append((".".join(parts), value, ov if isinstance(ov, str) else f"{'.'.join(parts)}={value}"))
    ctx = IssueCollector(lines)
    if not ctx.keys(data, "", TOP_KEYS | set(OPTIONAL_SECTIONS),
                    {"rig", "servo_valve", "load_actuator", "controller", "tracking_bounds"}):
        raise InputError(ctx.errors)
    params: list[Parameter] = []
    name = data.get("rig")
    if name is not None and not isinstance(name, str):
        ctx.err("rig", "must be a string", name, "the rig's name")
    nominal = data.get("nominal", "min")
    if nominal not in ("min", "mid"):
        ctx.err("nominal", "unknown nominal plant", nominal, "'min' (QFT, Sec. 3.2) or 'mid' (lead design, Eq. 12)")

    valve = {}
    if ctx.keys(data.get("servo_valve"), "servo_valve", set(VALVE_PARAMS), set(VALVE_PARAMS)):
        for k, dim in VALVE_PARAMS.items():
            if k in data["servo_valve"]:
                p = parameter(ctx, data["servo_valve"][k], f"servo_valve.{k}", dim, uncertain=True)
                if p is not None:
                    valve[k] = p
                    params.append(p)
    act = {}
    if ctx.keys(data.get("load_actuator"), "load_actuator", set(ACTUATOR_PARAMS), set(ACTUATOR_PARAMS)):
        for k, dim in ACTUATOR_PARAMS.items():
            if k in data["load_actuator"]:
                p = parameter(ctx, data["load_actuator"][k], f"load_actuator.{k}", dim, uncertain=False)
                if p is not None:
                    act[k] = p
                    params.append(p)
    for k in ("piston_area", "total_volume", "bulk_modulus", "surface_mass", "backup_stiffness",
              "ddv_rod_stiffness", "rod_stiffness", "amplifier_gain", "supply_pressure", "rated_current"):
        if k in act and act[k].value <= 0:
            ctx.err(f"load_actuator.{k}.value", "must be positive", act[k].given, "a number > 0")
    if "chamber_stiffness_1" in act and "chamber_stiffness_2" in act and \
            act["chamber_stiffness_1"].value + act["chamber_stiffness_2"].value <= 0:
        ctx.err("load_actuator.chamber_stiffness_1.value", "K_ACT1 + K_ACT2 must be positive",
                act["chamber_stiffness_1"].given, "a positive sum")

    controller = _tf(ctx, data.get("controller"), "controller")
    prefilter = None
    if data.get("prefilter") is not None:
        prefilter = _tf(ctx, data["prefilter"], "prefilter")
    lower = upper = None
    if ctx.keys(data.get("tracking_bounds"), "tracking_bounds", {"lower", "upper"}, {"lower", "upper"}):
        if "lower" in data["tracking_bounds"]:
            lower = _tf(ctx, data["tracking_bounds"]["lower"], "tracking_bounds.lower")
        if "upper" in data["tracking_bounds"]:
            upper = _tf(ctx, data["tracking_bounds"]["upper"], "tracking_bounds.upper")

    extras = {}
    for sec, target in OPTIONAL_SECTIONS.items():
        if sec in data:
            extras[sec] = target(data[sec], ctx, sec)

    declared = _declared_requirements(ctx, data.get("requirements"), path)
    ctx.issues = _blame_overrides(ctx.issues, applied)
    found = ctx.finish()               # raises InputError with every error
    if warnings is not None:
        warnings.extend(found)
    box = UncertaintyBox(
        low=tuple(valve[k].low for k in VALVE_PARAMS),
        high=tuple(valve[k].high for k in VALVE_PARAMS),
        sources=tuple(valve[k].source for k in VALVE_PARAMS),
    )
    actuator = LoadActuator(**{k: p.value for k, p in act.items()})
    for sec in extras.values():        # optional sections carry their own Parameter records
        params.extend(getattr(sec, "parameters", ()) or ())
    return Rig(
        name=name, title=str(data.get("title", name)), description=str(data.get("description", "")),
        file=str(path), nominal_kind=nominal, box=box, actuator=actuator, controller=controller,
        prefilter=prefilter, lower_bound=lower, upper_bound=upper, parameters=tuple(params),
        overrides=tuple(a[:2] for a in applied), override_file_values=tuple(file_values),
        aircraft=extras.get("aircraft"), sha256=sha, requirements=declared, references=extras.get("references"),
    )

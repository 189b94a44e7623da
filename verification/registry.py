"""The check registry: one registered, documented function per metric.

A check computes its metric for **all samples at once**::

    @register("band_peak", unit="dB", targets=("closed_loop",), kind="frequency", figures=("bode",),
              options={"band_hz": Option(float, 100.0, "upper end of the band, Hz", domain=Domain(gt=0))})
    def band_peak(rig, samples, *, target, options) -> Metric:
        '''Definition shown in the report (the docstring is the definition).'''

``rig`` is a :class:`models.Rig`; ``samples`` an array (n, 3) with columns
``models.SAMPLE_COLUMNS`` in internal units; ``target`` one of the check's ``targets``;
``options`` a dict with every declared option filled in (defaults applied by the loader).

The declaration is the check's only one: ``metric`` names the kernel metric behind it (a check
backed by ``verification.metrics`` is declared with ``checks.adapter.metric_check``, which takes
the unit and the metric's options from the kernel's table instead of restating them),
``certifier`` the certificate procedure (``verification.certify``; None: sampling and search
evidence only), ``limit`` the values a criterion's limit may take (a :class:`Domain`, with
``limit_reason``; the loader refuses a limit outside it) and ``figures`` the report's shared
figures that show its evidence (keys of ``reports.html.FIGURES``; a tuple, or a mapping
target -> tuple when they depend on ``of``).
``certify.CERTIFIABLE``, the JSON Schema, the record's traceability rows (their ``figures``) and
consistency's fixed-T metrics all derive from it; tests/test_registry_meta.py checks they agree.

A check registered with ``data=True`` compares the rig with measured data: it is called with a
further keyword ``data`` (the requirement's resolved ``verification.data``, see
``verification.measured_data``), and a requirement using it must name its data.

The engine compares ``Metric.values`` with the requirement's criterion.  A sample whose
``valid`` is False fails whatever its value (e.g. a frequency-domain metric of an unstable loop).
"""
from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

__all__ = ["Option", "Domain", "Metric", "CheckSpec", "register", "registered", "TARGETS", "KINDS"]

#: What a check may be applied to (a requirement's ``verification.of``).
TARGETS = ("closed_loop", "open_loop", "complementary", "sensitivity", "plant", "nominal_loop",
           "integrated_simulation", "displacement_per_volt")
KINDS = ("poles", "frequency", "time", "design", "simulation", "measured")


@dataclass(frozen=True)
class Domain:
    """The values a numeric option may take, declared with the option (the one declaration the
    loader, the JSON Schema and the checks' own guard all read).

    Bounds ``gt`` / ``ge`` / ``lt`` / ``le`` on a number; ``nonzero``: the value 0 is excluded;
    ``band``: the value is a pair ``[low, high]`` with ``low < high`` (a non-empty band), each end
    within the bounds.  A value outside its domain would make the check judge an empty (or
    meaningless) evaluation domain, so it is bad input, never a pass."""

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    nonzero: bool = False
    band: bool = False

    def _ends(self) -> tuple[str, str]:
        """The bounds as text around a name: ("0 < ", " < 100")."""
        lo = f"{self.gt:g} < " if self.gt is not None else (f"{self.ge:g} <= " if self.ge is not None else "")
        hi = f" < {self.lt:g}" if self.lt is not None else (f" <= {self.le:g}" if self.le is not None else "")
        return lo, hi

    def _bounds_text(self, x: str) -> str:
        lo, hi = self._ends()
        if lo and not hi:               # one-sided: "x > 0" reads better than "0 < x"
            lo, hi = "", (f" > {self.gt:g}" if self.gt is not None else f" >= {self.ge:g}")
        text = f"{lo}{x}{hi}"
        if self.nonzero:
            text = f"{text} and {x} != 0" if (lo or hi) else f"{x} != 0"
        return text

    def text(self, name: str = "x") -> str:
        """The domain in words, e.g. ``0 < band_percent < 100`` or ``[low, high] with 0 < low < high``."""
        if self.band:
            lo, hi = self._ends()
            return f"{name} = [low, high] with {lo}low < high{hi}"
        return self._bounds_text(name)

    def _number_problem(self, v: float) -> bool:
        return ((self.gt is not None and not v > self.gt) or (self.ge is not None and not v >= self.ge)
                or (self.lt is not None and not v < self.lt) or (self.le is not None and not v <= self.le)
                or (self.nonzero and v == 0))

    def contains(self, value) -> bool:
        """Is ``value`` (already of the option's type) inside the domain?"""
        try:
            if self.band:
                if len(value) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                              and math.isfinite(v) for v in value):
                    return False
                lo, hi = (float(v) for v in value)
                return (not self._number_problem(lo) and not self._number_problem(hi) and lo < hi)
            return math.isfinite(float(value)) and not self._number_problem(float(value))
        except (TypeError, ValueError):
            return False

    def json_schema(self) -> dict:
        """JSON Schema keywords of the domain (a band: a 2-item array of bounded numbers)."""
        num: dict = {"type": "number"}
        for key, word in (("gt", "exclusiveMinimum"), ("ge", "minimum"), ("lt", "exclusiveMaximum"),
                          ("le", "maximum")):
            if getattr(self, key) is not None:
                num[word] = getattr(self, key)
        if self.nonzero:
            num["not"] = {"const": 0}
        if self.band:
            return {"type": "array", "items": num, "minItems": 2, "maxItems": 2}
        return {k: v for k, v in num.items() if k != "type"}


@dataclass(frozen=True)
class Option:
    type: type
    default: Any
    description: str
    choices: tuple | None = None
    #: the values the option may take (every numeric option declares one; tests/test_option_domains.py)
    domain: Domain | None = None
    #: a caller (not a requirement document) may give one value per sample: a 1-D array, every value
    #: in the domain (the settling band: the settling-time certificate asks for shrunk bands)
    per_loop: bool = False

    def per_loop_values(self, value) -> list | None:
        """The values of a one-per-sample ``value`` (a 1-D array given to a ``per_loop`` option), as
        Python scalars; None for a single value."""
        if self.per_loop and np.ndim(value) == 1 and not isinstance(value, str):
            return [x.item() if isinstance(x, np.generic) else x for x in value]
        return None

    def problem(self, name: str, value) -> str | None:
        """None when ``value`` is inside the option's domain, else the domain in words."""
        if self.domain is not None and not self.domain.contains(value):
            return self.domain.text(name)
        return None


@dataclass(frozen=True)
class Metric:
    """Per-sample result of a check.  All arrays have length n (the number of samples)."""

    values: np.ndarray                       # metric in the check's unit
    valid: np.ndarray                        # False: metric undefined for that sample -> the sample fails
    reasons: tuple | None = None             # per-sample text for invalid samples (None where valid)
    at_rad_s: np.ndarray | None = None       # frequency where the metric is attained, if meaningful
    extra: dict = field(default_factory=dict)  # further per-sample arrays for evidence

    def __post_init__(self):
        v = np.asarray(self.values, dtype=float)
        ok = np.asarray(self.valid, dtype=bool)
        if v.ndim != 1 or ok.shape != v.shape:
            raise ValueError(f"Metric.values and .valid must be 1-D of equal length. Found: {v.shape}, {ok.shape}")
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "valid", ok)


@dataclass(frozen=True)
class CheckSpec:
    name: str
    func: Callable[..., Metric]
    unit: str
    targets: tuple
    kind: str
    options: dict
    definition: str
    needs_data: bool = False          # called with ``data=`` (a requirement's verification.data)
    metric: str | None = None         # the ``verification.metrics`` metric behind it (None: its own code)
    certifier: str | None = None      # the ``verification.certify`` procedure (None: not certifiable)
    figures: Any = ()                 # report figure keys: a tuple, or target -> tuple
    #: the values a criterion's limit may take (None: any number), with the reason; a limit outside
    #: would admit what the check exists to exclude (``stability < 600`` passes a pole at +514 rad/s)
    limit: Domain | None = None
    limit_reason: str = ""

    def limit_problem(self, value) -> str | None:
        """None when a criterion limit ``value`` is inside the declared :attr:`limit` domain, else
        the domain in words with its reason."""
        if self.limit is None or self.limit.contains(value):
            return None
        text = f"{self.limit.text('limit')} {self.unit}".rstrip()
        return f"{text} ({self.limit_reason})" if self.limit_reason else text

    def figures_for(self, target: str | None) -> tuple:
        """The report's shared figures for a requirement applying the check to ``target``."""
        if isinstance(self.figures, dict):
            return tuple(self.figures.get(target or "", ()))
        return tuple(self.figures)

    @property
    def summary(self) -> str:
        return self.definition.strip().splitlines()[0] if self.definition.strip() else ""

    def domain_errors(self, options: dict) -> list[str]:
        """``name=value outside its domain (...)`` for every option value outside its declared domain."""
        out = []
        for k, v in options.items():
            opt = self.options.get(k)
            if opt is None:
                continue
            each = opt.per_loop_values(v)
            for x in [v.item() if isinstance(v, np.generic) else v] if each is None else each:
                why = opt.problem(k, x)
                if why:
                    out.append(f"option {k}={x!r} outside its domain ({why})")
                    break
        return out

    def __call__(self, rig, samples, *, target: str, options: dict | None = None, data=None) -> Metric:
        opts = {k: o.default for k, o in self.options.items()}
        opts.update(options or {})
        bad = self.domain_errors(opts)
        if bad:   # an empty or meaningless evaluation domain is an error, never a pass
            raise ValueError(f"check {self.name!r}: " + "; ".join(bad))
        extra = {"data": data} if self.needs_data else {}
        return self.func(rig, np.asarray(samples, dtype=float), target=target, options=opts, **extra)


_REGISTRY: dict[str, CheckSpec] = {}


def register(name: str, *, unit: str, targets: tuple, kind: str, options: dict | None = None,
             data: bool = False, metric: str | None = None, certifier: str | None = None,
             figures: tuple | dict = (), limit: Domain | None = None, limit_reason: str = ""):
    """Class-free decorator that adds a check to the registry (see module docstring)."""
    bad = [t for t in targets if t not in TARGETS]
    if bad:
        raise ValueError(f"register({name!r}): unknown targets {bad}; expected some of {TARGETS}")
    if kind not in KINDS:
        raise ValueError(f"register({name!r}): unknown kind {kind!r}; expected one of {KINDS}")
    if isinstance(figures, dict):
        if set(figures) - set(targets):
            raise ValueError(f"register({name!r}): figures for targets {sorted(set(figures) - set(targets))} "
                             f"it does not apply to; expected some of {tuple(targets)}")
        figures = {t: tuple(k) for t, k in figures.items()}
    elif isinstance(figures, str) or not all(isinstance(k, str) for k in figures):
        raise ValueError(f"register({name!r}): figures must be a tuple of figure keys. Found: {figures!r}")
    else:
        figures = tuple(figures)

    def deco(func):
        if name in _REGISTRY and _REGISTRY[name].func is not func:
            raise ValueError(f"check {name!r} registered twice")
        _REGISTRY[name] = CheckSpec(name, func, unit, tuple(targets), kind, dict(options or {}),
                                    inspect.getdoc(func) or "", bool(data), metric, certifier, figures,
                                    limit, limit_reason)
        return func

    return deco


def registered() -> dict[str, CheckSpec]:
    """Every check registered so far, by name (``verification.catalog`` imports the built-in ones)."""
    return dict(sorted(_REGISTRY.items()))

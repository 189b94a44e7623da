"""Samples of the servo-valve uncertainty box (Eq. 7) as arrays, each with a source label.

Every function returns a :class:`SampleSet` (samples (n, 3) in internal units, columns
``models.SAMPLE_COLUMNS``; one label per sample).  Random draws come from
``numpy.random.default_rng(seed)`` with the seed recorded in the set.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from dlsq.models.servo_valve import as_samples

__all__ = ["SampleSet", "SCOPE_KEYS", "nominal", "vertices", "grid", "random", "scope_samples",
           "display_sample"]

#: Keys of a requirement's ``scope`` this module reads, with their defaults.
#: ``worst_case_search`` belongs to the engine and is accepted and ignored here.
SCOPE_KEYS = {"nominal": True, "vertices": True, "grid": 0, "random": 0, "seed": 0, "worst_case_search": False}


@dataclass(frozen=True)
class SampleSet:
    """Samples with provenance.  ``kinds`` uses the ``WorstCase.source`` vocabulary."""

    samples: np.ndarray        # (n, 3), internal units
    sources: tuple             # (n,) labels: "nominal", "vertex Kq+/wn-/z+", "grid(0,2,1)", "random#17"
    kinds: tuple               # (n,) "nominal" | "vertices" | "grid" | "random"
    seed: int | None = None    # the seed of the random draws, if any

    def __post_init__(self):
        x = as_samples(self.samples) if np.asarray(self.samples).size else np.zeros((0, 3))
        if len(self.sources) != x.shape[0] or len(self.kinds) != x.shape[0]:
            raise ValueError(f"SampleSet: {x.shape[0]} samples but {len(self.sources)} sources, "
                             f"{len(self.kinds)} kinds")
        x = x.copy()
        x.flags.writeable = False
        object.__setattr__(self, "samples", x)

    def __len__(self) -> int:
        return self.samples.shape[0]

    def concat(self, other: "SampleSet") -> "SampleSet":
        seed = self.seed if self.seed is not None else other.seed
        return SampleSet(np.vstack([self.samples, other.samples]), self.sources + other.sources,
                         self.kinds + other.kinds, seed)


def nominal(rig) -> SampleSet:
    """The rig's nominal plant (QFT: minimum K_qi, omega_n, zeta, Sec. 3.2; or mid values, Eq. 12)."""
    return SampleSet(np.asarray(rig.nominal(), dtype=float)[None, :], ("nominal",), ("nominal",))


def vertices(rig) -> SampleSet:
    """The 8 extreme cases, in the order and with the labels of ``UncertaintyBox.vertices``."""
    labels = tuple(f"vertex {lab}" for lab in rig.box.vertex_labels())
    return SampleSet(rig.box.vertices(), labels, ("vertices",) * 8)


def grid(rig, points_per_axis: int) -> SampleSet:
    """A full factorial grid of k^3 points, k per axis evenly spaced from low to high (faces included)."""
    k = int(points_per_axis)
    if k < 2:
        raise ValueError(f"grid needs at least 2 points per axis (the faces). Found: {points_per_axis!r}")
    axis = np.linspace(0.0, 1.0, k)
    idx = list(itertools.product(range(k), repeat=3))
    u = np.array([[axis[i], axis[j], axis[m]] for i, j, m in idx])
    return SampleSet(rig.box.from_unit_cube(u), tuple(f"grid({i},{j},{m})" for i, j, m in idx), ("grid",) * len(idx))


def random(rig, n: int, seed: int) -> SampleSet:
    """n points uniform in the box from ``numpy.random.default_rng(seed)`` (seed recorded)."""
    n = int(n)
    if n < 0:
        raise ValueError(f"random sample count must be >= 0. Found: {n}")
    u = np.random.default_rng(int(seed)).random((n, 3))
    labels = tuple(np.char.add("random#", np.arange(n).astype(str)).tolist())     # "random#0", ... (one pass)
    return SampleSet(rig.box.from_unit_cube(u), labels, ("random",) * n, int(seed))


def _flag(scope: dict, key: str) -> bool:
    v = scope.get(key, SCOPE_KEYS[key])
    if not isinstance(v, bool):
        raise ValueError(f"scope.{key} must be true or false. Found: {v!r}")
    return v


def _count(scope: dict, key: str) -> int:
    v = scope.get(key, SCOPE_KEYS[key])
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
        raise ValueError(f"scope.{key} must be an integer >= 0. Found: {v!r}")
    return int(v)


def scope_samples(rig, scope: dict | None) -> SampleSet:
    """The samples a requirement's ``scope`` selects, in the order nominal, vertices, grid, random.

    Keys (all optional; defaults in ``SCOPE_KEYS``): ``nominal`` (bool, default true): the rig's
    nominal plant; ``vertices`` (bool, default true): the 8 extreme cases; ``grid`` (int k, default
    0 = none): a k x k x k factorial grid including the faces (k >= 2); ``random`` (int N, default
    0): N uniform draws; ``seed`` (int, default 0): the seed of those draws.  ``worst_case_search``
    is the engine's and is ignored here.  A point that coincides exactly with an earlier one (e.g.
    the QFT nominal = vertex Kq-/wn-/z-, or grid corners = vertices) is kept once, its labels
    joined with " = " and the first kind kept.  Unknown keys, wrong types or an empty selection
    raise ``ValueError`` naming the key and value.
    """
    scope = dict(scope or {})
    unknown = sorted(set(scope) - set(SCOPE_KEYS))
    if unknown:
        raise ValueError(f"unknown scope keys {unknown}; expected some of {sorted(SCOPE_KEYS)}")
    parts = []
    if _flag(scope, "nominal"):
        parts.append(nominal(rig))
    if _flag(scope, "vertices"):
        parts.append(vertices(rig))
    k = _count(scope, "grid")
    if k:
        parts.append(grid(rig, k))
    n_random = _count(scope, "random")
    seed = _count(scope, "seed")
    if n_random:
        parts.append(random(rig, n_random, seed))
    if not parts:
        raise ValueError(f"scope selects no samples: {scope!r}; set nominal, vertices, grid or random")
    allset = parts[0]
    for p in parts[1:]:
        allset = allset.concat(p)
    return _dedupe(allset)


def _dedupe(s: SampleSet) -> SampleSet:
    if len(s) < 2:
        return s
    _, first, inverse = np.unique(s.samples, axis=0, return_index=True, return_inverse=True)
    inverse = np.asarray(inverse).reshape(-1)
    if first.size == len(s):
        return s
    keep = np.sort(first)
    sources = np.asarray(s.sources, dtype=object)
    labels = sources[keep]                          # a point met once keeps its own label
    pos = np.searchsorted(keep, first)              # group -> its position in keep
    for grp in np.flatnonzero(np.bincount(inverse, minlength=first.size) > 1):
        members = np.flatnonzero(inverse == grp)    # ascending: the first one is first[grp]
        labels[pos[grp]] = " = ".join(sources[members])
    return SampleSet(s.samples[keep], tuple(labels.tolist()), tuple(np.asarray(s.kinds, dtype=object)[keep].tolist()),
                     s.seed)


def display_sample(sample) -> dict:
    """A sample in the units humans read (natural frequency in Hz, Eq. 7) for reports."""
    x = np.asarray(sample, dtype=float).reshape(-1)
    if x.shape != (3,):
        raise ValueError(f"display_sample needs one sample of 3 values. Found shape: {np.shape(sample)}")
    return {"flow_gain_in3_s_mA": float(x[0]), "natural_frequency_hz": float(x[1] / (2.0 * math.pi)),
            "damping": float(x[2])}

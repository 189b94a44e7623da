"""The optional ``references:`` section of a rig file: where the rig's source numbers what the report shows.

A rig taken from a publication declares the publication and its numbering of the report's shared
figures and of the equations the captions cite; the record carries it (results.json
``rig.references``) and the report's captions cite those numbers only when it is there, so a
user's own rig never reads "paper Fig. 7" or "Eq. 7 box"::

    references:
      source: "Nam & Hong 2002"
      figures: {bode: "Fig. 7", nichols: "Fig. 6", step: "Fig. 8", integrated_simulation: "Fig. 9", qft: "Sec. 3.2"}
      equations: {uncertainty_box: "Eq. 7", tracking_bounds: "Eq. 9", templates: "Sec. 3.2"}

``figures`` keys are the report's figure keys (``reports.html.FIGURES``); ``equations`` keys are
:data:`EQUATION_KEYS` (``templates``: where the source reports the QFT plant templates, the
Nichols chart's marked frequency).
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["References", "parse_references", "FIGURE_KEYS", "EQUATION_KEYS"]

#: The report's shared figures a rig's source may number (reports.html.FIGURES; a meta-test keeps them equal).
FIGURE_KEYS = ("bode", "nichols", "step", "integrated_simulation", "qft")
#: What the captions cite from the source besides figures.
EQUATION_KEYS = ("uncertainty_box", "tracking_bounds", "templates")


@dataclass(frozen=True)
class References:
    source: str                       # the publication, e.g. "Nam & Hong 2002"
    figures: tuple = ()               # ((figure key, "Fig. 7"), ...)
    equations: tuple = ()             # ((equation key, "Eq. 7"), ...)

    def to_json(self) -> dict:
        return {"source": self.source, "figures": dict(self.figures), "equations": dict(self.equations)}


def _labels(ctx, raw, path: str, keys: tuple) -> tuple:
    if raw is None:
        return ()
    if not ctx.keys(raw, path, set(keys)):
        return ()
    out = []
    for k in keys:
        if k in raw:
            text = ctx.text(raw[k], f"{path}.{k}", "its number in the source, e.g. 'Fig. 7'")
            if text is not None:
                out.append((k, text))
    return tuple(out)


def parse_references(raw, ctx, prefix: str = "references") -> References | None:
    """The rig's ``references:`` (see the module docstring), checked; None when absent or invalid
    (the errors are in ``ctx``)."""
    if raw is None:
        return None
    if not ctx.keys(raw, prefix, {"source", "figures", "equations"}, {"source"}):
        return None
    source = ctx.text(raw.get("source"), f"{prefix}.source", "the publication the rig comes from")
    figures = _labels(ctx, raw.get("figures"), f"{prefix}.figures", FIGURE_KEYS)
    equations = _labels(ctx, raw.get("equations"), f"{prefix}.equations", EQUATION_KEYS)
    return References(source, figures, equations) if source is not None else None

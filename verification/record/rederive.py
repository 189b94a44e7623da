"""What ``dlsq verify`` compares: a recorded qualification record against the one re-derived from
its configuration (both plain JSON data, as read back from a results.json).

:func:`differences` lists (requirement ID or '', field, recorded, re-derived) for every compared
field that differs: every field of every requirement but :data:`VOLATILE` (its wall-clock time),
and the top-level keys :data:`COMPARED`; :data:`NOT_COMPARED` says why the others are not.  Floats
are compared exactly unless ``rtol`` > 0; integers, booleans, strings and ``null`` always exactly
(an int is not a float: 1 and 1.0 differ).
"""
from __future__ import annotations

import math

__all__ = ["differences", "COMPARED", "NOT_COMPARED", "VOLATILE", "short"]

#: top-level keys of results.json compared with the re-derived record
COMPARED = ("schema_version", "overall", "exit_code", "counts", "tally", "proof_coverage", "proof_summary",
            "requirements", "rig", "vertices", "consistency", "traceability", "evidence", "requirement_set", "inputs")
#: top-level keys not compared, and why (README, "dlsq verify")
NOT_COMPARED = {
    "configuration_id": "said separately: it includes the software versions",
    "record_digest": "checked before the re-run",
    "record_signature": "checked before the re-run with --public-key",
    "identity": "the configuration ID's data (inputs and overrides are compared; software is said separately)",
    "software": "said separately when it differs",
    "configuration": "the run's own time, command line and git state",
    "input_versions": "the inputs' git state then, not their content (their SHA-256 is checked)",
    "input_paths": "where the inputs lay in their repository then",
    "dirty": "the inputs' git state then",
    "document": "document control, decides no verdict (its file's SHA-256 is checked)",
    "outputs": "SHA-256 of the files written beside results.json; verify writes none",
    "baseline": "the comparison with another record (dlsq diff re-derives it)",
    "rig.file": "where the rig file lay (its content is compared: rig.sha256, inputs)",
}
#: per-requirement fields not compared: the evaluation's wall-clock time
VOLATILE = frozenset({"duration_s"})


def _same(a, b, rtol: float) -> bool:
    if type(a) is float and type(b) is float and rtol > 0:
        return a == b or (math.isfinite(a) and math.isfinite(b) and abs(a - b) <= rtol * max(abs(a), abs(b)))
    return type(a) is type(b) and a == b if isinstance(a, (int, float)) and isinstance(b, (int, float)) else a == b


def short(x) -> str:
    text = repr(x)
    return text if len(text) <= 100 else text[:97] + "..."


def _walk(a, b, path: str, rtol: float, out: list) -> None:
    """(field, recorded, re-derived) for every leaf where ``a`` and ``b`` differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            sub = f"{path}.{k}" if path else str(k)
            if k not in b:
                out.append((sub, a[k], "(absent)"))
            elif k not in a:
                out.append((sub, "(absent)", b[k]))
            else:
                _walk(a[k], b[k], sub, rtol, out)
        return
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append((f"{path} (length)", len(a), len(b)))
            return
        flat = not any(isinstance(v, (dict, list)) for v in a + b)
        if flat:
            bad = [i for i, (x, y) in enumerate(zip(a, b)) if not _same(x, y, rtol)]
            if bad:
                i = bad[0]
                where = f"{path}[{i}]" + (f" (and {len(bad) - 1} more of {len(a)} elements)" if len(bad) > 1 else "")
                out.append((where, a[i], b[i]))
            return
        for i, (x, y) in enumerate(zip(a, b)):
            _walk(x, y, f"{path}[{i}]", rtol, out)
        return
    if not _same(a, b, rtol):
        out.append((path, a, b))


def differences(recorded: dict, derived: dict, *, rtol: float = 0.0) -> list[tuple[str, str, object, object]]:
    """(requirement ID or '', field, recorded, re-derived) for every compared field that differs."""
    out: list = []
    ra = {r.get("id"): r for r in recorded.get("requirements") or [] if isinstance(r, dict)}
    rb = {r.get("id"): r for r in derived.get("requirements") or [] if isinstance(r, dict)}
    for rid in list(ra) + [i for i in rb if i not in ra]:
        a, b = ra.get(rid), rb.get(rid)
        if a is None or b is None:
            out.append((str(rid), "(requirement)", "(absent)" if a is None else a.get("verdict"),
                        "(absent)" if b is None else b.get("verdict")))
            continue
        found: list = []
        keys = [k for k in a if k not in VOLATILE] + [k for k in b if k not in a and k not in VOLATILE]
        # the verdict and the worst case first: what an auditor looks for
        keys.sort(key=lambda k: (k != "verdict", k != "worst_case", k != "samples_failed"))
        _walk({k: a.get(k, "(absent)") for k in keys}, {k: b.get(k, "(absent)") for k in keys}, "", rtol, found)
        out += [(str(rid), f, x, y) for f, x, y in found]
    if [r.get("id") for r in recorded.get("requirements") or []] != [r.get("id") for r in derived.get("requirements")
                                                                     or []] and set(ra) == set(rb):
        out.append(("", "requirements (order)", list(ra), list(rb)))
    for key in COMPARED:
        if key == "requirements":
            continue
        found = []
        a, b = recorded.get(key, "(absent)"), derived.get(key, "(absent)")
        if key == "rig" and isinstance(a, dict) and isinstance(b, dict):
            # where the rig file lay (its content: rig.sha256 and inputs); a name is resolved to a path
            a, b = ({k: v for k, v in x.items() if k != "file"} for x in (a, b))
        _walk(a, b, key, rtol, found)
        out += [("", f, x, y) for f, x, y in found]
    return out

"""Cross-check of a qualification record: every verdict must follow from what the record itself
shows of the requirement (README.md, "Record digest and cross-check").

A record whose digest matches can still have been forged by someone who recomputed the digest;
this check catches the forger who edits a verdict (or a worst value) without re-deriving the rest.
It re-applies the engine's rules (``verification.engine``) to the recorded evidence:

- the top level: ``overall``, ``exit_code``, ``counts`` and the ``tally`` follow from the verdicts,
  and so do the words the views show (each requirement's ``word``, the traceability rows'
  ``verdict_word``) and the ``proof_coverage`` / ``proof_summary`` (proved or exact only where a
  certificate of that kind is certified);
- ``error``: the record says what went wrong (``error``);
- a decomposition: its verdict is the worst of its children's (error > fail > waived > pass; no
  children: error; a waived child makes a waived parent), each child a requirement of the record
  -- unless waived itself (its own applied waiver), which needs its children's worst to be fail or
  waived;
- ``waived``: a waiver with status ``applied`` and, for a checked requirement, evidence of a
  failure (a waiver turns only a fail into waived);
- a checked requirement (pass, fail, waived) has a worst case; where the worst sample was valid
  (criterion with a value and a margin) the margin is the criterion's margin of the worst value
  (exactly: the same subtraction), the worst value is at or beyond every sampled value of the
  summary statistics on the criterion's bad side, and it violates the criterion exactly when
  ``samples_failed`` > 0; an invalid worst sample (a value, no margin) is a failure;
- a certified certificate: ``lower`` <= ``upper``, its verdict is the one its bounds decide (the
  proved worst side -- ``upper`` for a supremum, ``lower`` for an infimum -- meets the criterion:
  pass, else fail), and the worst value lies on the proved side of it (within the 1e-9 relative
  rounding allowance of ``certify.check_consistent``); a certificate refused as inconsistent makes
  the requirement an error;
- the evidence fails when ``samples_failed`` > 0, the valid worst value violates the criterion,
  the worst sample is invalid, or a certified worst side violates it; then the verdict must be
  fail or waived, otherwise pass.  An informative requirement (no limit) fails only by
  ``samples_failed`` (an undefined metric) and is marked ``informative``.

Nothing here re-computes a metric (``dlsq verify`` re-derives the record); the rules only read the
record, so every record ``dlsq qualify`` writes passes them.
"""
from __future__ import annotations

import math

from dlsq.models.errors import InputError, Issue

__all__ = ["cross_check", "inconsistencies", "CERTIFICATE_RTOL"]

#: The rounding allowance of ``certify.check_consistent``: an evaluated value beyond the proved end
#: by more than this (relative, at least absolute 1e-9) refutes the certificate.
CERTIFICATE_RTOL = 1e-9
_RANK = {"pass": 0, "waived": 1, "fail": 2, "error": 3}
_OPS = ("<", "<=", ">", ">=")
#: start of the reason of a certificate refused as contradicted (``certify.INCONSISTENT``)
_INCONSISTENT = "inconsistent certificate refused"


def _num(x) -> float | None:
    """A finite JSON number as float, else None (booleans are not numbers here)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _holds(op: str, v: float, limit: float) -> bool:
    return {"<": v < limit, "<=": v <= limit, ">": v > limit, ">=": v >= limit}[op]


def _margin(op: str, v: float, limit: float) -> float:
    return v - limit if op in (">", ">=") else limit - v


def _g(x) -> str:
    return f"{x:.6g}" if isinstance(x, float) else repr(x)


def _crit_text(c: dict) -> str:
    return f"{c['op']} {_g(float(c['value']))} {c.get('unit') or ''}".rstrip()


def _requirement(r: dict, by_id: dict) -> list[str]:
    """The inconsistencies of one requirement entry (phrases, without the ID)."""
    out: list[str] = []
    verdict = r.get("verdict")
    check = r.get("check")
    waiver = r.get("waiver")
    applied = isinstance(waiver, dict) and waiver.get("status") == "applied"
    if verdict == "waived" and not applied and check != "decomposition":   # a parent's may be its children's
        out.append("verdict waived without an applied waiver")
    if verdict != "waived" and applied:
        out.append(f"an applied waiver but verdict {verdict}")
    if verdict == "error" and not (isinstance(r.get("error"), str) and r["error"].strip()):
        out.append("verdict error without the error that caused it")
    if check == "decomposition":
        scope = r.get("scope") if isinstance(r.get("scope"), dict) else {}
        kids = scope.get("children")
        if not isinstance(kids, list):
            return out + ["a decomposition without its list of children (scope.children)"]
        missing = [k for k in kids if k not in by_id]
        if missing:
            return out + [f"children {', '.join(map(str, missing))} are not in the record"]
        worst = max((by_id[k].get("verdict") for k in kids), key=_RANK.__getitem__) if kids else "error"
        if applied:                    # waived itself: its own verdict was a fail
            if worst not in ("fail", "waived"):
                out.append(f"waived, but the worst verdict of its children is {worst} (only a fail is waived)")
        elif verdict != worst:
            out.append(f"verdict {verdict}, but the worst verdict of its children ({', '.join(kids)}) is {worst}")
        return out
    if verdict == "error":
        return out
    crit = r.get("criterion") if isinstance(r.get("criterion"), dict) else {}
    op = crit.get("op")
    if op is not None and (op not in _OPS or _num(crit.get("value")) is None):
        return out + [f"criterion {crit!r} is not an op ({', '.join(_OPS)}) with a finite limit"]
    informative = op is None
    if "informative" in r and bool(r.get("informative")) != informative:
        out.append(f"marked informative={r.get('informative')!r} but its criterion is "
                   f"{'none' if informative else _crit_text(crit)}")
    wc = r.get("worst_case")
    if not isinstance(wc, dict):
        return out + [f"verdict {verdict} without a worst case"]
    n_failed = r.get("samples_failed")
    if isinstance(n_failed, bool) or not isinstance(n_failed, int) or n_failed < 0:
        return out + [f"samples_failed {n_failed!r} is not a count"]
    value, margin = _num(wc.get("value")), _num(wc.get("margin"))
    if wc.get("value") is not None and value is None or wc.get("margin") is not None and margin is None:
        return out + [f"worst value {wc.get('value')!r} / margin {wc.get('margin')!r} not numbers"]
    limit = None if informative else float(crit["value"])
    fails = n_failed > 0
    sense = "min" if op in (">", ">=") else "max"
    valid_worst = not informative and value is not None and margin is not None
    if not informative and value is not None and margin is None:
        fails = True                   # an invalid worst sample fails whatever its value
        if n_failed == 0:
            out.append(f"the worst sample is invalid (worst value {_g(value)}, no margin) but samples_failed is 0")
    if valid_worst:
        if margin != _margin(op, value, limit):
            out.append(f"worst margin {_g(margin)} is not the margin {_g(_margin(op, value, limit))} of the worst "
                       f"value {_g(value)} to {_crit_text(crit)}")
        violates = not _holds(op, value, limit)
        fails = fails or violates
        if violates and n_failed == 0:
            out.append(f"the worst value {_g(value)} violates {_crit_text(crit)} but samples_failed is 0")
        if not violates and n_failed > 0:
            out.append(f"samples_failed is {n_failed} but the worst value {_g(value)} meets {_crit_text(crit)}")
    if informative and n_failed == 0 and value is not None:
        valid_worst = True             # every sample valid: the worst is the largest value
    stats = r.get("statistics") if isinstance(r.get("statistics"), dict) else {}
    if valid_worst:
        lo, hi = _num(stats.get("min")), _num(stats.get("max"))
        if sense == "min" and lo is not None and value > lo:
            out.append(f"worst value {_g(value)} is above the smallest sampled value {_g(lo)} (statistics.min)")
        if sense == "max" and hi is not None and value < hi:
            out.append(f"worst value {_g(value)} is below the largest sampled value {_g(hi)} (statistics.max)")
    s_failed = stats.get("failed")
    if isinstance(s_failed, int) and not isinstance(s_failed, bool) and s_failed > n_failed:
        out.append(f"statistics count {s_failed} failing samples but samples_failed is {n_failed}")
    cert = r.get("certificate") if isinstance(r.get("certificate"), dict) else None
    proved_fail, side = False, None
    if cert is not None and str(cert.get("reason") or "").startswith(_INCONSISTENT):
        out.append(f"its certificate was refused as inconsistent ({cert['reason'][:80]}...) but the verdict is "
                   f"{verdict}, not error")
    if cert is not None and r.get("certified") is True:
        lower, upper = _num(cert.get("lower")), _num(cert.get("upper"))
        if lower is None or upper is None or lower > upper:
            out.append(f"certified, but its interval [{cert.get('lower')!r}, {cert.get('upper')!r}] is not one")
        else:
            side = upper if sense == "max" else lower
            proved_fail = not informative and not _holds(op, side, limit)
            decided = "fail" if proved_fail else "pass"
            if cert.get("verdict") != decided:
                out.append(f"its certificate says {cert.get('verdict')!r}, but its proved worst side {_g(side)} "
                           f"{'violates' if proved_fail else 'meets'} "
                           f"{'no limit' if informative else _crit_text(crit)}")
            fails = fails or proved_fail
            if valid_worst:
                if sense == "max" and value > upper + CERTIFICATE_RTOL * max(1.0, abs(upper)):
                    out.append(f"worst value {_g(value)} lies above the certificate's proved upper bound {_g(upper)}")
                if sense == "min" and value < lower - CERTIFICATE_RTOL * max(1.0, abs(lower)):
                    out.append(f"worst value {_g(value)} lies below the certificate's proved lower bound {_g(lower)}")
    if verdict == "pass" and fails:
        why = []
        if n_failed:
            why.append(f"{n_failed} sample(s) fail")
        if valid_worst and not informative and not _holds(op, value, limit):
            why.append(f"the worst value {_g(value)} violates {_crit_text(crit)}")
        if proved_fail:
            why.append(f"its certificate proves the worst side {_g(side)} violates {_crit_text(crit)}")
        if not why:
            why.append("its evidence fails (invalid worst sample or a certified worst side beyond the limit)")
        out.append("verdict pass, but " + " and ".join(why))
    elif verdict in ("fail", "waived") and not fails:
        out.append(f"verdict {verdict}, but no sample fails and the worst value"
                   f"{'' if value is None else ' ' + _g(value)} meets "
                   f"{'its (informative) definition' if informative else _crit_text(crit)}")
    return out


def inconsistencies(doc: dict) -> list[tuple[str, str, str]]:
    """(field, requirement ID or '', what is inconsistent) for every rule ``doc`` breaks."""
    reqs = [r for r in doc.get("requirements") or [] if isinstance(r, dict)]
    by_id = {r["id"]: r for r in reqs if isinstance(r.get("id"), str)}
    found = []
    for i, r in enumerate(reqs):
        try:
            phrases = _requirement(r, by_id)
        except (KeyError, TypeError, ValueError) as exc:   # a field of an unexpected shape
            phrases = [f"an entry of unexpected shape ({type(exc).__name__}: {exc})"]
        found += [(f"requirements.{i}", str(r.get("id")), p) for p in phrases]
    verdicts = [r.get("verdict") for r in reqs]
    if "overall" in doc:
        overall = ("not qualified" if {"fail", "error"} & set(verdicts) else
                   "qualified with deviations" if "waived" in verdicts else "qualified")
        if doc.get("overall") != overall:
            found.append(("overall", "", f"overall {doc.get('overall')!r}, but the verdicts make it {overall!r}"))
        if "exit_code" in doc and doc.get("exit_code") != (1 if overall == "not qualified" else 0):
            found.append(("exit_code", "", f"exit_code {doc.get('exit_code')!r} does not follow from {overall!r}"))
    counts = doc.get("counts")
    if isinstance(counts, dict):
        actual = {v: verdicts.count(v) for v in _RANK}
        if {k: counts.get(k) for k in actual} != actual:
            found.append(("counts", "", f"counts {counts!r}, but the verdicts count {actual!r}"))
    try:
        found += _word_issues(doc, reqs)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:   # a field of an unexpected shape
        found.append(("tally", "", f"words or tally of unexpected shape ({type(exc).__name__}: {exc})"))
    try:
        found += _proof_issues(doc, reqs)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        found.append(("proof_coverage", "", f"proof coverage of unexpected shape ({type(exc).__name__}: {exc})"))
    return found


def _proof_issues(doc: dict, reqs: list) -> list[tuple[str, str, str]]:
    """``proof_coverage`` and ``proof_summary`` re-derived from the requirements' own entries
    (``summary.proof_coverage``, ``summary.proof_summary``): *proved* or *exact* only where the
    certificate is certified (of that kind), a decomposition's kind from its children's.  A
    requirement is taken as a simulation requirement when its method is ``simulation`` or the record
    says so of an uncertified one (both are unproved)."""
    from types import SimpleNamespace

    from dlsq.verification.record.summary import proof_coverage, proof_summary

    coverage = doc.get("proof_coverage")
    if coverage is None:
        return []
    entries = [r for r in reqs if isinstance(r.get("id"), str) and r.get("verdict") in _RANK]
    outcomes = [SimpleNamespace(requirement_id=r["id"], check=r.get("check"), verdict=r["verdict"],
                                certified=bool(r.get("certified")), certificate=r.get("certificate"),
                                criterion=r.get("criterion"), error=r.get("error"),
                                samples_evaluated=r.get("samples_evaluated")) for r in entries]
    children = {r["id"]: [c["id"] for c in entries if r["id"] in (c.get("derived_from") or ())]
                for r in entries if r.get("check") == "decomposition"}
    simulation = {r["id"] for r in entries if r.get("method") == "simulation"
                  or (not r.get("certified") and (coverage.get(r["id"]) or {}).get("kind") == "simulation")}
    certificates = bool((doc.get("configuration") or {}).get("certificates", True))
    actual = proof_coverage(outcomes, children, simulation, certificates)
    found = []
    for rid, entry in actual.items():
        got = coverage.get(rid)
        if got != entry:
            shown = got.get("kind") if isinstance(got, dict) else got
            found.append((f"proof_coverage.{rid}", rid, f"proof coverage {shown!r}, but the requirement's "
                          f"certificate and children make it {entry['kind']!r}"))
    for rid in set(coverage) - set(actual):
        found.append((f"proof_coverage.{rid}", str(rid), "proof coverage of a requirement the record does not hold"))
    if "proof_summary" in doc and doc["proof_summary"] != proof_summary(actual):
        found.append(("proof_summary", "", f"proof summary {(doc['proof_summary'] or {}).get('text')!r}, but the "
                      f"coverage counts {proof_summary(actual)['text']!r}"))
    return found


def _word_issues(doc: dict, reqs: list) -> list[tuple[str, str, str]]:
    """The words the views show (each requirement's ``word``/``word_key``, the traceability rows'
    ``verdict_word``, the ``tally``) must be the ones its verdicts give (``summary.word_key``,
    ``summary.tally_counts``): a forger who edits only a shown word is caught too."""
    from types import SimpleNamespace

    from dlsq.verification.record.summary import tally_counts, word, word_key

    found = []
    outcomes = []
    for i, r in enumerate(reqs):
        if r.get("verdict") not in _RANK:
            continue
        o = SimpleNamespace(verdict=r["verdict"], check=r.get("check"), criterion=r.get("criterion"))
        outcomes.append(o)
        key = word_key(o)
        if "word_key" in r and r["word_key"] != key:
            found.append((f"requirements.{i}.word_key", str(r.get("id")),
                          f"word_key {r['word_key']!r}, but verdict {r['verdict']!r} makes it {key!r}"))
        if "word" in r and r["word"] != word(key):
            found.append((f"requirements.{i}.word", str(r.get("id")),
                          f"word {r['word']!r}, but verdict {r['verdict']!r} is shown as {word(key)!r}"))
    shown = {r["id"]: word(word_key(SimpleNamespace(verdict=r["verdict"], check=r.get("check"),
                                                    criterion=r.get("criterion"))))
             for r in reqs if r.get("verdict") in _RANK and isinstance(r.get("id"), str)}
    rows = (doc.get("traceability") or {}).get("rows") if isinstance(doc.get("traceability"), dict) else None
    for i, row in enumerate(rows or ()):
        if isinstance(row, dict) and "verdict_word" in row and isinstance(row.get("id"), str) \
                and row["id"] in shown \
                and row["verdict_word"] != shown[row["id"]]:
            found.append((f"traceability.rows.{i}.verdict_word", str(row.get("id")),
                          f"verdict_word {row['verdict_word']!r}, but the requirement's verdict is shown as "
                          f"{shown[row['id']]!r}"))
    tally = doc.get("tally")
    if isinstance(tally, dict) and len(outcomes) == len(reqs):
        actual = tally_counts(outcomes)
        if tally != actual:
            found.append(("tally", "", f"tally {tally.get('text')!r}, but the verdicts tally {actual['text']!r}"))
    return found


def cross_check(doc: dict, path) -> None:
    """Raise ``InputError`` (one issue per inconsistency, naming the requirement) unless every
    verdict of ``doc`` follows from its recorded evidence (module docstring)."""
    found = inconsistencies(doc)
    if found:
        raise InputError([Issue(str(path), None, field, f"{rid + ': ' if rid else ''}inconsistent record: {what}",
                                None, "a record whose verdicts follow from its evidence (dlsq verify re-derives it)")
                          for field, rid, what in found])

"""The one-line summary of a requirement's outcome, and the verdict words: one formatter for all.

The engine stores :func:`message` as ``Outcome.message``; the CLI prints :func:`summary_line`;
the pytest plugin and junit.xml show ``Outcome.message``; the report shows the record's message
and words.  Nothing else formats a verdict line, so the four views cannot drift apart.

``message(o)``::

    DLS-FRQ-001 FAIL: bandwidth worst 6.5 Hz at 40.8 rad/s, limit >= 35 Hz; 2009/2009 samples fail;
    worst sample flow_gain_in3_s_mA=1.831, natural_frequency_hz=40, damping=0.5 (Kq-/wn-/z-)

``summary_line(o)``: ``VERDICT ID title: <the part of the message after "ID VERDICT: ">``.
"""
from __future__ import annotations

import math

__all__ = ["certificate_note", "VERDICT_WORDS", "VERDICT_MEANINGS", "word", "detail", "message", "summary_line",
           "decomposition_message", "error_message", "overall_line", "outcome_word", "is_informative",
           "INFORMATIVE_WORD", "TALLY_KEYS", "word_key", "tally_counts", "tally_text", "tally",
           "PROOF_KINDS", "PROOF_MEANINGS", "proof_kind", "proof_coverage", "proof_summary"]

#: The word shown for each verdict ("unverified": a requirement without an outcome in the record;
#: "informative": a passing *informative* requirement, a check with no limit, measured and shown and
#: judged only on whether its metric is defined: not PASS, which would claim a limit was met).
#: The one vocabulary of every view: the console, the report, junit.xml and the ReqIF export show
#: these words (the record carries them: each requirement's ``word``, the ``tally``, the
#: traceability block's ``verdicts``), and the tally counts requirements by them.
VERDICT_WORDS = {"pass": "PASS", "informative": "INFO", "fail": "FAIL", "waived": "WAIVED", "error": "ERROR",
                 "unverified": "UNVERIFIED"}
INFORMATIVE_WORD = VERDICT_WORDS["informative"]
#: What each word means (the report's legend).
VERDICT_MEANINGS = {
    "pass": "every evaluated sample meets the criterion",
    "informative": "informative requirement (no limit): its metric is defined on every evaluated sample and "
                   "is shown; no limit is judged",
    "fail": "at least one sample does not (or its metric is undefined, e.g. an unstable loop)",
    "waived": "failed, covered by a recorded deviation; the measured value is still shown",
    "error": "the check could not be evaluated",
    "unverified": "no outcome in the record (no executable check, or not evaluated)",
}
#: The tally's categories, in the order the tally lists them (the keys of :data:`VERDICT_WORDS`
#: an outcome can have).
TALLY_KEYS = ("pass", "informative", "waived", "fail", "error")


def word(verdict: str) -> str:
    return VERDICT_WORDS.get(verdict, str(verdict).upper())


def is_informative(o) -> bool:
    """A requirement outcome with a check but no limit (``criterion.op`` None)."""
    return o.check != "decomposition" and not (o.criterion or {}).get("op")


def word_key(o) -> str:
    """The key of an outcome's word: ``informative`` for a passing informative requirement, else its
    verdict."""
    return "informative" if o.verdict == "pass" and is_informative(o) else o.verdict


def outcome_word(o) -> str:
    """The word of an outcome: :data:`INFORMATIVE_WORD` for a passing informative requirement, else
    :func:`word` of its verdict."""
    return word(word_key(o))


def _num(x) -> str:
    return f"{x:.4g}"


def _sample_text(sample: dict) -> str:
    return ", ".join(f"{k}={_num(v)}" if isinstance(v, (int, float)) and not isinstance(v, bool) else f"{k}={v}"
                     for k, v in (sample or {}).items())


def _limit_text(crit: dict) -> str:
    if not crit or crit.get("op") is None:
        return "informative, no limit"
    unit = crit.get("unit") or ""
    return f"limit {crit['op']} {crit['value']:g} {unit}".rstrip()


def detail(o) -> str:
    """The outcome's summary without the leading ``ID VERDICT: ``."""
    if o.check == "decomposition":
        head = f"{o.requirement_id} {word(o.verdict)}: "
        return o.message[len(head):] if o.message.startswith(head) else o.message.partition(": ")[2]
    if o.verdict == "error" and o.worst_case is None:       # the check itself could not be evaluated
        return f"check {o.check!r} raised {o.error}"
    wc = o.worst_case
    if wc is None:
        return "no worst case"
    unit = (o.criterion or {}).get("unit") or ""
    val = f"{_num(wc.value)} {unit}".rstrip() if wc.value is not None else "undefined"
    if wc.note:
        val += f" ({wc.note})"
    at = wc.frequency_rad_s
    where = f" at {_num(at)} rad/s" if at is not None and math.isfinite(at) else ""
    label = getattr(wc, "label", "") or wc.source
    text = (f"{o.check} worst {val}{where}, {_limit_text(o.criterion)}; "
            f"{o.samples_failed}/{o.samples_evaluated} samples fail; "
            f"worst sample {_sample_text(wc.sample)} ({label})")
    indep = tuple(getattr(wc, "independent_of", ()) or ())
    if indep:
        text += f"; the metric does not depend on {', '.join(indep)}"
    text += certificate_note(o)
    w = o.waiver or {}
    if o.verdict == "waived":
        where = f" ({w['file']}:{w['line']})" if w.get("file") else ""
        text += f"; waived by a recorded deviation{where}"
    elif w.get("status"):
        text += f"; waiver {w['status']}"
    return text


def message(o) -> str:
    """``ID VERDICT: detail`` (``Outcome.message``)."""
    return f"{o.requirement_id} {outcome_word(o)}: {detail(o)}"


def summary_line(o) -> str:
    """The CLI's line: verdict, ID and title, then the detail."""
    return f"{outcome_word(o):<7} {o.requirement_id:<12} {o.title}: {detail(o)}"


def decomposition_message(requirement_id: str, verdict: str, children) -> str:
    """The message of a decomposition: the worst of its children, naming the ones that set it, and
    the children's tally (:func:`tally_text`)."""
    kids = list(children)
    if not kids:
        return f"{requirement_id} {word(verdict)}: no children to decompose into"
    bad = [o.requirement_id for o in kids if o.verdict == verdict and verdict != "pass"]
    named = f" ({', '.join(bad)})" if bad else ""
    return f"{requirement_id} {word(verdict)}: worst of {len(kids)} children{named}; {_count_text(_count(kids))}"


def _count(items) -> dict:
    return {k: sum(word_key(o) == k for o in items) for k in TALLY_KEYS}


def _count_text(counts: dict) -> str:
    return ", ".join(f"{n} {word(k)}" for k, n in counts.items() if n) or "none"


def tally_counts(outcomes) -> dict:
    """The tally of a qualification, the one every view shows (the record's ``tally``):
    ``{"requirements": {key: n}, "decompositions": {key: n}, "text": ...}`` with the keys of
    :data:`TALLY_KEYS`.  The requirements with a check of their own are counted apart from the
    decompositions (whose verdict is their children's, so one waiver does not read as two), each
    by its word (a passing informative requirement is INFO, not PASS)."""
    own = [o for o in outcomes if o.check != "decomposition"]
    dec = [o for o in outcomes if o.check == "decomposition"]
    out = {"requirements": _count(own), "decompositions": _count(dec)}
    out["text"] = tally_text(out)
    return out


def tally_text(counts: dict) -> str:
    """``9 PASS, 1 INFO, 5 FAIL; decompositions: 1 FAIL`` from :func:`tally_counts`' counts."""
    if "requirements" not in counts:            # plain counts by verdict or word key
        return _count_text(counts)
    text = _count_text(counts.get("requirements") or {})
    dec = counts.get("decompositions") or {}
    if any(dec.values()):
        text += f"; decompositions: {_count_text(dec)}"
    return text


def tally(outcomes) -> str:
    """The tally's text (:func:`tally_counts`)."""
    return tally_counts(outcomes)["text"]


def error_message(requirement_id: str, check: str, error: str) -> str:
    return f"{requirement_id} {word('error')}: check {check!r} raised {error}"


def overall_line(overall: str, counts, exit_code: int, requirement_set: dict | None = None,
                 proof: dict | None = None) -> str:
    """``Overall: VERDICT (qualifiers) (tally); P of M requirements proved or decided exactly; exit N;
    requirement set NAME (n, fingerprint)``: the qualifiers say *partial* / *synthetic*
    (``verification.requirement_set.qualifiers``); ``counts``: the tally's text (:func:`tally`) or its
    counts (:func:`tally_counts`); ``proof``: the record's ``proof_summary`` (:func:`proof_summary`),
    whose count of proved and exact requirements (``proved_text``) the line states."""
    from dlsq.verification.requirements.requirement_set import qualifiers, set_text

    tally = tally_text(counts) if isinstance(counts, dict) else str(counts)
    words = qualifiers(requirement_set)
    said = f" ({'; '.join(words)})" if words else ""
    where = f"; {set_text(requirement_set)}" if requirement_set else ""
    proved = f"; {proof['proved_text']}" if proof and proof.get("proved_text") else ""
    return f"Overall: {overall.upper()}{said} ({tally}){proved}; exit {exit_code}{where}"


#: How a requirement's verdict is established (the record's ``proof_coverage``), strongest first.
PROOF_KINDS = ("proved", "exact", "simulation", "sampled")
PROOF_MEANINGS = {
    "proved": "certified over the continuous uncertainty box: the worst value is proved to lie in an interval "
              "and the interval decides the verdict",
    "exact": "parameter-free (one value of the rig, no box to cover): decided exactly, the value proved to lie "
             "in an interval beyond floating-point rounding",
    "simulation": "simulation evidence: the nonlinear simulation at the scope's samples, no proof over the box",
    "sampled": "sampled (and searched) only: no certificate, for the reason given",
}


def _interval(c: dict, unit: str) -> str:
    return f"[{c['lower']:.6g}, {c['upper']:.6g}] {unit}".rstrip()


def proof_kind(o, simulation: bool = False, certificates: bool = True) -> tuple:
    """(kind, reason) of a requirement outcome with a check of its own: ``exact`` / ``proved`` when
    its certificate is proved (kind "exact" / over the box), else ``simulation`` for a simulation
    requirement (``simulation``: its method or its check's kind), else ``sampled`` with why not
    certified (the certificate's refusal reason; ``certificates`` False: the run skipped them)."""
    c = o.certificate or {}
    unit = (o.criterion or {}).get("unit") or ""
    if o.certified and c.get("lower") is not None:
        if c.get("kind") == "exact":
            return "exact", f"parameter-free: decided exactly, value in {_interval(c, unit)}"
        return "proved", f"certified over the box: worst value in {_interval(c, unit)}"
    if simulation:
        return "simulation", (f"simulation evidence only: {o.samples_evaluated} run(s) of the simulation; "
                              "no transfer-function structure to bound")
    if o.verdict == "error" and not c:
        return "sampled", f"the check could not be evaluated: {o.error}"
    if not c:
        return "sampled", ("certificates not computed in this run (configuration.certificates is false)"
                           if not certificates else "no certificate attempted")
    return "sampled", c.get("reason") or "the certificate was not proved"


def proof_coverage(outcomes, children: dict, simulation=(), certificates: bool = True) -> dict:
    """The record's ``proof_coverage``: requirement ID -> ``{kind, reason, decomposition}``, in the
    outcomes' order.  ``children``: decomposition ID -> its children's IDs; ``simulation``: the IDs
    of simulation requirements.  A decomposition has the kind of its weakest child (order
    sampled < simulation < proved/exact; "exact" only if every child is exact), the reason naming
    the children of that kind; one without children is sampled."""
    sim = set(simulation)
    out: dict = {}
    own = [o for o in outcomes if o.check != "decomposition"]
    for o in own:
        kind, reason = proof_kind(o, o.requirement_id in sim, certificates)
        out[o.requirement_id] = {"kind": kind, "reason": reason, "decomposition": False}
    rank = {"sampled": 0, "simulation": 1, "exact": 2, "proved": 2}

    def resolve(rid, seen=()):
        if rid in out:
            return out[rid]
        kids = [k for k in children.get(rid, ()) if k not in seen]
        got = [(k, resolve(k, seen + (rid,))) for k in kids]
        got = [(k, e) for k, e in got if e is not None]
        if not got:
            entry = {"kind": "sampled", "reason": "decomposition without evaluated children", "decomposition": True}
        else:
            low = min(rank[e["kind"]] for _, e in got)
            weakest = [(k, e) for k, e in got if rank[e["kind"]] == low]
            if low == 2:
                kind = "exact" if all(e["kind"] == "exact" for _, e in got) else "proved"
            else:
                kind = weakest[0][1]["kind"]
            ids = ", ".join(k for k, _ in weakest)
            entry = {"kind": kind, "reason": f"weakest of {len(got)} children: {kind} ({ids})"
                     if low < 2 else f"every one of {len(got)} children proved or decided exactly",
                     "decomposition": True}
        out[rid] = entry
        return entry

    for o in outcomes:
        if o.check == "decomposition":
            resolve(o.requirement_id)
    return {o.requirement_id: out[o.requirement_id] for o in outcomes if o.requirement_id in out}


def proof_summary(coverage: dict) -> dict:
    """The record's ``proof_summary`` of a ``proof_coverage``: ``{"requirements": {kind: n},
    "decompositions": {kind: n}, "total": n, "text", "proved_text"}`` (requirements with a check of
    their own counted apart from the decompositions, as in the tally).  ``text``: the console's line
    and the report's caption, ``Proof coverage: 9 proved, 1 exact, 5 simulation, 0 sampled (of 15
    requirements with a check; decompositions: 1 simulation)``; ``proved_text``: the overall line's
    ``10 of 15 requirements proved or decided exactly``."""
    entries = list((coverage or {}).values())
    own = [e for e in entries if not e.get("decomposition")]
    dec = [e for e in entries if e.get("decomposition")]
    out = {"requirements": {k: sum(e.get("kind") == k for e in own) for k in PROOF_KINDS},
           "decompositions": {k: sum(e.get("kind") == k for e in dec) for k in PROOF_KINDS},
           "total": len(own)}
    text = ", ".join(f"{out['requirements'][k]} {k}" for k in PROOF_KINDS)
    more = ", ".join(f"{v} {k}" for k, v in out["decompositions"].items() if v)
    more = f"; decompositions: {more}" if more else ""
    out["text"] = f"Proof coverage: {text} (of {out['total']} requirements with a check{more})"
    proved = out["requirements"]["proved"] + out["requirements"]["exact"]
    out["proved_text"] = f"{proved} of {out['total']} requirements proved or decided exactly"
    return out


def certificate_note(o) -> str:
    """``; certified worst in [lo, hi] unit (n cells)`` or why not, for the one-line message."""
    c = getattr(o, "certificate", None)
    if not c:
        return ""
    unit = (o.criterion or {}).get("unit") or ""
    if c.get("lower") is None:
        return f"; not certified: {c.get('reason', '')}"
    if c.get("kind") == "exact":
        text = (f"; {'decided exactly' if o.certified else 'NOT decided exactly'} (parameter-free): value in "
                f"[{c['lower']:.9g}, {c['upper']:.9g}] {unit}").rstrip()
        return text + (f": {c.get('reason', '')}" if o.certified and c.get("verdict") == "fail" else "")
    text = (f"; {'certified' if o.certified else 'NOT certified'} worst in [{c['lower']:.6g}, {c['upper']:.6g}] "
            f"{unit} ({c.get('cells', 0)} cells)")
    if o.certified and c.get("verdict") == "fail":
        text += f": {c.get('reason', '')}"
    return text

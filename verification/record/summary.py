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
           "INFORMATIVE_WORD", "tally"]

#: The word shown for each verdict ("unverified": a requirement without an outcome in the record).
VERDICT_WORDS = {"pass": "PASS", "fail": "FAIL", "waived": "WAIVED", "error": "ERROR", "unverified": "UNVERIFIED"}
#: The word shown for a passing *informative* requirement (a check with no limit: measured and
#: shown, judged only on whether the metric is defined): not PASS, which would claim a limit was met.
INFORMATIVE_WORD = "INFO"
#: What each verdict means (the report's legend).
VERDICT_MEANINGS = {
    "pass": "every evaluated sample meets the criterion",
    "fail": "at least one sample does not (or its metric is undefined, e.g. an unstable loop)",
    "waived": "failed, covered by a recorded deviation; the measured value is still shown",
    "error": "the check could not be evaluated",
    "unverified": "no outcome in the record (no executable check, or not evaluated)",
}


def word(verdict: str) -> str:
    return VERDICT_WORDS.get(verdict, str(verdict).upper())


def is_informative(o) -> bool:
    """A requirement outcome with a check but no limit (``criterion.op`` None)."""
    return o.check != "decomposition" and not (o.criterion or {}).get("op")


def outcome_word(o) -> str:
    """The word of an outcome: :data:`INFORMATIVE_WORD` for a passing informative requirement, else
    :func:`word` of its verdict."""
    return INFORMATIVE_WORD if o.verdict == "pass" and is_informative(o) else word(o.verdict)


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
    """The message of a decomposition: the worst of its children, naming the ones that set it."""
    kids = list(children)
    if not kids:
        return f"{requirement_id} {word(verdict)}: no children to decompose into"
    bad = [o.requirement_id for o in kids if o.verdict == verdict and verdict != "pass"]
    named = f" ({', '.join(bad)})" if bad else ""
    counts = {k: sum(o.verdict == k for o in kids) for k in ("pass", "waived", "fail", "error")}
    tally = ", ".join(f"{n} {k}" for k, n in counts.items() if n)
    return f"{requirement_id} {word(verdict)}: worst of {len(kids)} children{named}; {tally}"


def tally(outcomes) -> str:
    """``9 pass (1 informative), 1 waived, 5 fail; decompositions: 1 waived``: the requirements with a
    check of their own counted apart from the decompositions (whose verdict is their children's,
    so one waiver does not read as two)."""
    own = [o for o in outcomes if o.check != "decomposition"]
    dec = [o for o in outcomes if o.check == "decomposition"]

    def count(items, info=False):
        parts = []
        for k in ("pass", "waived", "fail", "error"):
            n = sum(o.verdict == k for o in items)
            if n:
                extra = sum(o.verdict == k and is_informative(o) for o in items) if info and k == "pass" else 0
                parts.append(f"{n} {k}" + (f" ({extra} informative)" if extra else ""))
        return ", ".join(parts)

    text = count(own, info=True)
    if dec:
        text += f"; decompositions: {count(dec)}"
    return text


def error_message(requirement_id: str, check: str, error: str) -> str:
    return f"{requirement_id} {word('error')}: check {check!r} raised {error}"


def overall_line(overall: str, counts: dict, exit_code: int, requirement_set: dict | None = None) -> str:
    """``Overall: VERDICT (qualifiers) (tally); exit N; requirement set NAME (n, fingerprint)``: the
    qualifiers say *partial* / *synthetic* (``verification.requirement_set.qualifiers``)."""
    from dlsq.verification.requirements.requirement_set import qualifiers, set_text

    tally = ", ".join(f"{n} {k}" for k, n in counts.items() if n) if isinstance(counts, dict) else str(counts)
    words = qualifiers(requirement_set)
    said = f" ({'; '.join(words)})" if words else ""
    where = f"; {set_text(requirement_set)}" if requirement_set else ""
    return f"Overall: {overall.upper()}{said} ({tally}); exit {exit_code}{where}"


def certificate_note(o) -> str:
    """``; certified worst in [lo, hi] unit (n cells)`` or why not, for the one-line message."""
    c = getattr(o, "certificate", None)
    if not c:
        return ""
    unit = (o.criterion or {}).get("unit") or ""
    if c.get("lower") is None:
        return f"; not certified: {c.get('reason', '')}"
    text = (f"; {'certified' if o.certified else 'NOT certified'} worst in [{c['lower']:.6g}, {c['upper']:.6g}] "
            f"{unit} ({c.get('cells', 0)} cells)")
    if o.certified and c.get("verdict") == "fail":
        text += f": {c.get('reason', '')}"
    return text

"""Conditions and expected events of a parsed sentence.

* A subordinate clause opened by ``if / unless / when / whenever / while / until / after /
  before / once / as soon as`` becomes a :class:`Condition` of the steps it governs: a leading
  clause (``If the light is off, press ... and ...``) governs every step after it in the
  sentence, a trailing one (``hold START until the light flashes``) the step right before it.
  ``once`` counts only with a finite verb of its own (``press the key once`` is a count).
* A declarative main clause (``the kettle switches off automatically``, ``the READY light comes
  on``) becomes an :class:`Event` the executor can wait for; statements of permission or ability
  (``can be washed``, ``may``) and copulas (``the blades are sharp``) are not events.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

from manualbot.instructions.model import Condition, Event, Step
from manualbot.instructions.rules import _PARTICLE_WORDS, _Parsed, _chunk_at, _toks

if TYPE_CHECKING:
    from spacy.tokens import Token

_CONDITION_WORDS = frozenset({"if", "unless", "when", "whenever", "while", "until", "till", "after",
                              "before", "once"})
_FINITE = frozenset({"VBZ", "VBP", "VBD", "MD"})
_CLAUSE_ENDS = frozenset({",", ";", ":", "(", ")", "."})
_BE_HAVE = frozenset({"be", "is", "are", "was", "were", "been", "am", "'s", "'re", "has", "have", "had"})
_PERMISSION = frozenset({"can", "could", "may", "might", "should", "must", "shall", "cannot", "ca"})


def _condition_clauses(p: _Parsed, verbs: set[int]) -> list[tuple[str, int, int]]:
    """(kind, first token, end token) of each condition clause of the sentence."""
    doc = _toks(p.sent.root)
    lo, hi = p.sent.start, p.sent.end
    out: list[tuple[str, int, int]] = []
    i = lo
    while i < hi:
        w = doc[i].lower_
        if w == "as" and i + 2 < hi and doc[i + 1].lower_ == "soon" and doc[i + 2].lower_ == "as":
            kind, body = "as soon as", i + 3
        elif w in _CONDITION_WORDS:
            kind, body = ("until" if w == "till" else w), i + 1
        else:
            i += 1
            continue
        end = body
        while end < hi and doc[end].text not in _CLAUSE_ENDS and end not in verbs and \
                not (doc[end].lower_ in ("and", "or", "then") and end + 1 in verbs):
            end += 1
        if end == body or (kind == "once" and not any(doc[k].tag_ in _FINITE for k in range(body, end))):
            i += 1  # 'press the key once': a count, not a condition
            continue
        out.append((kind, i, end))
        i = end
    return out


def _condition(p: _Parsed, clause: tuple[str, int, int]) -> Condition | None:
    kind, start, end = clause
    doc = _toks(p.sent.root)
    words = doc[start + (3 if kind == "as soon as" else 1):end]
    if not words:
        return None
    return Condition(kind=kind, text=" ".join(t.text for t in words),
                     span=(p.src(doc[start].idx), p.src_end(words[-1].idx + len(words[-1].text))))


def attach_conditions(p: _Parsed, steps: list[tuple[Step, int]]) -> list[Step]:
    """The steps with the conditions that govern them (see the module doc)."""
    verbs = {v for _s, v in steps}
    conds = _condition_clauses(p, verbs)
    if not conds:
        return [s for s, _v in steps]
    doc = _toks(p.sent.root)
    by_step: list[list[Condition]] = [[] for _ in steps]
    for kind, start, end in conds:
        cond = _condition(p, (kind, start, end))
        if cond is None:
            continue
        after = [k for k, (_s, v) in enumerate(steps) if v > start]
        before = [k for k, (_s, v) in enumerate(steps) if v < start]
        leading = bool(after) and (not before or (end < p.sent.end and doc[end].text == ","
                                                  and steps[after[0]][1] <= end + 2))
        if leading:
            governed = after
        elif before:
            last_verb = steps[before[-1]][1]
            governed = [k for k in before if steps[k][1] == last_verb]
        else:
            governed = []
        for k in governed:
            by_step[k].append(cond)
    return [replace(s, conditions=list(c)) if c else s for (s, _v), c in zip(steps, by_step)]


def events_of(p: _Parsed, steps: list[tuple[Step, int]], sentence_index: int,
              steps_before: int) -> list[Event]:
    """Declarative main clauses of the sentence as expected events."""
    doc = _toks(p.sent.root)
    lo, hi = p.sent.start, p.sent.end
    verbs = {v for _s, v in steps}
    conds = _condition_clauses(p, verbs)
    cond_ranges = [(s, e) for _k, s, e in conds]
    out: list[Event] = []
    for t in doc[lo:hi]:
        if t.i in verbs or t.i == p.skip or not _is_event_verb(t):
            continue
        if any(s <= t.i < e for s, e in cond_ranges):
            continue
        subj = next((c for c in t.children if c.dep_ in ("nsubj", "nsubjpass") and c.i != p.skip), None)
        if subj is None or subj.lower_ in ("you", "i", "we", "it", "this", "that", "they"):
            continue
        ch = _chunk_at(doc, subj.left_edge.i, subj.i + 1, set())
        if ch is None:
            continue
        particle = next((c for c in t.children if c.dep_ == "prt"), None)
        if particle is None and t.i + 1 < hi and doc[t.i + 1].lower_ in _PARTICLE_WORDS and \
                doc[t.i + 1].tag_ in ("RP", "RB", "IN") and (t.i + 2 >= hi or doc[t.i + 2].tag_ not in ("DT", "PRP$")):
            particle = doc[t.i + 1]
        predicate = t.lower_ + (f" {particle.lower_}" if particle is not None else "")
        first = subj.left_edge
        last = max(t.right_edge, particle or t, key=lambda x: x.i)
        while last.i > first.i and last.text in _CLAUSE_ENDS:
            last = doc[last.i - 1]
        after = steps_before - 1 + sum(1 for _s, v in steps if v < t.i)
        left, right = min(x.i for x in t.subtree), max(x.i for x in t.subtree)
        conditions = [_condition(p, c) for c in conds if left <= c[1] <= right and not any(
            c[1] <= v < c[2] for v in verbs)]
        out.append(Event(
            text=" ".join(x.text for x in doc[first.i:last.i + 1]),
            subject=[w.text for w in ch.words],
            predicate=predicate,
            sentence_index=sentence_index,
            span=(p.src(first.idx), p.src_end(last.idx + len(last.text))),
            after_step=after,
            conditions=[c for c in conditions if c is not None],
        ))
    return out


def _is_event_verb(t: Token) -> bool:
    """A finite main-clause verb of a statement about the appliance."""
    if t.dep_ not in ("ROOT", "conj") or (t.dep_ == "conj" and t.head.dep_ != "ROOT"):
        return False
    kids = list(t.children)
    if any(c.dep_ == "mark" for c in kids):
        return False
    aux = [c for c in kids if c.dep_ in ("aux", "auxpass")]
    if any(c.lower_ in _PERMISSION for c in aux) or any(c.dep_ == "neg" for c in kids):
        return False
    if t.lower_ in _BE_HAVE:
        return False
    if t.tag_ in ("VBZ", "VBP", "VBD"):
        return True
    if t.tag_ == "VBN" and any(c.dep_ == "auxpass" and c.tag_ in ("VBZ", "VBP") for c in aux):
        return True  # 'the remaining time is shown'
    return t.tag_ == "VB" and any(c.lower_ in ("will", "'ll") for c in aux)

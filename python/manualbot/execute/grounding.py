"""Grounding: a plan target ("Lock/Unlock key", "the cup") -> the task's part or object it names.

Every part and object of a task folder carries the words a manual may use for it. A target
matches a candidate phrase when every content word of the target (lower-cased, singular, with
articles and generic adjectives dropped) appears among the phrase's words; the score is the
fraction of the phrase's words the target covers, plus a bonus when the target's head noun (its
last word) is the phrase's head. The best candidate must match and beat the next one; otherwise
grounding fails with an error that names the candidates, never silently picking a wrong part
("Start button" against a lone "door release button" fails: "start" is not one of its words).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from manualbot.errors import ExecutionError
from manualbot.task_folder import TaskSpec

_DROP = frozenset({"the", "a", "an", "this", "that", "these", "those", "its", "their", "your", "of", "to", "on", "in",
                   "required", "desired", "appropriate", "main", "hot", "cold", "empty", "clean", "new"})
MIN_SCORE = 0.5


@dataclass(frozen=True)
class Grounding:
    """What a target names: ``kind`` is ``"part"`` or ``"object"``, ``name`` its key in the task
    folder, ``score`` in (0, 1.5], ``phrase`` the word list it matched."""

    target: str
    kind: str
    name: str
    score: float
    phrase: str


def _tokens(text: str) -> list[str]:
    words = [w for w in re.split(r"[^a-z0-9]+", text.lower()) if w and w not in _DROP]
    return [_singular(w) for w in words]


def tokens(text: str) -> list[str]:
    """The content words of ``text`` as grounding compares them (lower-cased, singular, articles
    and generic adjectives dropped)."""
    return _tokens(text)


def _singular(w: str) -> str:
    if len(w) > 3 and w.endswith("ies"):
        return w[:-3] + "y"
    if len(w) > 3 and w.endswith("s") and not w.endswith("ss"):
        return w[:-1]
    return w


class Grounder:
    """Matches plan targets against a task's parts and objects (see module doc)."""

    def __init__(self, task: TaskSpec) -> None:
        self.candidates: list[tuple[str, str, str, list[str]]] = []  # kind, name, phrase, tokens
        self.part_kinds = {name: p.kind for name, p in task.parts.items()}
        for name, p in task.parts.items():
            for w in (*p.words, name.replace("_", " ")):
                self.candidates.append(("part", name, w, _tokens(w)))
        for name, o in task.objects.items():
            for w in (*o.words, name.replace("_", " ")):
                self.candidates.append(("object", name, w, _tokens(w)))
        self.appliance_words = {name: [_tokens(w) for w in (*a.words, name.replace("_", " "))] for name, a in task.appliances.items()}

    def scores(self, target: str) -> list[Grounding]:
        """Every candidate that matches ``target``, best first (one entry per part/object)."""
        t = _tokens(target)
        if not t:
            return []
        best: dict[tuple[str, str], Grounding] = {}
        for kind, name, phrase, toks in self.candidates:
            if not toks or not set(t) <= set(toks):
                continue
            score = len(set(t) & set(toks)) / len(set(toks)) + (0.5 if toks[-1] == t[-1] else 0.0)
            key = (kind, name)
            if key not in best or score > best[key].score:
                best[key] = Grounding(target, kind, name, score, phrase)
        return sorted(best.values(), key=lambda g: -g.score)

    def ground(self, target: str) -> Grounding:
        """The part or object ``target`` names.

        Raises:
            ExecutionError: nothing matches (the message lists what the scene has), or two
                candidates match equally well (the message names both).
        """
        found = self.scores(target)
        if not found or found[0].score < MIN_SCORE:
            have = sorted({f"{k} {n}" for k, n, _, _ in self.candidates})
            raise ExecutionError(f"{target!r} matches no part or object of the task; it has: {', '.join(have)}")
        if len(found) > 1 and found[1].score >= found[0].score - 1e-9:
            tied = [f"{g.kind} {g.name} ({g.phrase!r})" for g in found if g.score >= found[0].score - 1e-9]
            raise ExecutionError(f"{target!r} is ambiguous: it matches {' and '.join(tied)} equally well")
        return found[0]

    def kind_of(self, target: str) -> str | None:
        """The kind of what ``target`` names (a part's kind, ``"object"`` for a loose object), or
        None when it names nothing unambiguously: the planner's hint for verbs it does not know
        (``manualbot.plan.plan(..., kind_of=)``)."""
        try:
            g = self.ground(target)
        except ExecutionError:
            return None
        return self.part_kinds[g.name] if g.kind == "part" else "object"

    def is_appliance(self, target: str) -> bool:
        """Whether ``target`` names a whole appliance ("the pot"), as constraints do."""
        t = set(_tokens(target))
        return bool(t) and any(t <= set(w) for ws in self.appliance_words.values() for w in ws)


__all__ = ["Grounder", "Grounding", "MIN_SCORE", "tokens"]

"""Data model of a read manual: :class:`Step`, :class:`Sentence`, :class:`TaskPlan`."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from manualbot.errors import FileFormatError
from manualbot.instructions.labels import DEFAULT_MODEL


@dataclass(frozen=True)
class Step:
    """One (action, object) pair of a manual, in text order.

    ``span`` is the (start, end) character range in the source text covering the verb, its
    particle and the object words. ``destination`` is the first spatial prepositional object
    of the verb (``place the cup under the spout`` -> ``['spout']``), empty when there is none.
    """

    action: str
    object: list[str]
    negated: bool
    sentence_index: int
    span: tuple[int, int]
    destination: list[str] = field(default_factory=list)

    @property
    def object_text(self) -> str:
        """The object words joined by spaces (``'Start button'``); empty when intransitive."""
        return " ".join(self.object)


@dataclass(frozen=True)
class Sentence:
    """One sentence of the manual with its provenance.

    ``marker`` is the stripped list mark or step number (``'2.'``, ``'Step 3:'``, ``'-'``), empty
    when the sentence is not the first of a list item; ``heading`` is the nearest Markdown heading
    above it.
    """

    index: int
    text: str
    span: tuple[int, int]
    marker: str = ""
    heading: str = ""


@dataclass
class TaskPlan:
    """Ordered steps extracted from a manual, with the sentences they came from."""

    steps: list[Step]
    sentences: list[Sentence]
    model: str = DEFAULT_MODEL

    @property
    def actions(self) -> list[Step]:
        """The steps that are not negated (what the robot must do)."""
        return [s for s in self.steps if not s.negated]

    @property
    def constraints(self) -> list[Step]:
        """The negated steps (what the robot must not do)."""
        return [s for s in self.steps if s.negated]

    def pairs(self) -> list[tuple[str, list[str], bool]]:
        """``(action, object, negated)`` triples in order."""
        return [(s.action, list(s.object), s.negated) for s in self.steps]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": "manualbot.taskplan",
            "version": 1,
            "model": self.model,
            "sentences": [asdict(s) for s in self.sentences],
            "steps": [asdict(s) for s in self.steps],
        }

    def to_json(self, indent: int | None = 2) -> str:
        """The plan as JSON (``TaskPlan.from_json`` reads it back)."""
        return json.dumps(self.to_dict(), indent=indent, ensure_ascii=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TaskPlan:
        if not isinstance(data, dict) or data.get("format") != "manualbot.taskplan":
            raise FileFormatError("not a manualbot task plan (missing format 'manualbot.taskplan')")
        if data.get("version") != 1:
            raise FileFormatError(f"unsupported task plan version {data.get('version')!r}")
        try:
            sentences = [
                Sentence(
                    index=int(s["index"]),
                    text=str(s["text"]),
                    span=(int(s["span"][0]), int(s["span"][1])),
                    marker=str(s.get("marker", "")),
                    heading=str(s.get("heading", "")),
                )
                for s in data["sentences"]
            ]
            steps = [
                Step(
                    action=str(s["action"]),
                    object=[str(w) for w in s["object"]],
                    negated=bool(s["negated"]),
                    sentence_index=int(s["sentence_index"]),
                    span=(int(s["span"][0]), int(s["span"][1])),
                    destination=[str(w) for w in s.get("destination", [])],
                )
                for s in data["steps"]
            ]
        except (KeyError, TypeError, ValueError, IndexError) as err:
            raise FileFormatError(f"malformed task plan: {err!r}") from err
        return cls(steps=steps, sentences=sentences, model=str(data.get("model", DEFAULT_MODEL)))

    @classmethod
    def from_json(cls, text: str) -> TaskPlan:
        """Read a plan written by :meth:`to_json`."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise FileFormatError(f"task plan is not valid JSON: {err}") from err
        return cls.from_dict(data)

    def table(self) -> str:
        """The thesis's layout (Tables 2.1-2.3): sentence, then its action and object rows."""
        rows: list[tuple[str, str, str, str]] = []
        by_sentence: dict[int, list[Step]] = {}
        for st in self.steps:
            by_sentence.setdefault(st.sentence_index, []).append(st)
        for sent in self.sentences:
            steps = by_sentence.get(sent.index, [])
            label = f"{sent.index + 1}" + (f" ({sent.marker})" if sent.marker else "")
            if not steps:
                rows.append((label, sent.text, "-", "-"))
                continue
            for k, st in enumerate(steps):
                action = ("NOT " if st.negated else "") + st.action
                rows.append((label if k == 0 else "", sent.text if k == 0 else "", action,
                             st.object_text or "-"))
        head = ("No.", "Sentence", "Action", "Object")
        widths = [max(len(head[c]), *(len(r[c]) for r in rows)) if rows else len(head[c])
                  for c in range(4)]
        widths[1] = min(widths[1], 60)

        def fmt(r: Sequence[str]) -> str:
            sent = r[1] if len(r[1]) <= widths[1] else r[1][: widths[1] - 3] + "..."
            cells = (r[0], sent, r[2], r[3])
            return " | ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()

        sep = "-+-".join("-" * w for w in widths)
        return "\n".join([fmt(head), sep, *(fmt(r) for r in rows)])


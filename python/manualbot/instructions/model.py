"""Data model of a read manual: :class:`Step`, :class:`Sentence`, :class:`TaskPlan`."""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from manualbot.errors import FileFormatError
from manualbot.instructions.labels import DEFAULT_MODEL


CONDITION_KINDS: tuple[str, ...] = ("if", "unless", "when", "whenever", "while", "until", "after",
                                    "before", "once", "as soon as")
"""Subordinators whose clause governs a step (``if the light is off, press ...``)."""


@dataclass(frozen=True)
class Condition:
    """A clause that governs a step: ``kind`` is its subordinator (one of :data:`CONDITION_KINDS`),
    ``text`` the clause without it (``'the water boils'``), ``span`` its source range.

    ``if``/``unless``/``when``/``whenever``/``while``/``once`` gate the step; ``until`` ends it
    (hold / wait until ...); ``after``/``before`` order it against an event.
    """

    kind: str
    text: str
    span: tuple[int, int]


@dataclass(frozen=True)
class Event:
    """A declarative sentence that says what the appliance does (``the kettle switches off``):
    something the executor can wait for. ``after_step`` is the index of the last step before it
    (-1 when it comes first)."""

    text: str
    subject: list[str]
    predicate: str
    sentence_index: int
    span: tuple[int, int]
    after_step: int = -1
    conditions: list[Condition] = field(default_factory=list)


@dataclass(frozen=True)
class Step:
    """One (action, object) pair of a manual, in text order.

    ``span`` is the (start, end) character range in the source text covering the verb, its
    particle and the object words. ``destination`` is the first spatial prepositional object
    of the verb (``place the cup under the spout`` -> ``['spout']``), empty when there is none;
    ``instrument`` the object of its first ``with`` phrase, its adjectives left out (``fill the
    tank with filtered or bottled water`` -> ``['water']``), empty when there is none.
    """

    action: str
    object: list[str]
    negated: bool
    sentence_index: int
    span: tuple[int, int]
    destination: list[str] = field(default_factory=list)
    conditions: list[Condition] = field(default_factory=list)
    instrument: list[str] = field(default_factory=list)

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
    events: list[Event] = field(default_factory=list)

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
            "events": [asdict(e) for e in self.events],
        }

    def to_json(self, indent: int | None = 2) -> str:
        """The plan as JSON (``TaskPlan.from_json`` reads it back)."""
        return json.dumps(self.to_dict(), indent=indent, ensure_ascii=False)

    @classmethod
    def from_dict(cls, data: Any) -> TaskPlan:
        """Read a plan from :meth:`to_dict`'s layout; every field is type-checked
        (:class:`FileFormatError` naming the field otherwise)."""
        if not isinstance(data, dict) or data.get("format") != "manualbot.taskplan":
            raise FileFormatError("not a manualbot task plan (missing format 'manualbot.taskplan')")
        if data.get("version") != 1:
            raise FileFormatError(f"unsupported task plan version {data.get('version')!r}")
        sentences = [
            Sentence(index=_int(s, "index", f"sentences[{n}]"), text=_str(s, "text", f"sentences[{n}]"),
                     span=_span(s, f"sentences[{n}]"), marker=_str(s, "marker", f"sentences[{n}]", ""),
                     heading=_str(s, "heading", f"sentences[{n}]", ""))
            for n, s in enumerate(_list(data, "sentences", "task plan"))
        ]
        steps = [_step(s, f"steps[{n}]") for n, s in enumerate(_list(data, "steps", "task plan"))]
        events = events_from_list(_list(data, "events", "task plan", []), "events")
        return cls(steps=steps, sentences=sentences, model=_str(data, "model", "task plan", DEFAULT_MODEL),
                   events=events)

    @classmethod
    def from_json(cls, text: str) -> TaskPlan:
        """Read a plan written by :meth:`to_json`."""
        return cls.from_dict(load_plan_json(text, "task plan"))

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
                obj = (st.object_text or "-") + "".join(f" [{c.kind} {c.text}]" for c in st.conditions)
                rows.append((label if k == 0 else "", sent.text if k == 0 else "", action, obj))
        head = ("No.", "Sentence", "Action", "Object")
        widths = [max(len(head[c]), *(len(r[c]) for r in rows)) if rows else len(head[c])
                  for c in range(4)]
        widths[1] = min(widths[1], 60)

        def fmt(r: Sequence[str]) -> str:
            sent = r[1] if len(r[1]) <= widths[1] else r[1][: widths[1] - 3] + "..."
            cells = (r[0], sent, r[2], r[3])
            return " | ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()

        sep = "-+-".join("-" * w for w in widths)
        events = [f"event after step {e.after_step + 1}: {' '.join(e.subject)} {e.predicate}"
                  + "".join(f" [{c.kind} {c.text}]" for c in e.conditions) for e in self.events]
        return "\n".join([fmt(head), sep, *(fmt(r) for r in rows), *events])



MAX_PLAN_JSON_CHARS = 64_000_000
"""Largest plan JSON :meth:`TaskPlan.from_json` / ``SkillPlan.from_json`` read (characters)."""

MAX_PLAN_JSON_DEPTH = 64
"""Deepest nesting of brackets a plan JSON may have (plans nest four levels)."""


def load_plan_json(text: Any, what: str) -> Any:
    """``json.loads`` for plan files: type, size and nesting checked first, every failure a
    :class:`FileFormatError` naming ``what``."""
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as err:
            raise FileFormatError(f"{what} is not UTF-8 text: {err}") from err
    if not isinstance(text, str):
        raise FileFormatError(f"{what} JSON must be str or bytes, got {type(text).__name__}")
    if len(text) > MAX_PLAN_JSON_CHARS:
        raise FileFormatError(f"{what} JSON has {len(text):,} characters, more than {MAX_PLAN_JSON_CHARS:,}")
    depth = deepest = 0
    for m in _BRACKETS.finditer(text):
        ch = m.group()
        if ch[0] == '"':
            continue  # a string: its brackets do not nest
        depth += 1 if ch in "[{" else -1
        deepest = max(deepest, depth)
        if deepest > MAX_PLAN_JSON_DEPTH:
            raise FileFormatError(f"{what} JSON nests deeper than {MAX_PLAN_JSON_DEPTH} levels")
    try:
        return json.loads(text)
    except (json.JSONDecodeError, RecursionError) as err:
        raise FileFormatError(f"{what} is not valid JSON: {err}") from err


_BRACKETS = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]')


# -- strict readers for from_dict (a string is not a list of words, a float is not an index) --

_MISSING = object()


def _field(d: Any, key: str, where: str, default: Any) -> Any:
    if not isinstance(d, dict):
        raise FileFormatError(f"task plan {where}: expected an object, got {type(d).__name__}")
    if key in d:
        return d[key]
    if default is _MISSING:
        raise FileFormatError(f"task plan {where}: missing field {key!r}")
    return default


def _str(d: Any, key: str, where: str, default: Any = _MISSING) -> str:
    v = _field(d, key, where, default)
    if not isinstance(v, str):
        raise FileFormatError(f"task plan {where}.{key}: expected a string, got {type(v).__name__}")
    return v


def _int(d: Any, key: str, where: str, default: Any = _MISSING) -> int:
    v = _field(d, key, where, default)
    if not isinstance(v, int) or isinstance(v, bool) or not -(2**62) < v < 2**62:
        raise FileFormatError(f"task plan {where}.{key}: expected an integer, got {v!r:.40}")
    return v


def _bool(d: Any, key: str, where: str) -> bool:
    v = _field(d, key, where, _MISSING)
    if not isinstance(v, bool):
        raise FileFormatError(f"task plan {where}.{key}: expected true/false, got {v!r:.40}")
    return v


def _list(d: Any, key: str, where: str, default: Any = _MISSING) -> list[Any]:
    v = _field(d, key, where, default)
    if not isinstance(v, list):
        raise FileFormatError(f"task plan {where}.{key}: expected a list, got {type(v).__name__}")
    return v


def _words(d: Any, key: str, where: str, default: Any = _MISSING) -> list[str]:
    v = _list(d, key, where, default)
    if not all(isinstance(w, str) for w in v):
        raise FileFormatError(f"task plan {where}.{key}: expected a list of strings")
    return list(v)


def _span(d: Any, where: str) -> tuple[int, int]:
    v = _list(d, "span", where)
    if len(v) != 2 or not all(isinstance(x, int) and not isinstance(x, bool) for x in v) or v[0] > v[1]:
        raise FileFormatError(f"task plan {where}.span: expected [start, end] integers, got {v!r:.60}")
    return (v[0], v[1])


def _conditions(d: Any, where: str) -> list[Condition]:
    return [
        Condition(kind=_str(c, "kind", f"{where}.conditions[{n}]"), text=_str(c, "text", f"{where}.conditions[{n}]"),
                  span=_span(c, f"{where}.conditions[{n}]"))
        for n, c in enumerate(_list(d, "conditions", where, []))
    ]


def _step(s: Any, where: str) -> Step:
    conditions = _conditions(s, where)
    return Step(action=_str(s, "action", where), object=_words(s, "object", where),
                negated=_bool(s, "negated", where), sentence_index=_int(s, "sentence_index", where),
                span=_span(s, where), destination=_words(s, "destination", where, []), conditions=conditions,
                instrument=_words(s, "instrument", where, []))


def conditions_from_list(data: Any, where: str = "conditions") -> list[Condition]:
    """Conditions from a list of ``asdict(condition)`` (strictly type-checked)."""
    return _conditions({"conditions": data}, where)


def events_from_list(data: Any, where: str = "events") -> list[Event]:
    """Events from a list of ``asdict(event)`` (strictly type-checked)."""
    return [
        Event(text=_str(e, "text", f"{where}[{n}]"), subject=_words(e, "subject", f"{where}[{n}]"),
              predicate=_str(e, "predicate", f"{where}[{n}]"),
              sentence_index=_int(e, "sentence_index", f"{where}[{n}]"), span=_span(e, f"{where}[{n}]"),
              after_step=_int(e, "after_step", f"{where}[{n}]", -1), conditions=_conditions(e, f"{where}[{n}]"))
        for n, e in enumerate(_list({"events": data}, "events", where))
    ]


def step_from_dict(data: Any, where: str = "step") -> Step:
    """One :class:`Step` from ``asdict(step)`` (strictly type-checked, :class:`FileFormatError`)."""
    return _step(data, where)

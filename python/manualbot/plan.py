"""TaskPlan -> SkillPlan: each manual action mapped to the robot's primitive skills.

The thesis's robot has six primitive skills; a manual step becomes a short sequence of them
with the step's object as target. A verb lexicon (press, push, place, put, pick up, lift, lower,
open, close, fill, pour, insert, remove, plug in, turn on/off, turn, rotate, select, hold, wait ...)
gives each verb a *family*, and the planner expands the family into skills while tracking what
the (single) hand holds:

* ``place``-like verbs need the object in hand. Manuals leave the pick-up out ("place the cup
  under the spout" with no "pick up the cup"), so the planner inserts it (``inserted=True``);
* skills that need a free hand (pressing, turning, opening, picking up something else) first put
  down what the hand holds, again as inserted skills;
* negated steps ("do not remove the foil lid") are kept as constraints, never as actions;
* ``fill the tank with bottled water`` pours from what the ``with`` phrase names when the
  scene has it as a loose object (``kind_of``), picked up first;
* waiting verbs ("wait", "let stand") need no motion and are listed in ``SkillPlan.waits``;
* a verb outside the lexicon is mapped through its inflection (``'placed'``), a synonym
  (``'actuate'``, ``'grip'``), its particle (``'flick on'``) or the kind of part its object names
  (a key or button is pressed, a dial rotated, a door, lid or lever manipulated, a loose object
  picked), each with a lower ``Skill.confidence``; ``plan(..., kind_of=...)`` supplies the kinds
  of the scene's parts, and also settles ambiguous verbs (``set the dial`` rotates);
* pronouns resolve to the last object; for a device verb (``unplug``, ``switch on``) to the last
  thing, never a substance; ``unplug`` acts on the appliance's plug (``pour the water ...
  unplug it`` does not grasp water);
* a step's conditions (``if``/``when``/``until`` ...) ride on each of its skills
  (``Skill.conditions``), and the manual's expected events are in ``SkillPlan.events``;
* verbs that cannot be mapped are reported in ``SkillPlan.unmapped`` with the reason, never
  dropped silently and never guessed into a wrong skill.

Example::

    >>> from manualbot.instructions import Extractor
    >>> from manualbot.plan import plan
    >>> sp = plan(Extractor().extract("Place a cup under the spout. Press the 'Push' key."))
    >>> [(s.name, s.target, s.inserted) for s in sp.skills][:3]
    [('MovingToPos', 'cup', True), ('GraspingObject', 'cup', True), ('FollowingTrajectory', 'cup', False)]
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from manualbot.errors import FileFormatError, InvalidInput
from manualbot.instructions import Step, TaskPlan
from manualbot.instructions.model import (
    Condition,
    Event,
    conditions_from_list,
    events_from_list,
    load_plan_json,
    step_from_dict,
)

FOLLOWING_TRAJECTORY = "FollowingTrajectory"
GRASPING_OBJECT = "GraspingObject"
RELEASING_OBJECT = "ReleasingObject"
PRESSING_BUTTON = "PressingButton"
MOVING_TO_POS = "MovingToPos"
ROTATING_OBJECT = "RotatingObject"

SKILLS: tuple[str, ...] = (
    FOLLOWING_TRAJECTORY,
    GRASPING_OBJECT,
    RELEASING_OBJECT,
    PRESSING_BUTTON,
    MOVING_TO_POS,
    ROTATING_OBJECT,
)
"""The thesis's primitive skills."""

INSERTING_OBJECT = "InsertingObject"
POURING_OBJECT = "PouringObject"
LIFTING_PART = "LiftingPart"
PRESSING_AND_HOLDING = "PressingAndHolding"

SUITE_SKILLS: tuple[str, ...] = (INSERTING_OBJECT, POURING_OBJECT, LIFTING_PART, PRESSING_AND_HOLDING)
"""Skills beyond the thesis's six, planned only when ``kind_of`` says what the target is: a held
object put into a ``slot`` is inserted; poured into a ``container`` part it is poured; a ``lid``
lifted, raised or lowered is lifted (or lowered) about its hinge; a pressed ``lever`` is pressed
down and held (it may latch)."""

# Verb (with particle) -> family. Families are expanded by ``_Planner``.
VERB_FAMILIES: dict[str, str] = {
    # pressing a control
    **dict.fromkeys(["press", "push", "depress", "touch", "tap", "hit", "click", "press down",
                     "push down", "push in", "press in", "enter", "start", "stop", "program",
                     "turn on", "turn off", "switch on", "switch off", "switch", "reset",
                     "select", "choose", "set", "cancel", "activate", "lock", "unlock"], "press"),
    # turning a knob / twisting a part
    **dict.fromkeys(["turn", "rotate", "twist", "screw", "unscrew", "tighten", "loosen", "dial",
                     "turn over", "flip", "spin"], "rotate"),
    # picking an object up and keeping it in hand
    **dict.fromkeys(["pick up", "pick", "take", "take out", "take off", "grasp", "grab", "hold",
                     "remove", "pull out", "lift out", "carry", "lift off", "slide out",
                     "detach", "unclip", "unhook", "unload", "discard"], "pick"),
    # putting the object in hand somewhere
    **dict.fromkeys(["place", "put", "put down", "set down", "insert", "slide", "slide in",
                     "load", "put back", "return", "position", "stand", "attach", "fit", "refit",
                     "reinsert", "reattach", "replace", "hang", "plug", "plug in", "connect",
                     "install", "mount", "secure", "stack", "store", "move"], "place"),
    # moving an articulated part (lid, door, lever) and letting go
    **dict.fromkeys(["open", "close", "shut", "lower", "raise", "lift", "pull", "pull down",
                     "push up", "fold", "unfold", "unplug", "disconnect", "lock down",
                     "latch", "unlatch", "cover", "uncover"], "manipulate"),
    # pouring from the vessel in hand
    **dict.fromkeys(["pour", "pour out", "fill", "refill", "add", "empty", "drain", "dispense",
                     "top up", "sprinkle"], "pour"),
    # a motion over a surface
    **dict.fromkeys(["wipe", "clean", "stir", "wash", "rinse", "scrape", "scrape off",
                     "scrape down", "brush", "dry", "mix", "shake", "tamp", "spread", "dust",
                     "descale", "wind up", "wrap"], "trajectory"),
    # letting go of what the hand holds (or of a held-down control)
    **dict.fromkeys(["release", "let go", "drop"], "release"),
    # no motion
    **dict.fromkeys(["wait", "let", "allow", "leave", "keep", "let stand", "rest", "stand by",
                     "soak", "preheat", "cool"], "wait"),
}

_ARTICULATED = frozenset({
    "lid", "door", "cover", "handle", "lever", "facing", "drawer", "flap", "hatch", "latch",
    "knob", "dial", "switch", "top", "hood", "tray", "valve", "arm", "cap", "shutter", "gate",
})
_CONTROLS = frozenset({"button", "key", "switch", "pad", "touchpad", "control", "trigger",
                       "lever", "pedal", "BREW", "START", "STOP"})
_FIXED_CONTAINERS = frozenset({"tank", "reservoir", "container", "compartment", "dispenser", "drum",
                               "chamber", "basket", "well", "bowl", "pot", "machine"})
_ROTARY = frozenset({"dial", "knob", "selector", "control", "wheel", "thermostat", "ring"})
_OUTLETS = frozenset({"outlet", "socket", "mains", "wall", "receptacle", "power"})
_PRONOUNS = frozenset({"it", "them", "this", "these", "that", "those", "one"})
_IRREGULAR = {"kept": "keep", "held": "hold", "put": "put", "set": "set", "taken": "take",
              "left": "leave", "shut": "shut", "spun": "spin", "stood": "stand", "wound": "wind",
              "hung": "hang", "brought": "bring", "dried": "dry", "emptied": "empty",
              "tightened": "tighten", "stored": "store"}


PART_KINDS: tuple[str, ...] = ("key", "button", "dial", "door", "lid", "lever", "spout", "container",
                               "area", "slot", "object")
"""Kinds a ``kind_of`` callback may return for a target phrase (None: unknown)."""

KindOf = Callable[[str], "str | None"]

# Verbs outside the lexicon that mean one of its verbs.
SYNONYMS: dict[str, str] = {
    **dict.fromkeys(["actuate", "engage", "trigger", "toggle", "flick", "poke", "jab", "punch",
                     "operate"], "press"),
    **dict.fromkeys(["twirl", "crank", "wind", "swivel", "revolve", "adjust", "regulate"], "turn"),
    **dict.fromkeys(["grip", "seize", "clutch", "collect", "withdraw", "extract", "retrieve",
                     "take away", "pull off", "unmount", "dismount", "uncap"], "pick up"),
    **dict.fromkeys(["deposit", "lay", "rest", "sit", "seat", "locate", "reposition", "park",
                     "dock", "fix", "clip", "snap", "slot", "feed", "thread", "cap", "screw on",
                     "put in", "put on", "lay down"], "place"),
    **dict.fromkeys(["decant", "tip", "ladle", "spoon", "transfer"], "pour"),
    **dict.fromkeys(["scrub", "polish", "sponge", "mop", "buff", "swab", "whisk", "beat", "knead",
                     "brush off", "wipe down", "wipe out", "wipe up", "mop up", "rub", "scour"],
                    "wipe"),
    **dict.fromkeys(["slam", "swing", "prop", "tilt", "pivot"], "open"),
}
# A particle of an unknown verb says where the motion goes.
_PARTICLE_FAMILIES = {"on": "press", "off": "press", "in": "place", "into": "place", "down": "place",
                      "out": "pick", "up": "pick", "away": "pick"}
# What a part of each kind affords when the verb alone does not say.
_KIND_FAMILIES = {"key": "press", "button": "press", "dial": "rotate", "door": "manipulate",
                  "lid": "manipulate", "lever": "manipulate", "object": "pick"}
# Verbs whose skill depends on what they act on ('set the dial' rotates, 'set the timer' presses).
_AMBIGUOUS = frozenset({"set", "turn", "adjust", "select", "choose", "move", "operate", "use",
                        "push", "pull", "slide", "lift", "raise", "lower", "switch", "flip",
                        "open", "close", "shut"})
# Mass nouns: a pronoun after a device verb never stands for them ('unplug it').
_SUBSTANCES = frozenset({
    "water", "milk", "coffee", "tea", "juice", "oil", "fat", "rice", "flour", "sugar", "salt",
    "detergent", "softener", "soap", "vinegar", "solution", "mixture", "batter", "dough", "liquid",
    "liquids", "food", "ice", "steam", "air", "powder", "grounds", "beans", "butter", "syrup",
    "limescale", "scale", "dust", "fluff", "lint", "crumbs", "residue", "residues", "contents",
})
# Verbs that pull the appliance's plug.
_PLUG_OFF = frozenset({"unplug", "disconnect"})


def verb_family(action: str) -> str | None:
    """The lexicon family of ``action`` (``'press'``, ``'place'`` ...), or None if unknown.

    Participles of instructing passives (``'placed'``, ``'cleaned'``) map like their verb.
    """
    a = action.lower().strip()
    if a in VERB_FAMILIES:
        return VERB_FAMILIES[a]
    head, _, rest = a.partition(" ")
    for base in _base_forms(head):
        cand = f"{base} {rest}".strip()
        if cand in VERB_FAMILIES:
            return VERB_FAMILIES[cand]
        if base in VERB_FAMILIES:
            return VERB_FAMILIES[base]
    return None


def _base_forms(word: str) -> list[str]:
    out = [word]
    if word in _IRREGULAR:
        out.append(_IRREGULAR[word])
    if word.endswith("ed"):
        out += [word[:-1], word[:-2]]
        if len(word) > 4 and word[-3] == word[-4]:
            out.append(word[:-3])  # stopped -> stop
        if word.endswith("ied"):
            out.append(word[:-3] + "y")
    return out


@dataclass(frozen=True)
class Skill:
    """One primitive skill call.

    ``target`` is the object the skill acts on (the manual's object words joined), ``destination``
    where a carried object goes, ``step_index`` the :class:`~manualbot.instructions.Step` it
    realises (for inserted skills, the step that needed it), ``inserted`` whether the planner
    added it because the manual left it out, ``reason`` why. ``conditions`` are the step's
    (``if the light is off``, ``until it clicks``); ``confidence`` is 1.0 for a lexicon verb and
    lower for a verb mapped through its base form (0.9), a synonym (0.8), a particle (0.6) or the
    kind of its object (0.5; 0.9 when the kind settles an ambiguous lexicon verb).
    """

    name: str
    target: str
    step_index: int
    action: str
    inserted: bool = False
    destination: str = ""
    reason: str = ""
    conditions: list[Condition] = field(default_factory=list)
    confidence: float = 1.0


@dataclass(frozen=True)
class Unmapped:
    """A manual step the planner has no skills for."""

    step_index: int
    action: str
    object: list[str]
    reason: str


@dataclass
class SkillPlan:
    """Primitive skills for a task plan, in execution order."""

    skills: list[Skill]
    unmapped: list[Unmapped] = field(default_factory=list)
    constraints: list[Step] = field(default_factory=list)
    waits: list[Step] = field(default_factory=list)
    holding: str = ""
    events: list[Event] = field(default_factory=list)

    @property
    def inserted(self) -> list[Skill]:
        """The skills the planner added (missing pick-ups and put-downs)."""
        return [s for s in self.skills if s.inserted]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": "manualbot.skillplan",
            "version": 1,
            "skills": [asdict(s) for s in self.skills],
            "unmapped": [asdict(u) for u in self.unmapped],
            "constraints": [asdict(c) for c in self.constraints],
            "waits": [asdict(w) for w in self.waits],
            "holding": self.holding,
            "events": [asdict(e) for e in self.events],
        }

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent, ensure_ascii=False)

    @classmethod
    def from_json(cls, text: str) -> SkillPlan:
        data = load_plan_json(text, "skill plan")
        if not isinstance(data, dict) or data.get("format") != "manualbot.skillplan":
            raise FileFormatError("not a manualbot skill plan (missing format 'manualbot.skillplan')")
        if data.get("version") != 1:
            raise FileFormatError(f"unsupported skill plan version {data.get('version')!r}")
        try:
            skills = [_skill_from_dict(s) for s in data["skills"]]
            unmapped = [Unmapped(step_index=int(u["step_index"]), action=str(u["action"]),
                                 object=[str(w) for w in u["object"]], reason=str(u["reason"]))
                        for u in data.get("unmapped", [])]
            constraints = [step_from_dict(c, f"constraints[{n}]") for n, c in enumerate(data.get("constraints", []))]
            waits = [step_from_dict(w, f"waits[{n}]") for n, w in enumerate(data.get("waits", []))]
            events = events_from_list(data.get("events", []), "skill plan events")
        except FileFormatError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise FileFormatError(f"malformed skill plan: {err!r}") from err
        holding = data.get("holding", "")
        if not isinstance(holding, str):
            raise FileFormatError(f"skill plan holding: expected a string, got {type(holding).__name__}")
        return cls(skills, unmapped, constraints, waits, holding, events)

    def table(self) -> str:
        """Skills as a text table (``*`` marks inserted skills)."""
        rows = [("#", "Skill", "Target", "Destination", "Step")]
        for k, s in enumerate(self.skills, 1):
            mark = "*" if s.inserted else ""
            rows.append((f"{k}{mark}", s.name, s.target or "-", s.destination or "-",
                         f"{s.step_index + 1}: {s.action}" + (f" ({s.reason})" if s.reason else "")
                         + "".join(f" [{c.kind} {c.text}]" for c in s.conditions)
                         + (f" (confidence {s.confidence:.1f})" if s.confidence < 1.0 else "")))
        widths = [max(len(r[c]) for r in rows) for c in range(5)]
        lines = [" | ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
        lines.insert(1, "-+-".join("-" * w for w in widths))
        for c in self.constraints:
            lines.append(f"constraint: do NOT {c.action} {c.object_text}".rstrip())
        for w in self.waits:
            lines.append(f"wait: {w.action} {w.object_text}".rstrip())
        for u in self.unmapped:
            lines.append(f"unmapped: step {u.step_index + 1} '{u.action} {' '.join(u.object)}'".rstrip()
                         + f" - {u.reason}")
        for e in self.events:
            lines.append(f"event: {' '.join(e.subject)} {e.predicate}"
                         + "".join(f" [{c.kind} {c.text}]" for c in e.conditions))
        return "\n".join(lines)


def _skill_from_dict(d: Any) -> Skill:
    if not isinstance(d, dict):
        raise FileFormatError(f"skill plan skill: expected an object, got {type(d).__name__}")
    for key in ("name", "target", "action", "destination", "reason"):
        if key in d and not isinstance(d[key], str):
            raise FileFormatError(f"skill plan skill.{key}: expected a string, got {type(d[key]).__name__}")
    if d.get("name") not in SKILLS + SUITE_SKILLS:
        raise FileFormatError(f"unknown skill {d.get('name')!r}")
    index = d["step_index"]
    confidence = d.get("confidence", 1.0)
    if not isinstance(index, int) or isinstance(index, bool):
        raise FileFormatError(f"skill plan skill.step_index: expected an integer, got {index!r:.40}")
    if not isinstance(confidence, (int, float)) or isinstance(confidence, bool) or not 0.0 <= confidence <= 1.0:
        raise FileFormatError(f"skill plan skill.confidence: expected a number in [0, 1], got {confidence!r:.40}")
    return Skill(name=d["name"], target=d["target"], step_index=index, action=d["action"],
                 inserted=bool(d.get("inserted", False)), destination=d.get("destination", ""),
                 reason=d.get("reason", ""), conditions=conditions_from_list(d.get("conditions", []), "skill"),
                 confidence=float(confidence))


@dataclass(frozen=True)
class VerbMapping:
    """How a step's verb maps: a skill family, the confidence, and why (empty for a lexicon verb)."""

    family: str
    confidence: float
    why: str = ""


def map_verb(action: str, kind: str | None, *, has_destination: bool = False) -> VerbMapping | str:
    """The family for ``action`` acting on a part of ``kind`` (one of :data:`PART_KINDS` or
    None), or the reason there is none. See the module doc for the order of the rules."""
    family = verb_family(action)
    head, _, particle = action.partition(" ")
    if family is not None:
        exact = action in VERB_FAMILIES
        if kind in _KIND_FAMILIES and kind != "object" and head in _AMBIGUOUS and \
                _KIND_FAMILIES[kind] != family and family in ("press", "rotate", "pick", "place", "manipulate"):
            return VerbMapping(_KIND_FAMILIES[kind], 0.9, f"'{action}' on a {kind}")
        return VerbMapping(family, 1.0 if exact else 0.9, "" if exact else f"'{action}' read as its base form")
    for cand in (action, head):
        if cand in SYNONYMS:
            fam = verb_family(SYNONYMS[cand])
            if fam is not None:
                if (kind in ("key", "button") and fam in ("pick", "place")) or \
                        (kind in ("dial", "door", "lid", "lever") and fam in ("pick", "place", "press")):
                    fam = _KIND_FAMILIES[kind]  # 'engage the lever' moves the lever, it is not carried
                return VerbMapping(fam, 0.8, f"'{cand}' is a synonym of '{SYNONYMS[cand]}'")
    if particle in _PARTICLE_FAMILIES:
        fam = _PARTICLE_FAMILIES[particle]
        if kind in _KIND_FAMILIES and kind != "object":
            fam = _KIND_FAMILIES[kind]
        return VerbMapping(fam, 0.6, f"unknown verb '{head}' read through its particle '{particle}'")
    if kind in _KIND_FAMILIES:
        fam = _KIND_FAMILIES[kind]
        if kind == "object" and has_destination:
            fam = "place"
        return VerbMapping(fam, 0.5, f"unknown verb '{action}' read through its object, a {kind}")
    if kind is not None:
        article = "an" if kind[0] in "aeiou" else "a"
        return f"no skill for the verb '{action}' on {article} {kind}"
    return f"no skill for the verb '{action}'"


def _lexical_kind(target: str) -> str | None:
    """The kind a target's head noun names, from the planner's own word lists."""
    head = target.split()[-1].lower() if target else ""
    if head in ("key", "keys", "pad", "touchpad", "sensor"):
        return "key"
    if head in ("button", "buttons", "switch", "trigger", "pedal") or (target.isupper() and len(target) > 1):
        return "button"
    if head in _ROTARY:
        return "dial"
    if head in ("door", "drawer", "flap", "hatch", "shutter", "gate"):
        return "door"
    if head in ("lid", "cover", "cap", "hood"):
        return "lid"
    if head in ("lever", "handle", "latch"):
        return "lever"
    if head in ("spout", "outlet", "nozzle", "tap"):
        return "spout"
    if head in _FIXED_CONTAINERS:
        return "container"
    return None


class _Planner:
    def __init__(self, kind_of: KindOf | None = None) -> None:
        self.kind_of = kind_of
        self.skills: list[Skill] = []
        self.unmapped: list[Unmapped] = []
        self.constraints: list[Step] = []
        self.waits: list[Step] = []
        self.holding = ""
        self.last_object = ""
        self.last_thing = ""
        self.conditions: list[Condition] = []
        self.confidence = 1.0

    # -- helpers -----------------------------------------------------------------------------

    def emit(self, name: str, target: str, k: int, action: str, *, inserted: bool = False,
             destination: str = "", reason: str = "") -> None:
        self.skills.append(Skill(name, target, k, action, inserted, destination, reason,
                                 list(self.conditions), self.confidence))

    def kind(self, target: str) -> str | None:
        """The kind of part ``target`` names: the caller's ``kind_of``, else the word lists."""
        if not target:
            return None
        if self.kind_of is not None:
            k = self.kind_of(target)
            if k is not None and k not in PART_KINDS:
                raise InvalidInput(f"kind_of({target!r}) returned {k!r}, not one of {', '.join(PART_KINDS)}")
            if k is not None:
                return k
        return _lexical_kind(target)

    def free_hand(self, k: int, action: str, keep: str = "") -> None:
        """Put down what the hand holds (unless it is ``keep``)."""
        if self.holding and self.holding != keep:
            why = f"hand must be free to {action}"
            self.emit(FOLLOWING_TRAJECTORY, self.holding, k, action, inserted=True, reason=why)
            self.emit(RELEASING_OBJECT, self.holding, k, action, inserted=True, reason=why)
            self.holding = ""

    def pick_up(self, target: str, k: int, action: str, *, inserted: bool, reason: str = "") -> None:
        if self.holding == target:
            return
        self.free_hand(k, action)
        self.emit(MOVING_TO_POS, target, k, action, inserted=inserted, reason=reason)
        self.emit(GRASPING_OBJECT, target, k, action, inserted=inserted, reason=reason)
        self.holding = target

    def resolve(self, step: Step, device_verb: bool) -> str:
        """The target phrase; a pronoun is the last object (the last thing, not a substance,
        when the verb acts on a device: 'pour the water ... switch it on')."""
        words = step.object
        if len(words) == 1 and words[0].lower() in _PRONOUNS:
            return (self.last_thing if device_verb else self.last_object) or words[0]
        return " ".join(words)

    # -- one step ----------------------------------------------------------------------------

    def step(self, k: int, step: Step) -> None:
        if step.negated:
            self.constraints.append(step)
            return
        self.conditions = list(step.conditions)
        a = step.action
        device_verb = a in _PLUG_OFF or a.startswith(("plug", "switch", "turn on", "turn off"))
        target = self.resolve(step, device_verb)
        if target.lower() in _PRONOUNS and a not in _PLUG_OFF:
            self.unmapped.append(Unmapped(k, a, list(step.object),
                                          f"'{a} {target}': no earlier object for '{target}' to stand for"))
            return
        if target and target.lower() not in _PRONOUNS:
            self.last_object = target
            if target.split()[-1].lower() not in _SUBSTANCES:
                self.last_thing = target
        if a in _PLUG_OFF:
            # 'unplug the kettle' / 'unplug it': pull the appliance's plug out of the outlet
            if self.kind_of is not None and self.kind_of("plug") is None:
                self.unmapped.append(Unmapped(k, a, list(step.object), f"'{a}' needs a plug and the scene has none"))
                return
            self.confidence = 1.0
            self.free_hand(k, a)
            why = f"'{a} {target}'".replace(" '", "'") + " pulls the plug out"
            for name in (MOVING_TO_POS, GRASPING_OBJECT, FOLLOWING_TRAJECTORY, RELEASING_OBJECT):
                self.emit(name, "plug", k, a, reason=why)
            return
        mapping = map_verb(a, self.kind(target), has_destination=bool(step.destination))
        if isinstance(mapping, str):
            self.unmapped.append(Unmapped(k, a, list(step.object), mapping))
            return
        family = mapping.family
        self.confidence = mapping.confidence
        if family == "wait":
            self.waits.append(step)
            return
        head = target.split()[-1].lower() if target else ""
        dest = " ".join(step.destination)
        if not target and family not in ("press", "pour", "trajectory"):
            if family == "place" and a.startswith("plug"):
                target = "plug"
            else:
                self.unmapped.append(Unmapped(k, a, [], f"'{a}' needs an object"))
                return
        if family == "place" and a.startswith("plug") and target != "plug":
            # 'plug into the outlet' names where the plug goes; 'plug the cooker in' whose plug.
            dest = target if (head in _OUTLETS or not step.object) else (dest or "outlet")
            target = "plug"
        if family in ("press", "rotate") and head in _ROTARY:
            family = "rotate"
        named_control = len(step.object) == 1 and step.object[0][:1].isupper()  # 'hold START'
        if family == "pick" and a == "hold" and (head in _CONTROLS or named_control):
            family = "press"  # 'press and hold the START button'
        if family == "release" and self.holding != target and (head in _CONTROLS):
            family = "press_release"
        if family in ("pick", "manipulate") and a in ("lift", "raise", "lower", "pull", "remove") \
                and head in _ARTICULATED:
            family = "manipulate"
        elif family == "manipulate" and a in ("lift", "raise", "pull") and head not in _ARTICULATED:
            family = "pick"

        known = self.kind_of is not None  # the suite skills need the scene's kinds
        if family == "press" and known and self.kind(target) == "lever":
            self.free_hand(k, a)
            self.emit(PRESSING_AND_HOLDING, target, k, a)  # reaches the lever itself
        elif family == "press":
            self.free_hand(k, a)
            self.emit(MOVING_TO_POS, target, k, a)
            self.emit(PRESSING_BUTTON, target, k, a)
        elif family == "rotate":
            self.free_hand(k, a, keep=target)
            if self.holding != target:
                self.emit(MOVING_TO_POS, target, k, a)
                self.emit(GRASPING_OBJECT, target, k, a)
            self.emit(ROTATING_OBJECT, target, k, a)
            if self.holding != target:
                self.emit(RELEASING_OBJECT, target, k, a)
        elif family == "pick":
            self.pick_up(target, k, a, inserted=False)
            self.emit(FOLLOWING_TRAJECTORY, target, k, a, destination=dest)
            self.holding = target
        elif family == "place":
            if self.holding != target:
                self.pick_up(target, k, a, inserted=True,
                             reason=f"'{a} {target}' needs the {target} in hand")
            into_slot = known and bool(dest) and self.kind(dest) == "slot"
            self.emit(INSERTING_OBJECT if into_slot else FOLLOWING_TRAJECTORY, target, k, a, destination=dest)
            self.emit(RELEASING_OBJECT, target, k, a, destination=dest)
            self.holding = ""
        elif family == "manipulate":
            self.free_hand(k, a)
            lid = known and a.split()[0] in ("lift", "raise", "lower", "open", "close", "shut") and self.kind(target) == "lid"
            self.emit(MOVING_TO_POS, target, k, a)
            self.emit(GRASPING_OBJECT, target, k, a)
            self.emit(LIFTING_PART if lid else FOLLOWING_TRAJECTORY, target, k, a)
            self.emit(RELEASING_OBJECT, target, k, a)
        elif family == "pour":
            vessel = self.holding
            with_what = " ".join(step.instrument)
            if not vessel and with_what and known and self.kind(with_what) == "object":
                # 'Fill the tank with bottled water': the scene's object the water is in
                vessel = with_what
                self.pick_up(vessel, k, a, inserted=True, reason=f"'{a} {target}' pours from the {vessel}")
            elif not vessel and head in _SUBSTANCES and self.last_thing and \
                    self.last_thing.split()[-1].lower() not in _FIXED_CONTAINERS:
                # 'Fill the kettle with water. Pour the water into the cup': from the kettle
                vessel = self.last_thing
                self.pick_up(vessel, k, a, inserted=True, reason=f"'{a} {target}' pours from the {vessel}")
            elif not vessel and head and head not in _FIXED_CONTAINERS and head not in _SUBSTANCES \
                    and a in ("pour", "pour out", "empty"):
                # 'Empty the carafe', 'pour out the kettle': the object is the vessel.
                vessel = target
                self.pick_up(vessel, k, a, inserted=True, reason=f"'{a} {target}' pours from the {target}")
            if not vessel:
                self.unmapped.append(Unmapped(k, a, list(step.object),
                                              f"'{a}' needs a vessel in hand and the manual names none"))
                return
            into = dest or (target if target != vessel else "")
            if known and into and self.kind(into) == "container" and self.kind(vessel) == "object":
                self.emit(POURING_OBJECT, vessel, k, a, destination=into)  # carries, tilts, holds, rights it
                self.holding = vessel
                return
            self.emit(FOLLOWING_TRAJECTORY, vessel, k, a, destination=into)
            self.emit(ROTATING_OBJECT, vessel, k, a, destination=into)
            self.emit(ROTATING_OBJECT, vessel, k, a, destination=into)
        elif family in ("release", "press_release"):
            if family == "release" and self.holding != target:
                self.unmapped.append(Unmapped(k, a, list(step.object),
                                              f"'{a} {target}' but the hand holds {self.holding or 'nothing'}"))
                return
            self.emit(RELEASING_OBJECT, target, k, a)
            self.holding = "" if family == "release" else self.holding
        elif family == "trajectory":
            self.emit(MOVING_TO_POS, target, k, a)
            self.emit(FOLLOWING_TRAJECTORY, target, k, a)
        else:  # pragma: no cover - every family is handled above
            raise InvalidInput(f"unknown verb family {family!r}")


def plan(task_plan: TaskPlan, kind_of: KindOf | None = None) -> SkillPlan:
    """Map a :class:`~manualbot.instructions.TaskPlan` to primitive skills (see module doc).

    ``kind_of(target)`` may name the kind of scene part a target phrase stands for (one of
    :data:`PART_KINDS`, None when unknown); it maps verbs outside the lexicon and settles
    ambiguous ones. Without it the planner uses its own word lists.
    """
    if not isinstance(task_plan, TaskPlan):
        raise InvalidInput(f"plan() takes a TaskPlan, got {type(task_plan).__name__}")
    if kind_of is not None and not callable(kind_of):
        raise InvalidInput(f"kind_of must be a callable (target -> kind or None), got {type(kind_of).__name__}")
    p = _Planner(kind_of)
    for k, st in enumerate(task_plan.steps):
        p.step(k, st)
    return SkillPlan(p.skills, p.unmapped, p.constraints, p.waits, p.holding, list(task_plan.events))


__all__ = [
    "PART_KINDS",
    "SKILLS",
    "SUITE_SKILLS",
    "SYNONYMS",
    "VERB_FAMILIES",
    "Skill",
    "SkillPlan",
    "Unmapped",
    "VerbMapping",
    "map_verb",
    "plan",
    "verb_family",
]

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
* waiting verbs ("wait", "let stand") need no motion and are listed in ``SkillPlan.waits``;
* verbs the lexicon cannot map are reported in ``SkillPlan.unmapped``, never dropped silently.

Example::

    >>> from manualbot.instructions import Extractor
    >>> from manualbot.plan import plan
    >>> sp = plan(Extractor().extract("Place a cup under the spout. Press the 'Push' key."))
    >>> [(s.name, s.target, s.inserted) for s in sp.skills][:3]
    [('MovingToPos', 'cup', True), ('GraspingObject', 'cup', True), ('FollowingTrajectory', 'cup', False)]
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

from manualbot.errors import FileFormatError, InvalidInput
from manualbot.instructions import Step, TaskPlan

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
    added it because the manual left it out, ``reason`` why.
    """

    name: str
    target: str
    step_index: int
    action: str
    inserted: bool = False
    destination: str = ""
    reason: str = ""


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
        }

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent, ensure_ascii=False)

    @classmethod
    def from_json(cls, text: str) -> SkillPlan:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise FileFormatError(f"skill plan is not valid JSON: {err}") from err
        if not isinstance(data, dict) or data.get("format") != "manualbot.skillplan":
            raise FileFormatError("not a manualbot skill plan (missing format 'manualbot.skillplan')")
        if data.get("version") != 1:
            raise FileFormatError(f"unsupported skill plan version {data.get('version')!r}")
        try:
            skills = [Skill(**s) for s in data["skills"]]
            for s in skills:
                if s.name not in SKILLS:
                    raise FileFormatError(f"unknown skill {s.name!r}")
            unmapped = [Unmapped(**u) for u in data.get("unmapped", [])]

            def step(d: dict[str, Any]) -> Step:
                return Step(action=d["action"], object=list(d["object"]), negated=bool(d["negated"]),
                            sentence_index=int(d["sentence_index"]), span=tuple(d["span"]),  # type: ignore[arg-type]
                            destination=list(d.get("destination", [])))

            constraints = [step(c) for c in data.get("constraints", [])]
            waits = [step(w) for w in data.get("waits", [])]
        except (KeyError, TypeError, ValueError) as err:
            raise FileFormatError(f"malformed skill plan: {err!r}") from err
        return cls(skills, unmapped, constraints, waits, str(data.get("holding", "")))

    def table(self) -> str:
        """Skills as a text table (``*`` marks inserted skills)."""
        rows = [("#", "Skill", "Target", "Destination", "Step")]
        for k, s in enumerate(self.skills, 1):
            mark = "*" if s.inserted else ""
            rows.append((f"{k}{mark}", s.name, s.target or "-", s.destination or "-",
                         f"{s.step_index + 1}: {s.action}" + (f" ({s.reason})" if s.reason else "")))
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
        return "\n".join(lines)


class _Planner:
    def __init__(self) -> None:
        self.skills: list[Skill] = []
        self.unmapped: list[Unmapped] = []
        self.constraints: list[Step] = []
        self.waits: list[Step] = []
        self.holding = ""
        self.last_object = ""

    # -- helpers -----------------------------------------------------------------------------

    def emit(self, name: str, target: str, k: int, action: str, *, inserted: bool = False,
             destination: str = "", reason: str = "") -> None:
        self.skills.append(Skill(name, target, k, action, inserted, destination, reason))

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

    def resolve(self, step: Step) -> str:
        words = step.object
        if len(words) == 1 and words[0].lower() in _PRONOUNS and self.last_object:
            return self.last_object
        return " ".join(words)

    # -- one step ----------------------------------------------------------------------------

    def step(self, k: int, step: Step) -> None:
        if step.negated:
            self.constraints.append(step)
            return
        family = verb_family(step.action)
        if family is None:
            self.unmapped.append(Unmapped(k, step.action, list(step.object),
                                          f"no skill for the verb '{step.action}'"))
            return
        if family == "wait":
            self.waits.append(step)
            return
        target = self.resolve(step)
        head = step.object[-1].lower() if step.object else ""
        dest = " ".join(step.destination)
        a = step.action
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

        if family == "press":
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
            self.emit(FOLLOWING_TRAJECTORY, target, k, a, destination=dest)
            self.emit(RELEASING_OBJECT, target, k, a, destination=dest)
            self.holding = ""
        elif family == "manipulate":
            self.free_hand(k, a)
            self.emit(MOVING_TO_POS, target, k, a)
            self.emit(GRASPING_OBJECT, target, k, a)
            self.emit(FOLLOWING_TRAJECTORY, target, k, a)
            self.emit(RELEASING_OBJECT, target, k, a)
        elif family == "pour":
            vessel = self.holding
            if not vessel and head and head not in _FIXED_CONTAINERS and a in ("pour", "pour out", "empty"):
                # 'Empty the carafe', 'pour out the kettle': the object is the vessel.
                vessel = target
                self.pick_up(vessel, k, a, inserted=True, reason=f"'{a} {target}' pours from the {target}")
            if not vessel:
                self.unmapped.append(Unmapped(k, a, list(step.object),
                                              f"'{a}' needs a vessel in hand and the manual names none"))
                return
            into = dest or (target if target != vessel else "")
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
        if target:
            self.last_object = target


def plan(task_plan: TaskPlan) -> SkillPlan:
    """Map a :class:`~manualbot.instructions.TaskPlan` to primitive skills (see module doc)."""
    if not isinstance(task_plan, TaskPlan):
        raise InvalidInput(f"plan() takes a TaskPlan, got {type(task_plan).__name__}")
    p = _Planner()
    for k, st in enumerate(task_plan.steps):
        p.step(k, st)
    return SkillPlan(p.skills, p.unmapped, p.constraints, p.waits, p.holding)


__all__ = [
    "SKILLS",
    "VERB_FAMILIES",
    "Skill",
    "SkillPlan",
    "Unmapped",
    "plan",
    "verb_family",
]

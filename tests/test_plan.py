"""manualbot.plan: TaskPlan -> SkillPlan, and the ``extract`` / ``plan`` CLI."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from manualbot.cli import main
from manualbot.errors import FileFormatError, InvalidInput
from manualbot.instructions import Extractor, TaskPlan, load_default_manual
from manualbot.plan import SKILLS, SkillPlan, plan, verb_family
from conftest import DATA, missing_reason

SHARED = DATA / "instructions"


@pytest.fixture(scope="module")
def ex() -> Extractor:
    return Extractor()


def names(sp: SkillPlan) -> list[tuple[str, str, bool]]:
    return [(s.name, s.target, s.inserted) for s in sp.skills]


def thesis_text(group: str) -> str:
    path = SHARED / "thesis_texts.jsonl"
    if not path.is_file():
        pytest.skip(missing_reason(SHARED))
    rows = [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
    return "\n".join(r["text"] for r in rows if r["text_group"] == group)


def test_thermos_pot_default_manual_plan(ex: Extractor) -> None:
    sp = plan(ex.extract(load_default_manual("thermos_pot")))
    assert names(sp) == [
        ("MovingToPos", "cup", True),
        ("GraspingObject", "cup", True),
        ("FollowingTrajectory", "cup", False),
        ("ReleasingObject", "cup", False),
        ("MovingToPos", "Lock/Unlock key", False),
        ("PressingButton", "Lock/Unlock key", False),
        ("MovingToPos", "Push key", False),
        ("PressingButton", "Push key", False),
    ]
    assert sp.skills[2].destination == "spout"
    assert [s.name for s in sp.inserted] == ["MovingToPos", "GraspingObject"]
    assert [(c.action, c.object) for c in sp.constraints] == [("move", ["pot"])]
    assert sp.unmapped == [] and sp.holding == ""


def test_thesis_text1_inserts_the_missing_pick_up(ex: Extractor) -> None:
    sp = plan(ex.extract(thesis_text("Text 1")))
    assert names(sp)[:2] == [("MovingToPos", "Lock/Unlock key", False),
                             ("PressingButton", "Lock/Unlock key", False)]
    assert names(sp)[2:4] == [("MovingToPos", "cup", True), ("GraspingObject", "cup", True)]
    assert names(sp)[-1] == ("PressingButton", "Push key", False)
    assert sp.unmapped == []


def test_thesis_text2_and_text3_plans(ex: Extractor) -> None:
    sp2 = plan(ex.extract(thesis_text("Text 2")))
    assert sp2.unmapped == [] and sp2.constraints == []
    assert ("GraspingObject", "food", True) in names(sp2)
    assert [s.target for s in sp2.skills if s.name == "PressingButton"] == [
        "button", "function", "cooking time", "Start button"]

    sp3 = plan(ex.extract(thesis_text("Text 3")))
    assert [(c.action, " ".join(c.object)) for c in sp3.constraints] == [
        ("remove", "foil lid"), ("puncture", "foil lid")]
    # The sheet taken off is put down before the plug is picked up; the K-Cup and coffee cup
    # are picked up although the manual never says so.
    inserted = [(s.name, s.target) for s in sp3.inserted]
    assert ("ReleasingObject", "sheet") in inserted
    assert ("GraspingObject", "plug") in inserted
    assert ("GraspingObject", "K-Cup") in inserted
    assert ("GraspingObject", "coffee cup") in inserted
    plug = next(s for s in sp3.skills if s.name == "FollowingTrajectory" and s.target == "plug")
    assert plug.destination == "outlet"
    # 'Fill the Hot Water tank' with an empty hand: reported, not guessed
    assert [u.action for u in sp3.unmapped] == ["fill"]
    assert all(s.name in SKILLS for s in sp3.skills)


def test_hand_state_tracking(ex: Extractor) -> None:
    sp = plan(ex.extract("Pick up the cup. Place the cup on the tray."))
    assert not sp.inserted
    sp = plan(ex.extract("Lift the kettle off the base and pour the water into the cup."))
    assert not sp.inserted and sp.holding == "kettle"
    pour = [s for s in sp.skills if s.action == "pour"]
    assert [s.name for s in pour] == ["FollowingTrajectory", "RotatingObject", "RotatingObject"]
    assert {s.target for s in pour} == {"kettle"} and pour[0].destination == "cup"
    sp = plan(ex.extract("Remove the basket. Press the START button."))
    assert [(s.name, s.target) for s in sp.inserted] == [("FollowingTrajectory", "basket"),
                                                         ("ReleasingObject", "basket")]


def test_pronouns_rotary_controls_waits_and_unmapped(ex: Extractor) -> None:
    sp = plan(ex.extract("Remove the filter and rinse it. Turn the dial to 3. Wait 5 minutes. "
                         "Sort the laundry."))
    rinse = [s for s in sp.skills if s.action == "rinse"]
    assert {s.target for s in rinse} == {"filter"}
    assert "RotatingObject" in [s.name for s in sp.skills if s.target == "dial"]
    assert [w.action for w in sp.waits] == ["wait"]
    assert [(u.action, u.object) for u in sp.unmapped] == [("sort", ["laundry"])]
    assert "no skill" in sp.unmapped[0].reason


def test_verb_family_lexicon() -> None:
    for verb in ("press", "push", "place", "put", "pick up", "lift", "lower", "open", "close",
                 "fill", "pour", "insert", "remove", "plug in", "turn on", "turn off", "turn",
                 "rotate", "select", "hold", "wait", "depress", "plug"):
        assert verb_family(verb) is not None, verb
    assert verb_family("placed") == "place"
    assert verb_family("cleaned") == "trajectory"
    assert verb_family("frobnicate") is None


def test_skill_plan_json_round_trip_and_errors(ex: Extractor) -> None:
    sp = plan(ex.extract(load_default_manual("thermos_pot")))
    back = SkillPlan.from_json(sp.to_json())
    assert back.skills == sp.skills and back.constraints == sp.constraints
    assert "*" in sp.table() and "constraint: do NOT move pot" in sp.table()
    with pytest.raises(FileFormatError):
        SkillPlan.from_json("[]")
    bad = json.loads(sp.to_json())
    bad["skills"][0]["name"] = "Teleport"
    with pytest.raises(FileFormatError, match="unknown skill"):
        SkillPlan.from_json(json.dumps(bad))
    with pytest.raises(InvalidInput):
        plan("Press the button.")  # type: ignore[arg-type]
    assert plan(TaskPlan(steps=[], sentences=[])).skills == []


# -- CLI ----------------------------------------------------------------------------------------


def test_cli_extract_and_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    manual = tmp_path / "kettle.txt"
    manual.write_text("1. Open the lid.\n2. Fill the kettle with water.\n3. Do not overfill.\n",
                      encoding="utf-8")
    assert main(["extract", str(manual), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [(s["action"], s["object"], s["negated"]) for s in data["steps"]] == [
        ("open", ["lid"], False), ("fill", ["kettle"], False), ("overfill", [], True)]
    assert main(["extract", str(manual)]) == 0
    assert "NOT overfill" in capsys.readouterr().out
    assert main(["plan", "builtin:thermos_pot", "--json"]) == 0
    sp = SkillPlan.from_json(capsys.readouterr().out)
    assert sp.skills[0].inserted and sp.skills[0].target == "cup"
    assert main(["plan", "builtin:thermos_pot"]) == 0
    assert "PressingButton" in capsys.readouterr().out


def test_cli_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["extract", str(tmp_path / "missing.txt")]) == 1
    assert "No such file" in capsys.readouterr().err
    binary = tmp_path / "blob.bin"
    binary.write_bytes(bytes(range(256)) * 8)
    assert main(["plan", str(binary)]) == 1
    assert "InvalidInput" in capsys.readouterr().err
    assert main(["extract", "builtin:nope"]) == 1
    assert "available" in capsys.readouterr().err


def test_plug_in_an_appliance_and_hold_a_named_control(ex: Extractor) -> None:
    sp = plan(ex.extract("Plug the cooker in. Press and hold START."))
    plug = [s for s in sp.skills if s.action == "plug in"]
    assert {s.target for s in plug} == {"plug"}
    assert plug[-1].name == "ReleasingObject" and plug[-1].destination == "outlet"
    hold = [s.name for s in sp.skills if s.action == "hold"]
    assert hold == ["MovingToPos", "PressingButton"]


# -- verbs beyond the lexicon, kinds, conditions, events (issue 15) -------------------------------

KETTLE = """Fill the kettle with water. Pour the water into the cup, then unplug it.
If the kettle is switched on without water, the boil-dry protection switches it off.
If you will not use the kettle for a long time, unplug it and store it in a dry place."""


def test_unplug_it_pulls_the_plug_never_grasps_water(ex: Extractor) -> None:
    sp = plan(ex.extract(KETTLE))
    assert ("GraspingObject", "water") not in [(s.name, s.target) for s in sp.skills]
    unplug = [s for s in sp.skills if s.action == "unplug" and not s.inserted]
    assert {s.target for s in unplug} == {"plug"}
    assert [s.name for s in unplug[:4]] == ["MovingToPos", "GraspingObject", "FollowingTrajectory",
                                            "ReleasingObject"]
    # the water is poured from the kettle the manual filled
    pour = [s for s in sp.skills if s.action == "pour"]
    assert {s.target for s in pour} == {"kettle"} and pour[-1].destination == "cup"
    # 'store it' after 'unplug it' is the kettle
    assert {s.target for s in sp.skills if s.action == "store"} == {"kettle"}


def test_conditions_ride_on_the_skills_they_govern(ex: Extractor) -> None:
    sp = plan(ex.extract(KETTLE + "\nPress and hold START until the light flashes."))
    cond = {(s.action, s.target): [(c.kind, c.text) for c in s.conditions] for s in sp.skills if not s.inserted}
    second_unplug = [s for s in sp.skills if s.action == "unplug" and s.step_index == 3]
    assert second_unplug and all([(c.kind, c.text) for c in s.conditions] ==
                                 [("if", "you will not use the kettle for a long time")] for s in second_unplug)
    assert cond[("store", "kettle")] == [("if", "you will not use the kettle for a long time")]
    assert cond[("hold", "START")] == [("until", "the light flashes")]
    assert cond[("press", "START")] == []
    first_unplug = [s for s in sp.skills if s.action == "unplug" and s.step_index == 2]
    assert all(s.conditions == [] for s in first_unplug)  # the first unplug is unconditional
    (event,) = sp.events
    assert event.predicate == "switches off" and event.subject == ["boil-dry", "protection"]
    assert [(c.kind, c.text) for c in event.conditions] == [("if", "the kettle is switched on without water")]
    back = SkillPlan.from_json(sp.to_json())
    assert back.skills == sp.skills and back.events == sp.events


def test_kind_of_maps_unknown_and_ambiguous_verbs(ex: Extractor) -> None:
    kinds = {"grinder": "object", "hob": "area", "stop lever": "lever", "mode dial": "dial",
             "Eco key": "key", "timer": "button", "lid": "lid", "plug": "object"}
    tp = ex.extract("Engage the stop lever. Set the mode dial to 3. Actuate the Eco key. Frobnicate the grinder. "
                    "Frobnicate the hob. Flick on the timer. Swirl the lid.")
    sp = plan(tp, kind_of=kinds.get)
    by_step = {}
    for s in sp.skills:
        if not s.inserted:
            by_step.setdefault(s.step_index, []).append(s)
    assert "RotatingObject" not in [s.name for s in by_step[0]] and \
        [s.name for s in by_step[0]] == ["MovingToPos", "GraspingObject", "FollowingTrajectory", "ReleasingObject"]
    assert "RotatingObject" in [s.name for s in by_step[1]] and by_step[1][0].confidence == 0.9
    assert [s.name for s in by_step[2]] == ["MovingToPos", "PressingButton"] and by_step[2][0].confidence == 0.8
    assert [s.name for s in by_step[3]][:2] == ["MovingToPos", "GraspingObject"] and by_step[3][0].confidence == 0.5
    assert [(u.action, u.reason) for u in sp.unmapped] == [("frobnicate", "no skill for the verb 'frobnicate' on an area")]
    assert [s.name for s in by_step[5]] == ["MovingToPos", "PressingButton"]
    assert "FollowingTrajectory" in [s.name for s in by_step[6]] and by_step[6][0].confidence == 0.5
    # without kinds the unknown verbs stay unmapped, with the reason
    plain = plan(tp)
    assert {u.action for u in plain.unmapped} == {"frobnicate"} and len(plain.unmapped) == 2
    assert all("no skill for the verb 'frobnicate'" in u.reason for u in plain.unmapped)


def test_fill_with_what_the_scene_holds_and_a_lid_closed_by_lifting(ex: Extractor) -> None:
    """'Fill the tank with bottled water' pours from the scene's object the words name, picked up
    first, and puts it down before the hand closes the lid; closing (and opening) a lid swings it."""
    tp = ex.extract("Fill the Hot Water tank with filtered or bottled water up to the FILL LEVEL indicator. "
                    "Close the Hot Water Tank cover.")
    kinds = {"water": "object", "Water tank": "container", "Tank cover": "lid"}
    sp = plan(tp, kind_of=kinds.get)
    assert [(s.name, s.target, s.destination, s.inserted) for s in sp.skills] == [
        ("MovingToPos", "water", "", True), ("GraspingObject", "water", "", True),
        ("PouringObject", "water", "Water tank", False),
        ("FollowingTrajectory", "water", "", True), ("ReleasingObject", "water", "", True),
        ("MovingToPos", "Tank cover", "", False), ("GraspingObject", "Tank cover", "", False),
        ("LiftingPart", "Tank cover", "", False), ("ReleasingObject", "Tank cover", "", False)]
    assert not sp.unmapped
    # without the scene the water names no vessel: reported, not guessed
    plain = plan(tp)
    assert [u.reason for u in plain.unmapped] == ["'fill' needs a vessel in hand and the manual names none"]


def test_kind_of_errors_and_a_scene_without_a_plug(ex: Extractor) -> None:
    tp = ex.extract("Unplug the kettle. Press the button.")
    sp = plan(tp, kind_of={"button": "button"}.get)
    assert [u.reason for u in sp.unmapped] == ["'unplug' needs a plug and the scene has none"]
    with pytest.raises(InvalidInput, match="not one of"):
        plan(tp, kind_of=lambda _t: "spaceship")
    with pytest.raises(InvalidInput, match="callable"):
        plan(tp, kind_of="button")  # type: ignore[arg-type]


def test_map_verb_rules() -> None:
    from manualbot.plan import VerbMapping, map_verb

    assert map_verb("press", None) == VerbMapping("press", 1.0)
    assert map_verb("pressed", None).confidence == 0.9
    assert map_verb("set", "dial").family == "rotate"
    assert map_verb("press", "button").family == "press"
    assert map_verb("grip", None).family == "pick"
    assert map_verb("clonk on", None).family == "press"
    assert map_verb("clonk out", "door").family == "manipulate"
    assert map_verb("clonk", "object", has_destination=True).family == "place"
    assert isinstance(map_verb("clonk", None), str)


def test_cli_one_line_errors_and_a_closed_pipe(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import io
    import subprocess
    import sys

    assert main(["extract", str(tmp_path)]) == 1  # a directory
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot read manual" in err
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(b"\xff\xfe Press it")))
    assert main(["extract", "-"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "UTF-8" in err
    # '| head': the reader closes the pipe after one line; no traceback, exit 141 (as SIGPIPE would)
    manual = tmp_path / "long.txt"
    manual.write_text("Press the START button. Open the lid.\n" * 400, encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1] / "python"))
    proc = subprocess.Popen([sys.executable, "-m", "manualbot", "plan", str(manual), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    assert proc.stdout is not None and proc.stdout.readline().strip() == b"{"
    proc.stdout.close()
    _out, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 141 and b"Traceback" not in stderr and b"BrokenPipe" not in stderr

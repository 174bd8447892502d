"""manualbot.plan: TaskPlan -> SkillPlan, and the ``extract`` / ``plan`` CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from manualbot.cli import main
from manualbot.errors import FileFormatError, InvalidInput
from manualbot.instructions import Extractor, TaskPlan, load_default_manual
from manualbot.plan import SKILLS, SkillPlan, plan, verb_family

# shared/data beside the checkout (or beside the folder of worktrees)
SHARED = next((d / "shared" / "data" / "instructions" for d in Path(__file__).resolve().parents
               if (d / "shared" / "data" / "instructions").is_dir()), Path("shared/data/instructions"))


@pytest.fixture(scope="module")
def ex() -> Extractor:
    return Extractor()


def names(sp: SkillPlan) -> list[tuple[str, str, bool]]:
    return [(s.name, s.target, s.inserted) for s in sp.skills]


def thesis_text(group: str) -> str:
    path = SHARED / "thesis_texts.jsonl"
    if not path.is_file():
        pytest.skip("shared/data/instructions is not present")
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

"""Every subcommand with ``--json`` prints one document a strict JSON parser accepts (no NaN or
Infinity, which ``JSON.parse`` and RFC 8259 reject), on realistic inputs, including ones whose
numbers go missing (a hand lost in most frames, an unreachable pose, a failed trial)."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from conftest import require_data
from manualbot.cli import build_parser
from manualbot.task_folder import shipped_tasks_folder
from test_cli_conventions import hand_csv, manualbot, strict_loads


def json_subcommands() -> set[str]:
    """Every subcommand (``db build`` spelled with its parent) that has a ``--json`` flag."""
    found: set[str] = set()

    def walk(parser: argparse.ArgumentParser, prefix: list[str]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    if any("--json" in a.option_strings for a in sub._actions):
                        found.add(" ".join([*prefix, name]))
                    walk(sub, [*prefix, name])

    walk(build_parser(), [])
    return found


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("json")


def cases(work: Path) -> dict[str, list[list[str]]]:
    """Invocations per subcommand, in an order where later ones read what earlier ones wrote
    (``track`` the demonstration of ``synth-demo``, ``recognize`` the database of ``db build``,
    ``trajectory`` the run's): the tests run in this order."""
    mug = str(require_data("pointclouds", "table_scene_mug_stereo_textured.pcd"))
    milk = str(require_data("pointclouds", "milk_cartoon_all_small_clorox.pcd"))
    csv = str(hand_csv(work))
    w = str(work)
    return {
        "tasks": [["tasks", "--json"]],
        "extract": [["extract", "builtin:thermos_pot", "--json"]],
        "plan": [["plan", "builtin:thermos_pot", "--json"]],
        "ik": [["ik", "--pose", "0.3", "0.2", "0.5", "1", "0", "0", "0", "--json"],
               ["ik", "--pose", "5", "5", "5", "1", "0", "0", "0", "--json"]],  # unreachable: exit 1, still JSON
        "learn": [["learn", csv, "-o", f"{w}/lib.json", "--json"]],
        "segment": [["segment", csv, "--json"]],
        "synth-demo": [["synth-demo", "dispensing-water", "-o", f"{w}/demo.npz", "--frames", "20", "--no-clutter", "--json"]],
        "track": [["track", f"{w}/demo.npz", "-o", f"{w}/hand.csv", "--json"]],  # 20 frames: most statistics missing
        "model": [["model", str(shipped_tasks_folder() / "open-microwave-door" / "microwave_oven.xml"), "--joint", "door_hinge=1.0",
                   "--depth", f"{w}/door.png", "--json"]],
        "perceive": [["perceive", mug, "--json"], ["perceive", mug, "--up", "0", "-0.83", "-0.56", "--split", "--json"]],
        "db build": [["db", "meshes", f"{w}/meshes"], ["db", "build", f"{w}/meshes", "--views", "10", "-o", f"{w}/o.db", "--json"]],
        "recognize": [["recognize", milk, "--db", f"{w}/o.db", "--json"], ["recognize", milk, "--db", f"{w}/o.db", "--json", "--xyzw"]],
        "run": [["run", "dispensing-water", "--no-demonstration", "--out", f"{w}/run", "--json"]],
        "trajectory": [["trajectory", f"{w}/run/trajectory.csv", "-o", f"{w}/t.json", "--json"]],
        "eval": [["eval", "dispensing-water", "--trials", "1", "--jobs", "1", "--no-demonstration", "--per-trial", "--json"]],
        "demo": [["demo", "--out", f"{w}/demo", "--json"]],
    }


def test_every_json_subcommand_is_covered(work: Path) -> None:
    assert json_subcommands() == set(cases(work)) == set(ORDER)


ORDER = ["tasks", "extract", "plan", "ik", "model", "learn", "segment", "synth-demo", "track", "perceive", "db build", "recognize",
         "run", "trajectory", "eval", "demo"]


@pytest.mark.parametrize("command", ORDER + sorted(json_subcommands() - set(ORDER)))
def test_json_output_parses_strictly(command: str, work: Path) -> None:
    for args in cases(work)[command]:
        proc = manualbot(*args, cwd=work, timeout=900)
        if "--json" not in args:
            assert proc.returncode == 0, proc.stderr  # a step that makes the input of the next
            continue
        assert proc.returncode in (0, 1), proc.stderr
        assert proc.stdout.strip(), f"{args}: no JSON on stdout; stderr: {proc.stderr}"
        value = strict_loads(proc.stdout)
        assert isinstance(value, dict) and value, args

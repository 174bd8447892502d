"""The CLI's shared conventions, checked on every subcommand as a user meets them (subprocesses):
help text everywhere, one spelling per flag, one-line errors with exit 1 (2 for usage), strict
JSON, a quiet exit on a closed pipe, -v/-q, and Ray addresses that fail in one line."""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from manualbot.cli import build_parser, main, subcommand_parsers
from manualbot.commands.common import dumps, jsonable
from manualbot.dmp import PrimitiveLibrary
from manualbot.tracking import HandTrajectory

REPO = Path(__file__).resolve().parents[1]


def manualbot(*args: str, cwd: Path | None = None, timeout: float = 300,
              env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, **(env or {}), "PYTHONPATH": str(REPO / "python") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "manualbot", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env=env)


def strict_loads(text: str) -> object:
    """json.loads that rejects NaN/Infinity, which JSON (RFC 8259, JSON.parse) does not have."""

    def reject(token: str) -> None:
        raise ValueError(f"non-JSON constant {token}")

    return json.loads(text, parse_constant=reject)


def all_subcommands() -> list[list[str]]:
    """Every subcommand path (['learn'], ['db', 'build'], ...)."""
    out: list[list[str]] = []

    def walk(parser: argparse.ArgumentParser, prefix: list[str]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    out.append([*prefix, name])
                    walk(sub, [*prefix, name])

    walk(build_parser(), [])
    return out


SUBCOMMANDS = all_subcommands()


def test_every_subcommand_and_flag_has_help() -> None:
    parser = build_parser()
    missing = []
    for sub in [parser, *subcommand_parsers(parser)]:
        if not (sub.description or sub.format_usage()):
            missing.append(sub.prog)
        for action in sub._actions:
            if isinstance(action, argparse._SubParsersAction):
                missing += [f"{sub.prog} {c.dest}" for c in action._choices_actions if not c.help]
            elif action.help is None or (action.help != argparse.SUPPRESS and not action.help.strip()):
                missing.append(f"{sub.prog} {'/'.join(action.option_strings) or action.dest}")
    assert not missing, f"no help text: {missing}"


@pytest.mark.parametrize("path", SUBCOMMANDS, ids=[" ".join(p) for p in SUBCOMMANDS])
def test_help_of_every_subcommand(path: list[str]) -> None:
    proc = manualbot(*path, "--help")
    assert proc.returncode == 0, proc.stderr
    assert f"usage: manualbot {' '.join(path)}" in proc.stdout
    assert "-q, --quiet" in proc.stdout and "-v, --verbose" in proc.stdout
    assert proc.stderr == ""


def test_one_spelling_per_flag() -> None:
    """-o/--out, --plot PATH, --json and --seed mean the same wherever they appear."""
    parser = build_parser()
    for sub in subcommand_parsers(parser):
        for action in sub._actions:
            opts = set(action.option_strings)
            if "--out" in opts:
                assert opts == {"-o", "--out"}, sub.prog
            if "--output" in opts:  # the older spelling: a hidden alias of --out
                assert action.dest == "out" and action.help == argparse.SUPPRESS, sub.prog
            if "--plot" in opts:
                assert action.metavar == "PATH" and action.type is Path, sub.prog
            if "--json" in opts:
                assert isinstance(action, argparse._StoreTrueAction), sub.prog
            if "--seed" in opts:
                assert action.type("0") == 0, sub.prog
                with pytest.raises(argparse.ArgumentTypeError):
                    action.type("-1")


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bad")
    garbage = d / "garbage.pcd"
    garbage.write_bytes(b"\x00\xff\xfe garbage \x89PNG\r\n" * 50)
    truncated = d / "truncated.pcd"
    truncated.write_text("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                         "WIDTH 100\nHEIGHT 1\nPOINTS 100\nDATA ascii\n0 0 0\n1 1")
    csv = d / "garbage.csv"
    csv.write_bytes(b"t,x\n0,\xff\xfe\n")
    npz = d / "truncated.npz"
    npz.write_bytes(b"PK\x03\x04" + b"\x00" * 20)
    (d / "folder").mkdir()
    (d / "meshes").mkdir()
    (d / "meshes" / "broken.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 999999999999999999999\n")
    json_bad = d / "traj.json"
    json_bad.write_text('{"t": [0, 1], "q": [[0], [1]], "joint_names": ["a"], ')
    return {"dir": d, "garbage": garbage, "truncated": truncated, "csv": csv, "npz": npz, "folder": d / "folder",
            "meshes": d / "meshes", "json": json_bad}


# (arguments with {placeholders}, expected exit code). 2: argparse rejected it; 1: a runtime error.
BAD_INVOCATIONS: list = [
    ("eval dispensing-water --jobs 0", 2),
    ("eval dispensing-water --jobs -1", 2),
    ("eval dispensing-water --trials 0", 2),
    ("eval dispensing-water --min-rate 1.5", 2),
    ("track {folder} -o {dir}/h.csv --window 0", 2),
    ("track {folder} -o {dir}/h.csv --window 4", 2),
    ("learn {csv} -o {dir}/l.json --n-basis 1000000", 2),
    ("learn {csv} -o {dir}/l.json --n-basis -3", 2),
    ("perceive {garbage} --voxel-size nan", 2),
    ("perceive {garbage} --voxel-size 0", 2),
    ("perceive {garbage} --min-cluster-size 99999999999999999999", 2),
    ("recognize {garbage} --db {npz} -k 0", 2),
    ("db build {meshes} -o {dir}/db.npz --views -5", 2),
    ("synth-demo dispensing-water -o {dir}/s.npz --frames 0", 2),
    ("run dispensing-water --seed -1", 2),
    ("run no-such-task", 1),  # a task may be any folder: an unknown one is an input error, not usage
    ("eval no-such-task --trials 1", 1),
    ("tasks --check {dir}", 1),  # a folder without task.json
    ("ik --pose 0 0 0 1 0 0", 2),
    ("ik --pose 0 0 inf 1 0 0 0", 2),
    ("learn", 2),
    ("no-such-command", 2),
    # a folder where a file is expected
    ("learn {folder} -o {dir}/l.json", 1),
    ("learn {csv} -o {folder}", 1),
    ("perceive {folder}", 1),
    ("perceive {truncated} --plot {folder}", 1),
    ("segment {folder}", 1),
    ("recognize {truncated} --db {folder}", 1),
    ("extract {folder}", 1),
    ("ik --pose 0.3 0.2 0.5 1 0 0 0 --urdf {folder}", 1),
    ("trajectory {folder} -o {dir}/t.csv", 1),
    ("track {folder} -o {dir}/h.csv", 1),
    # missing, truncated or garbage files
    ("learn {dir}/missing.csv -o {dir}/l.json", 1),
    ("learn {csv} -o {dir}/l.json", 1),
    ("learn {garbage} -o {dir}/l.json", 1),
    ("perceive {garbage}", 1),
    ("perceive {truncated}", 1),
    ("perceive {dir}/missing.pcd", 1),
    ("segment {garbage}", 1),
    ("segment {csv}", 1),
    ("recognize {truncated} --db {npz}", 1),
    ("recognize {truncated} --db {garbage}", 1),
    ("extract {garbage}", 1),
    ("ik --pose 0.3 0.2 0.5 1 0 0 0 --urdf {garbage}", 1),
    ("ik --pose 5 5 5 1 0 0 0", 1),
    ("track {npz} -o {dir}/h.csv", 1),
    ("track {garbage} -o {dir}/h.csv", 1),
    ("trajectory {json} -o {dir}/t.csv", 1),
    ("trajectory {garbage} -o {dir}/t.csv", 1),
    ("db build {folder} -o {dir}/db.npz", 1),
    ("db build {meshes} -o {dir}/db.npz", 1),  # a huge face index
    ("db meshes {garbage}", 1),
]


@pytest.mark.parametrize(("command", "code"), BAD_INVOCATIONS)
def test_bad_invocation_is_one_line(command: str, code: int, files: dict[str, Path]) -> None:
    proc = manualbot(*command.format(**{k: str(v) for k, v in files.items()}).split())
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == code, f"exit {proc.returncode}, stderr: {proc.stderr}"
    assert len(lines) == 1, f"{len(lines)} lines on stderr:\n{proc.stderr}"
    assert lines[0].startswith("manualbot"), lines[0]
    assert "error" in lines[0] and "internal error" not in lines[0], lines[0]
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("command", [
    "eval dispensing-water --trials 1 --ray 127.0.0.1:1",
    "eval dispensing-water --trials 1 --ray auto",
    "eval dispensing-water --trials 1 --ray not-an-address",
    "db build {good_meshes} -o {dir}/db.npz --ray ray://127.0.0.1:1",
])
def test_unreachable_ray_is_one_line_and_quick(command: str, files: dict[str, Path], tmp_path: Path) -> None:
    """Ray retries a dead head for minutes; the CLI gives up in seconds with one line. 'auto' is
    pointed at a dead port (RAY_ADDRESS) and an empty Ray folder, so a cluster someone else runs
    on this machine does not answer instead."""
    pytest.importorskip("ray")
    from manualbot.perception.meshes import can, write_mesh

    (tmp_path / "meshes").mkdir()
    write_mesh(tmp_path / "meshes" / "can.stl", can())
    env = {"RAY_ADDRESS": "127.0.0.1:1", "RAY_TMPDIR": str(tmp_path)}
    names = {**{k: str(v) for k, v in files.items()}, "good_meshes": str(tmp_path / "meshes")}
    proc = manualbot(*command.format(**names).split(), env=env, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1, proc.stderr
    assert "Ray" in lines[0] and "Traceback" not in proc.stderr


def test_error_names_the_file(files: dict[str, Path]) -> None:
    proc = manualbot("perceive", str(files["truncated"]))
    assert str(files["truncated"]) in proc.stderr
    proc = manualbot("learn", str(files["folder"]), "-o", str(files["dir"] / "l.json"))
    assert "is a folder" in proc.stderr and str(files["folder"]) in proc.stderr


def test_old_spellings_still_work(tmp_path: Path) -> None:
    """--output (now -o/--out), --executor/--ray-address (now --ray) parse as before."""
    parser = build_parser()
    args = parser.parse_args(["learn", "x.csv", "--output", "lib.json"])
    assert args.out == Path("lib.json")
    args = parser.parse_args(["db", "build", "m", "--output", "db.npz", "--executor", "ray", "--ray-address", "auto"])
    assert args.out == Path("db.npz") and args.executor == "ray" and args.ray == "auto"
    args = parser.parse_args(["track", "demo", "-o", "h.csv", "--plot"])
    assert args.plot is not None  # bare --plot: the default path next to the CSV
    args = parser.parse_args(["run", "dispensing-water", "--quiet"])
    assert args.quiet
    with pytest.raises(SystemExit):
        parser.parse_args(["learn", "x.csv"])  # -o/--out is still required


def test_strict_json_helpers() -> None:
    value = {"a": float("nan"), "b": [np.float32(np.inf), np.int64(3)], "c": np.array([1.0, -np.inf]), "d": Path("p")}
    assert jsonable(value) == {"a": None, "b": [None, 3], "c": [1.0, None], "d": "p"}
    assert strict_loads(dumps(value)) == {"a": None, "b": [None, 3], "c": [1.0, None], "d": "p"}


def hand_csv(tmp_path: Path) -> Path:
    """A smooth hand trajectory CSV as `manualbot track` writes it (mm)."""
    t = np.linspace(0.0, 2.0, 201)
    s = 0.5 - 0.5 * np.cos(np.pi * t / 2.0)
    B = np.column_stack([0.4 + 0.2 * s, -0.1 + 0.1 * s, 0.2 + 0.05 * np.sin(np.pi * s)])
    z = np.array([0.0, 0.0, 1.0])
    y = np.array([0.0, 1.0, 0.0])
    L = 0.08 - 0.05 * s
    M = B + 0.05 * z
    return HandTrajectory(t, B, M + 0.5 * L[:, None] * y, M - 0.5 * L[:, None] * y).to_csv(tmp_path / "hand.csv")


def test_learn_hand_csv_in_metres_with_units(tmp_path: Path) -> None:
    csv = hand_csv(tmp_path)
    lib_path = tmp_path / "lib.json"
    proc = manualbot("learn", str(csv), "-o", str(lib_path), "--columns", "Pos_x,Pos_y,Pos_z,Dist_L", "--json")
    assert proc.returncode == 0, proc.stderr
    out = strict_loads(proc.stdout)
    assert out["column_units"] == ["m", "m", "m", "m"]
    # the library holds metres: the DMP's goal is the last sample converted from mm
    dmp = PrimitiveLibrary.load(lib_path).get("demonstration")
    np.testing.assert_allclose(dmp.goal, [0.6, 0.0, 0.2, 0.03], atol=1e-4)
    assert set(out["reproduction_rmse_by_unit"]) == {"m"}
    text = manualbot("learn", str(csv), "-o", str(tmp_path / "lib2.json"), "--columns", "Pos_x,Orient_angle").stdout
    assert "reproduction RMSE:" in text and " mm over Pos_x" in text and " rad over Orient_angle" in text
    assert "file units" not in text


def test_json_outputs_parse_strictly(tmp_path: Path) -> None:
    csv = hand_csv(tmp_path)
    outputs = [
        manualbot("ik", "--pose", "0.3", "0.2", "0.5", "1", "0", "0", "0", "--json"),
        manualbot("ik", "--pose", "5", "5", "5", "1", "0", "0", "0", "--json"),  # unreachable: ok false, exit 1
        manualbot("learn", str(csv), "-o", str(tmp_path / "l.json"), "--json"),
        manualbot("segment", str(csv), "--json"),
    ]
    for proc in outputs:
        assert proc.stdout.strip(), proc.stderr
        strict_loads(proc.stdout)
    # a tracked hand with lost frames gives NaN errors: they come out as null
    value = strict_loads(dumps({"median_B_mm": math.nan}))
    assert value == {"median_B_mm": None}


def test_perceive_json_and_a_plot_name_with_a_space(tmp_path: Path) -> None:
    """Strict JSON from perceive, and the PNG written under exactly the name given and printed."""
    from manualbot.perception import write_pcd

    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(-0.4, 0.4, 20000), np.full(20000, 0.3), rng.uniform(0.6, 1.3, 20000)])
    a = rng.uniform(np.pi, 2 * np.pi, 3000)
    can = np.column_stack([0.04 * np.cos(a), rng.uniform(0.18, 0.29, 3000), 0.9 + 0.04 * np.sin(a)])
    write_pcd(tmp_path / "scene.pcd", np.vstack([table, can]).astype(np.float32))
    plot = tmp_path / "a b"
    proc = manualbot("perceive", str(tmp_path / "scene.pcd"), "--plot", str(plot), "--json")
    assert proc.returncode == 0, proc.stderr
    out = strict_loads(proc.stdout)
    assert len(out["clusters"]) == 1
    assert plot.stat().st_size > 10_000 and not (tmp_path / "a b.png").exists()
    text = manualbot("perceive", str(tmp_path / "scene.pcd"), "--plot", str(plot)).stdout
    assert f"plot: {plot}" in text


def test_closed_pipe_exits_quietly() -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO / "python")}
    proc = subprocess.Popen([sys.executable, "-m", "manualbot", "ik", "--pose", "0.3", "0.2", "0.5", "1", "0", "0", "0",
                             "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # the reader is gone before anything is written, like `| head -0`
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141
    assert err == ""


def test_verbosity(tmp_path: Path) -> None:
    csv = hand_csv(tmp_path)
    quiet = manualbot("-q", "segment", str(csv), "--save-library", str(tmp_path / "lib.json"))
    assert quiet.returncode == 0 and quiet.stderr == ""
    after = manualbot("segment", str(csv), "-q")
    assert after.returncode == 0 and after.stderr == ""
    verbose = manualbot("-vv", "perceive", str(tmp_path / "missing.pcd"))
    assert verbose.returncode == 1 and "Traceback" in verbose.stderr  # -vv: the traceback for a bug report


def test_in_process_main_reports_like_the_subprocess(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["segment", str(tmp_path)]) == 1
    assert capsys.readouterr().err.count("\n") == 1


def test_ray_local_starts_and_stops_a_local_ray(tmp_path: Path) -> None:
    """`--ray local`: a Ray instance started for the command, used, and shut down again."""
    pytest.importorskip("ray")
    from manualbot.perception.database import ObjectDatabase
    from manualbot.perception.meshes import box, can, write_mesh

    (tmp_path / "meshes").mkdir()
    write_mesh(tmp_path / "meshes" / "can.stl", can())
    write_mesh(tmp_path / "meshes" / "box.stl", box())
    ray_dir = tempfile.mkdtemp(prefix="mbray", dir="/tmp")  # Ray's socket paths must stay short
    try:
        proc = manualbot("db", "build", str(tmp_path / "meshes"), "--views", "4", "-o", str(tmp_path / "db.npz"),
                         "--ray", "local", "--json", env={"RAY_TMPDIR": ray_dir}, timeout=600)
    finally:
        shutil.rmtree(ray_dir, ignore_errors=True)
    assert proc.returncode == 0, proc.stderr
    assert strict_loads(proc.stdout)["labels"] == ["box", "can"]
    assert sorted(set(ObjectDatabase.load(tmp_path / "db.npz").labels)) == ["box", "can"]

"""The CLI of the DMP stage: --help, --version, learn, demo."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from manualbot import __version__
from manualbot.dmp import PrimitiveLibrary
from conftest import DATA, missing_reason

DEMO_CSV = DATA / "demos" / "demo_8d.csv"


def manualbot(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([sys.executable, "-m", "manualbot", *args], capture_output=True, text=True, timeout=300)
    if check and proc.returncode != 0:
        raise AssertionError(f"manualbot {' '.join(args)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc


def test_help_and_version() -> None:
    assert "learn" in manualbot("--help").stdout
    assert manualbot("--version").stdout.strip() == f"manualbot {__version__}"


def test_learn_writes_and_extends_a_library(tmp_path: Path) -> None:
    if not DEMO_CSV.exists():
        pytest.skip(missing_reason(DEMO_CSV))
    lib_path = tmp_path / "library.json"
    out = json.loads(manualbot("learn", str(DEMO_CSV), "-o", str(lib_path), "--label", "approach", "--json").stdout)
    assert out["columns"] == ["x", "y", "z", "ox", "oy", "oz", "angle", "dist"]
    assert out["reproduction_rmse"] < 0.01
    manualbot("learn", str(DEMO_CSV), "-o", str(lib_path), "--label", "withdraw", "--columns", "x,y,z")
    lib = PrimitiveLibrary.load(lib_path)
    assert lib.labels == ["approach", "withdraw"]
    assert lib.get("withdraw").n_dims == 3
    # Same label again: a clear error, the library untouched.
    before = lib_path.read_text()
    proc = manualbot("learn", str(DEMO_CSV), "-o", str(lib_path), "--label", "approach", check=False)
    assert proc.returncode == 1 and "already has a primitive 'approach'" in proc.stderr
    assert lib_path.read_text() == before


def test_learn_reports_bad_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n0,1\n0,2\n0.1,3\n")
    proc = manualbot("learn", str(bad), "-o", str(tmp_path / "lib.json"), check=False)
    assert proc.returncode == 1
    assert "InvalidDemonstration" in proc.stderr and "increase strictly" in proc.stderr
    assert "Traceback" not in proc.stderr
    missing = manualbot("learn", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "lib.json"), check=False)
    assert missing.returncode == 1 and "nope.csv" in missing.stderr


def test_demo_runs_the_main_job(tmp_path: Path) -> None:
    proc = manualbot("demo", "--out", str(tmp_path))
    assert "dispensing-water (seed 0): SUCCESS" in proc.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["success"] is True
    dmp = json.loads((tmp_path / "dmp" / "dmp_summary.json").read_text())
    assert dmp["reproduction_rmse"] < 1e-4  # metres
    assert max(dmp["shifted_goal_errors"]) < 1e-4
    assert dmp["goal_change_error"] < 1e-3
    assert dmp["goal_change_peak_acceleration_ratio"] < 1.5
    for key in ("fig_reproduction", "fig_adapted", "fig_goal_change"):
        assert Path(dmp["files"][key]).stat().st_size > 10_000
    lib = PrimitiveLibrary.load(tmp_path / "dmp" / "library.json")
    assert np.isfinite(lib.get("reach").rollout().y).all()


def test_learn_replay_report(tmp_path: Path) -> None:
    from manualbot.learn import learn_and_replay
    from manualbot.reference_motion import reach_demonstration

    reach = reach_demonstration()
    report = learn_and_replay(reach.t, reach.Y, reach.columns, tmp_path, units=reach.units)
    assert report.reproduction_rmse < 1e-4 and report.slow_path_rmse < 1e-4
    assert report.goal_change_peak_acceleration_ratio < 1.5
    assert (tmp_path / "reproduction.csv").read_text().startswith("# units: t [s]")

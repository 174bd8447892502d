"""``manualbot perceive`` on a real frame."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from manualbot.cli import main
from conftest import DATA as DATA_ROOT
from conftest import missing_reason

DATA = DATA_ROOT / "pointclouds"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=missing_reason(DATA))


@needs_data
def test_perceive_json_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "frame.png"
    assert main(["perceive", str(DATA / "mosd_test45.pcd"), "--json", "--plot", str(png), "--vfh"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["voxels"] == 43451 and out["plane_inliers"] == 35515
    assert [c["points"] for c in out["clusters"]] == [4762, 1335, 1118, 711]
    assert len(out["clusters"][0]["vfh"]) == 308
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10000


@needs_data
def test_perceive_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["perceive", str(DATA / "milk_cartoon_all_small_clorox.pcd"), "--threads", "one"]) == 0
    out = capsys.readouterr().out
    assert "66280 voxels" in out and "2517" in out


def test_perceive_bad_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "broken.pcd"
    bad.write_text("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n0 0 0\n")
    assert main(["perceive", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "FileFormatError" in err and "broken.pcd" in err and "SIZE" in err
    assert main(["perceive", str(tmp_path / "missing.pcd")]) == 1

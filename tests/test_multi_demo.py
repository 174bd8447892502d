"""Several demonstrations of one task: DTW alignment of segments, fit_many, weight spread (issue 17 item 3)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from manualbot.dmp import DMP, PrimitiveLibrary
from manualbot.errors import InvalidInput, InvalidParameter
from manualbot.multi_demo import align_segments, dtw_path, learn_library_many
from manualbot.segmentation import segment_data, segment_task
from manualbot.sim.scene import sample_placements
from manualbot.task_folder import load_task
from manualbot.tracking.hand import HandTrajectory, smooth
from manualbot.sim.demonstrator import demo_truth


def _noisy(seed: int, placements: dict[str, tuple[float, float, float]] | None = None, stretch: float = 1.0,
           wobble: float = 0.0) -> HandTrajectory:
    """Scripted water demo + 1 mm tracker noise; optionally slower and unevenly paced."""
    t, truth = demo_truth("dispensing-water", seed=seed, placements=placements)
    rng = np.random.default_rng(seed + 1000)
    mk = [smooth(getattr(truth, m) + rng.normal(0, 1e-3, (len(t), 3)), 5) for m in "BIT"]
    if stretch != 1.0 or wobble:
        tn = np.arange(int(len(t) * stretch)) / 30.0
        u = tn / tn[-1]
        src = t[-1] * (u + wobble * np.sin(2 * np.pi * u))
        mk = [np.column_stack([np.interp(src, t, m[:, c]) for c in range(3)]) for m in mk]
        t = tn
    return HandTrajectory(t, *mk)


def _cut(tr: HandTrajectory, a: int, b: int) -> HandTrajectory:
    return HandTrajectory(tr.t[a:b] - tr.t[a], tr.B[a:b], tr.I[a:b], tr.T[a:b])


@pytest.fixture(scope="module")
def demos() -> list[HandTrajectory]:
    return [_noisy(1), _noisy(2, sample_placements(load_task("dispensing-water"), np.random.default_rng(2))), _noisy(3, stretch=1.3, wobble=0.08)]


def test_dtw_path_recovers_a_known_warp() -> None:
    x = np.linspace(0, 1, 120)
    a = np.sin(6 * x)[:, None]
    warped = x ** 1.5
    b = np.sin(6 * warped)[:, None]
    path, cost = dtw_path(a, b)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (119, 119)
    assert np.all(np.diff(path, axis=0) >= 0)
    # path maps b's frame j to a's frame where x = warped[j]
    err = np.abs(x[path[:, 0]] - warped[path[:, 1]])
    assert np.median(err) < 0.02 and cost < 0.05
    with pytest.raises(InvalidInput):
        dtw_path(np.zeros((3, 2)), np.zeros((3, 1)))


def test_three_demos_one_library_with_spread(demos: list[HandTrajectory], tmp_path: Path) -> None:
    segs = [segment_task(d) for d in demos]
    lib = learn_library_many(demos, segs)
    ref = [s.label for s in segs[0].segments]
    assert [lib.meta(k)["label"] for k in lib.labels] == ref
    for k, name in enumerate(lib.labels):
        meta = lib.meta(name)
        assert meta["n_demos"] == 3
        var = np.array(meta["weight_var"])
        assert var.shape == (50, 8) and np.all(var >= 0) and var[:, :3].max() > 0
        # the slow, unevenly paced third demo is matched to the same step, not by position in the list
        d3 = meta["demos"][2]
        seg3 = segs[2].segments
        assert any(s.start == d3["start"] and s.label == meta["label"] for s in seg3)
        # the joint fit replays the typical movement: between the demonstrations' own
        dmp = lib.get(name)
        partners = [(demos[d["demo"]], d) for d in meta["demos"]]
        ends = np.array([tr.as_8d()[d["end"], :3] for tr, d in partners])
        roll = dmp.rollout()
        assert np.linalg.norm(roll.y[-1, :3] - ends.mean(axis=0)) < 0.01
        assert np.array(meta["weight_mean"]).shape == dmp.weights.shape
    path = lib.save(tmp_path / "lib.json")
    back = PrimitiveLibrary.load(path)
    assert back.meta(back.labels[0])["weight_var"] == lib.meta(lib.labels[0])["weight_var"]


def test_a_demo_that_lacks_steps_matches_the_rest(demos: list[HandTrajectory]) -> None:
    full = _noisy(4)
    truth = demo_truth("dispensing-water", seed=4)[1].segments
    after_first_place = truth[5]["end"] + 4  # starts after the cup was placed
    before_last_pick = truth[9]["start"] - 4  # ends before the cup is picked again
    parts = [demos[0], _cut(full, after_first_place, len(full)), _cut(full, 0, before_last_pick)]
    al = align_segments(parts)
    labels = [s.label for s in al.segments[0]]
    late = [m[1] for m in al.matches]
    early = [m[2] for m in al.matches]
    assert all(m is None for m in late[:6]) and all(m is not None for m in late[6:])
    assert all(m is not None for m in early[:9]) and all(m is None for m in early[9:])
    for i in range(6, 12):
        assert late[i].label == labels[i]
    lib = learn_library_many(parts, reference=0)
    assert [lib.meta(k)["n_demos"] for k in lib.labels] == [2] * 6 + [3] * 3 + [2] * 3


def test_cli_segment_several_csvs(demos: list[HandTrajectory], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from manualbot.cli import main

    csvs = [str(d.to_csv(tmp_path / f"d{k}.csv")) for k, d in enumerate(demos)]
    assert main(["segment", *csvs, "--save-library", str(tmp_path / "lib.json")]) == 0
    lib = PrimitiveLibrary.load(tmp_path / "lib.json")
    assert len(lib) == 12 and all(lib.meta(k)["n_demos"] == 3 for k in lib.labels)
    capsys.readouterr()
    assert main(["segment", *csvs, "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)) == 3


def test_bad_calls(demos: list[HandTrajectory]) -> None:
    with pytest.raises(InvalidParameter):
        align_segments([])
    with pytest.raises(InvalidParameter):
        align_segments(demos, reference=5)
    with pytest.raises(InvalidInput):
        align_segments(demos, [segment_task(demos[0])])
    assert isinstance(DMP(8).fit(*segment_data(demos[0], segment_task(demos[0]).segments[0])), DMP)

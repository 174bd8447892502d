"""The human-like demonstrator (sim/human_motion.py) in a layout of its own, and a learner that
sees only the recording.

The motion tests run on the demonstrator's ground truth (no rendering); one rendered,
human-like demonstration of the door task is tracked, segmented and learned from — in a fresh
process where the simulator cannot be imported and the task's demonstration script and
placements are gone.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import manualbot.sim  # noqa: F401  (picks the headless GL back end before mujoco loads)

pytest.importorskip("mujoco")

from manualbot.errors import InvalidParameter  # noqa: E402
from manualbot.sim.demonstrator import demo_truth, render_demo  # noqa: E402
from manualbot.sim.human_motion import HumanMotion, HumanStyle, bell_profile  # noqa: E402
from manualbot.sim.trials import HumanDemo, demo_placements, trial_placements  # noqa: E402
from manualbot.task_folder import load_task  # noqa: E402
from manualbot.tracking.hand import savgol  # noqa: E402
from manualbot.tracking.recording import Demonstration  # noqa: E402

FPS = 30.0
SEEDS = range(6)
ARRIVING = ("reach", "transport")


def _speed(t: np.ndarray, B: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.gradient(B, t, axis=0), axis=1)


def _min_jerk_distance(v: np.ndarray) -> float:
    """RMS difference of a move's speed profile (normalised to its peak) from minimum jerk's."""
    tau = (np.arange(len(v)) + 0.5) / len(v)
    mj = tau**2 * (1 - tau) ** 2
    return float(np.sqrt(np.mean((v / v.max() - mj / mj.max()) ** 2)))


def _quiet(style: HumanStyle) -> HumanStyle:
    """The same person without tremor (the same random draws: only the tremor's size is zero)."""
    return replace(style, tremor=0.0)


def test_styles_are_drawn_per_seed_within_human_ranges_and_checked() -> None:
    styles = [HumanStyle.draw(s) for s in range(30)]
    assert len({(s.speed, s.peak_time, s.curvature) for s in styles}) == 30
    assert all(0.001 <= s.tremor <= 0.002 and 0.30 <= s.peak_time <= 0.45 and s.tremor_band == (8.0, 12.0) for s in styles)
    assert {s.bend_side for s in styles} == {-1.0, 1.0}
    assert HumanStyle.draw(7) == HumanStyle.draw(7)
    with pytest.raises(InvalidParameter, match="HumanStyle.tremor"):
        HumanStyle(seed=0, tremor=0.02)
    with pytest.raises(InvalidParameter, match="bend_side"):
        HumanStyle(seed=0, bend_side=0.5)
    with pytest.raises(InvalidParameter, match="tremor_band"):
        HumanStyle(seed=0, tremor_band=(12.0, 8.0))
    with pytest.raises(InvalidParameter, match="HumanDemo"):
        HumanDemo(appliance_shift_m=1.0)


def test_a_move_is_bent_overshoots_turns_the_wrist_and_still_arrives() -> None:
    style = HumanStyle(seed=3, curvature=0.1, lift=0.0, overshoot=0.006, wrist_roll=0.3, peak_time=0.35)
    motion = HumanMotion(style, 1 / FPS)
    B0, B1 = np.array([0.5, 0.0, 0.2]), np.array([0.8, 0.0, 0.2])
    k = 40
    s = bell_profile(k, 0.35)
    B = B0 + (B1 - B0) * s[:, None]
    R = np.repeat(np.eye(3)[None], k, axis=0)
    Bh, Rh = motion.shape("reach", B0, B, R, s)
    assert np.allclose(Bh[-1], B1) and np.allclose(Rh[-1], np.eye(3), atol=1e-12)
    lateral = np.abs(Bh[:, 1])
    assert 0.6 * 0.1 * 0.3 - 1e-9 <= lateral.max() <= 1.3 * 0.1 * 0.3 + 1e-9  # a bulge of 6-13 % of the 0.3 m move
    assert 0.7 * 0.006 - 1e-6 <= Bh[:, 0].max() - B1[0] <= 1.3 * 0.006 + 1e-6  # passes the target, comes back
    roll = np.abs(np.arctan2(Rh[:, 1, 0], Rh[:, 0, 0]))
    assert 0.5 * 0.3 - 1e-9 <= roll.max() <= 0.3 + 1e-9 and roll[-1] < 1e-9
    # the speed profile: an early peak and a long tail, unlike minimum jerk
    v = np.diff(np.concatenate([[0.0], s]))
    assert 0.25 <= np.argmax(v) / k <= 0.45 and _min_jerk_distance(v) > 0.1
    # a hesitation slows the move down mid-way
    vh = np.diff(np.concatenate([[0.0], bell_profile(k, 0.35, (0.55, 0.4))]))
    i = int(0.55 * k)
    assert vh[i] < 0.7 * v[i] * vh.sum() / v.sum()
    # a part being driven (a door's handle) keeps its path
    assert motion.shape("transport", B0, B, R, s, free=False)[0] is B


def test_the_human_style_has_tremor_uneven_speed_pauses_and_differs_per_seed() -> None:
    scripted_t, scripted = demo_truth("dispensing-water", seed=0)
    mj_scripted = [_min_jerk_distance(_speed(scripted_t, scripted.B)[s["start"]:s["end"] + 1])
                   for s in scripted.segments if s["label"] in ARRIVING]
    assert np.mean(mj_scripted) < 0.07  # the test tells minimum jerk apart
    resid = scripted.B - savgol(scripted.B, 9, 2)
    assert math.sqrt(np.mean(np.sum(resid**2, axis=1))) < 2e-4  # the script does not tremble
    peaks, mj_human, hesitations, paths = [], [], 0, []
    rest_lengths = set()
    for seed in SEEDS:
        style = HumanStyle.draw(seed)
        t, g = demo_truth("dispensing-water", seed=0, style=style)
        # tremor: what a 0.3 s smoother leaves, 1-2 mm RMS, with its power in 8-12 Hz
        r = g.B - savgol(g.B, 9, 2)
        rms = math.sqrt(np.mean(np.sum(r**2, axis=1)))
        assert 0.8 * style.tremor <= rms <= 1.2 * style.tremor and 0.0009 <= rms <= 0.0022, (seed, rms)
        f = np.fft.rfftfreq(len(r), 1 / FPS)
        P = np.sum(np.abs(np.fft.rfft(r * np.hanning(len(r))[:, None], axis=0)) ** 2, axis=1)
        assert P[(f >= 7.5) & (f <= 12.5)].sum() > 0.9 * P[f > 1.0].sum()
        # speed: no minimum jerk; pauses and hesitations (on the tremor-free hand)
        tq, gq = demo_truth("dispensing-water", seed=0, style=_quiet(style))
        assert [s["label"] for s in gq.segments] == [s["label"] for s in scripted.segments]
        v = _speed(tq, gq.B)
        for s in gq.segments:
            if s["label"] in ARRIVING:
                vs = v[s["start"]:s["end"] + 1]
                peaks.append(np.argmax(vs) / (len(vs) - 1))
                mj_human.append(_min_jerk_distance(vs))
                inner = [i for i in range(1, len(vs) - 1) if vs[i] <= vs[i - 1] and vs[i] <= vs[i + 1]
                         and vs[i] < 0.8 * min(vs[:i].max(), vs[i:].max())]
                hesitations += bool(inner)
        still = v < 0.01
        edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(int), [0]])))
        rests = [b - a for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a >= 4]
        assert len(rests) >= 8, (seed, rests)  # the hand comes to rest between the moves
        rest_lengths.update(rests)
        paths.append(gq.B)
    assert np.median(peaks) < 0.45 and np.mean(mj_human) > 2 * np.mean(mj_scripted)
    assert hesitations >= 3
    assert len(rest_lengths) > 10  # rests last differently per person and per pause
    n = min(len(p) for p in paths)
    assert min(np.abs(a[:n] - b[:n]).max() for i, a in enumerate(paths) for b in paths[i + 1:]) > 0.01


def test_the_demonstrators_layout_is_its_own() -> None:
    spec = load_task("dispensing-water")
    for seed in range(5):
        demo = demo_placements(spec, seed, 0.03, 5.0)
        robot = trial_placements(spec, seed)
        assert np.linalg.norm(np.subtract(demo["cup"][:2], robot["cup"][:2])) > 1e-3
        for name, a in spec.appliances.items():
            # drawn within the folder's range (at least the 3 cm / 5 deg shift), not where the robot works
            dx = np.abs(np.subtract(demo[name][:2], a.placement.xy)).max()
            assert 0 < dx <= max(a.placement.xy_range, 0.03) + 1e-9
            assert abs(demo[name][2] - a.placement.yaw) <= max(a.placement.yaw_range, math.radians(5.0)) + 1e-9
            assert demo[name] != robot[name]
    # an appliance the folder gives no range is moved by the shift alone
    fixed = replace(spec, appliances={n: replace(a, placement=replace(
        a.placement, xy_range=0.0, yaw_range=0.0)) for n, a in spec.appliances.items()})
    still = demo_placements(fixed, 1)
    assert all(still[n][:2] == a.placement.xy for n, a in fixed.appliances.items())
    assert demo_placements(fixed, 1) == still and demo_placements(fixed, 2) != still
    moved = demo_placements(fixed, 1, 0.03, 5.0)
    assert all(0 < np.abs(np.subtract(moved[n][:2], a.placement.xy)).max() <= 0.03 for n, a in fixed.appliances.items())


_CHILD = textwrap.dedent("""
    import importlib.abc, json, sys
    from dataclasses import replace

    class NoSimulator(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name in ("manualbot.sim", "manualbot.gl", "mujoco") or name.startswith(("manualbot.sim.", "mujoco.")):
                raise ImportError("the learner may not import " + name)
            return None

    sys.meta_path.insert(0, NoSimulator())
    from manualbot.execute.learning import learn
    from manualbot.task_folder import load_task
    from manualbot.tracking.formats import load_recording

    spec = load_task(sys.argv[1])
    # no demonstration script, and nothing stands where the folder says
    moved = lambda p: replace(p, xy=(p.xy[0] + 0.5, p.xy[1] - 0.5), yaw=p.yaw + 1.0)
    spec = replace(spec, demonstration=(),
                   appliances={n: replace(a, placement=moved(a.placement)) for n, a in spec.appliances.items()},
                   objects={n: replace(o, placement=moved(o.placement)) for n, o in spec.objects.items()})
    demo = load_recording(sys.argv[2])
    k = learn(spec, seed=0, recording=demo)
    print(json.dumps({"failure": k.failure, "truth": demo.truth is not None, "meta": sorted(demo.meta),
                      "sim_modules": sorted(m for m in sys.modules if m.startswith(("manualbot.sim", "mujoco"))),
                      "segments": [s.label for s in k.segmentation.segments] if k.segmentation else [],
                      "dmps": {n: k.library.get(n).weights.tolist() for n in k.library.labels} if k.library else {}}))
""")


@pytest.fixture(scope="module")
def human_door_demo() -> Demonstration:
    spec = load_task("open-microwave-door")
    h = HumanDemo()
    layout = demo_placements(spec, 1, h.appliance_shift_m, h.appliance_yaw_deg)
    return render_demo(spec, seed=1, placements=layout, style=HumanStyle.draw(1))


def test_the_glove_tracker_tracks_the_human_like_hand(human_door_demo: Demonstration) -> None:
    from manualbot.segmentation import segment_task
    from manualbot.tracking import GloveTracker

    d = human_door_demo
    assert d.meta["style"] == HumanStyle.draw(1).to_dict()
    traj = GloveTracker(d.intrinsics, d.T_robot_camera).track(d)
    assert traj.valid.mean() > 0.99
    err = np.linalg.norm(traj.B - d.truth.B, axis=1)
    # the tracker smooths over 5 frames (1/6 s): most of the 8-12 Hz tremor is smoothed away
    assert np.median(err) < 0.0025 and np.percentile(err, 95) < 0.005
    seg = segment_task(traj)
    assert [s.label for s in seg.segments] == [s["label"] for s in d.truth.segments]


def test_learning_sees_only_the_recording(human_door_demo: Demonstration, tmp_path: Path) -> None:
    """A fresh process that cannot import the simulator learns from the saved recording (no
    truth, no meta) with the task's demonstration script and placements removed — the same DMPs
    as learning in this process from the full recording: nothing but the frames, intrinsics and
    camera pose was used. And the demonstrator's layout was not the robot's."""
    pytest.importorskip("spacy")
    from manualbot.execute.learning import learn

    d = human_door_demo
    spec = load_task("open-microwave-door")
    assert d.meta["placements"] != {k: list(v) for k, v in trial_placements(spec, 1).items()}
    bare = Demonstration(d.rgb, d.depth, d.t, d.intrinsics, d.T_robot_camera)
    bare.save(tmp_path / "recording")
    env = dict(os.environ, PYTHONPATH=str(Path(manualbot.sim.__file__).parents[2]))
    out = subprocess.run([sys.executable, "-c", _CHILD, str(spec.folder), str(tmp_path / "recording")],
                         capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    child = json.loads(out.stdout.strip().splitlines()[-1])
    assert child["failure"] == "" and child["sim_modules"] == [] and not child["truth"]
    assert not {"style", "placements", "task", "seed"} & set(child["meta"])
    k = learn(spec, seed=0, recording=d)
    assert child["segments"] == [s.label for s in k.segmentation.segments] == [s["label"] for s in d.truth.segments]
    assert sorted(child["dmps"]) == sorted(k.library.labels)
    for name, w in child["dmps"].items():
        assert np.allclose(w, k.library.get(name).weights, rtol=0, atol=1e-9), name


def test_synth_demo_renders_the_human_like_demonstrator_from_the_command_line(tmp_path: Path, capsys) -> None:
    from manualbot.cli import main
    from manualbot.tracking.formats import load_recording

    out = tmp_path / "human.npz"
    assert main(["synth-demo", "open-microwave-door", "-o", str(out), "--frames", "3", "--seed", "4", "--human-demo",
                 "--demo-appliance-shift", "0.05", "--json"]) == 0
    capsys.readouterr()
    d = load_recording(out)
    assert len(d) == 3 and d.meta["style"] == HumanStyle.draw(4).to_dict()
    spec = load_task("open-microwave-door")
    assert d.meta["placements"] == {k: list(v) for k, v in demo_placements(spec, 4, 0.05, 5.0 * 0.05 / 0.03).items()}
    with pytest.raises(SystemExit):
        main(["synth-demo", "open-microwave-door", "-o", str(out), "--human-demo", "--demo-appliance-shift", "0.5"])

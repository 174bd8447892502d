"""Learning a task from several demonstrations in run/eval (issue 17: ``--demos N``, ``--demo`` repeated).

The fast tests check the majority vote over label sequences and the pairing of segments; the
rendered one learns from two human-like demonstrations of the door task, each in its own layout,
plus a cut-short third one whose label sequence disagrees, and runs the task with what it learned.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import manualbot.sim  # noqa: F401  (picks the headless GL back end before mujoco loads)

pytest.importorskip("mujoco")

from manualbot.errors import InvalidInput, InvalidParameter  # noqa: E402
from manualbot.execute.demo_scene import perceive_demonstration, segment_target  # noqa: E402
from manualbot.execute.motions import segment_in_frame  # noqa: E402
from manualbot.multi_demo import agreeing_demonstrations, continuous_orientations, group_agreeing, label_sequence  # noqa: E402
from manualbot.segmentation import Segment, segment_data  # noqa: E402
from manualbot.sim.trials import (  # noqa: E402
    HumanDemo, demonstration_count, demonstration_seed, rendered_demonstration, run_task,
)
from manualbot.task_folder import load_task  # noqa: E402
from manualbot.tracking.hand import HandTrajectory, axis_angle_to_matrix, quaternion_to_axis_angle  # noqa: E402
from manualbot.tracking.recording import Demonstration  # noqa: E402

TASK = "open-microwave-door"


def _segs(*labels: str) -> list[Segment]:
    return [Segment(lab, 10 * i, 10 * i + 9, "open") for i, lab in enumerate(labels)]


def _hand(n: int, lost: slice | None = None) -> HandTrajectory:
    t = np.arange(n) / 30.0
    B = np.column_stack([np.linspace(0.5, 0.7, n), np.zeros(n), np.full(n, 0.9)])
    if lost is not None:
        B[lost] = np.nan
    return HandTrajectory(t, B, B + [0.0, 0.02, 0.0], B + [0.0, -0.02, 0.0])


def test_the_majority_label_sequence_is_learned_from_and_the_rest_named() -> None:
    a, b = _segs("reach", "grasp", "transport"), _segs("reach", "transport")
    keep, others = agreeing_demonstrations([a, b, a])
    assert keep == [0, 2] and list(others) == [1] and others[1] == "reach:open transport:open"
    assert agreeing_demonstrations([b, a])[0] == [0]  # a tie goes to the sequence seen first
    assert label_sequence(a) == ("reach:open", "grasp:open", "transport:open")
    with pytest.raises(InvalidParameter):
        agreeing_demonstrations([])


def test_agreeing_segments_are_paired_by_position_without_lost_ones() -> None:
    segs = _segs("reach", "grasp", "transport")
    hands = [_hand(30), _hand(30, lost=slice(12, 15)), _hand(30)]
    groups, notes = group_agreeing(hands, [segs, segs, segs], [0, 1, 2])
    assert [len(g.members) for g in groups] == [3, 2, 3]
    assert [d for d, _ in groups[1].members] == [0, 2] and notes == ["demo 1 grasp frames 10-19 (hand lost in it)"]
    with pytest.raises(InvalidInput):
        group_agreeing(hands, [segs, segs[:2], segs], [0, 1])


def _about_z(angles: np.ndarray) -> np.ndarray:
    """(N, 8) states turning about z by ``angles``, written as axis-angle in [0, pi] (it flips at pi)."""
    axis, angle = quaternion_to_axis_angle(np.column_stack([np.cos(angles / 2), np.zeros((len(angles), 2)), np.sin(angles / 2)]))
    return np.column_stack([np.zeros((len(angles), 3)), axis, angle, np.full(len(angles), 0.05)])


def test_orientations_are_put_on_one_side_before_averaging() -> None:
    a = _about_z(np.linspace(2.9, 3.4, 30))  # passes pi: the axis flips to -z half way
    b = _about_z(np.linspace(3.2, 3.5, 30))  # starts past pi: -z all along
    assert a[0, 5] > 0 > a[-1, 5] and b[0, 5] < 0
    ca, cb = continuous_orientations([a, b])
    for before, after in ((a, ca), (b, cb)):
        R0, R1 = axis_angle_to_matrix(before[:, 3:6], before[:, 6]), axis_angle_to_matrix(after[:, 3:6], after[:, 6])
        assert np.allclose(R0, R1, atol=1e-9)  # the same rotations
    assert np.allclose(ca[:, 3:6], [0, 0, 1]) and np.allclose(cb[:, 3:6], [0, 0, 1])
    assert np.allclose(ca[:, 6], np.linspace(2.9, 3.4, 30)) and np.allclose(cb[:, 6], np.linspace(3.2, 3.5, 30))
    assert np.array_equal(ca[:, [0, 1, 2, 7]], a[:, [0, 1, 2, 7]])


def test_demonstration_counts_and_seeds() -> None:
    assert demonstration_count(0, None) == 1 and demonstration_count(0, 3) == 3 and demonstration_count(2, None) == 2
    assert demonstration_count(2, 2) == 2
    with pytest.raises(InvalidParameter):
        demonstration_count(2, 3)  # two recordings cannot be three demonstrations
    with pytest.raises(InvalidParameter):
        demonstration_count(0, 0)
    assert demonstration_seed(7, 0) == 7  # one demonstration is what it always was
    seeds = {demonstration_seed(7, i) for i in range(5)}
    assert len(seeds) == 5 and all(0 <= s < 2**63 for s in seeds)


def _cut(d: Demonstration, fraction: float) -> Demonstration:
    n = int(len(d) * fraction)
    return Demonstration(d.rgb[:n], d.depth[:n], d.t[:n], d.intrinsics, d.T_robot_camera)


@pytest.fixture(scope="module")
def human_demos() -> list[Demonstration]:
    demos = rendered_demonstration(load_task(TASK), 5, [], human=HumanDemo(0.06, 10.0), count=2)  # layouts well apart
    assert demos is not None
    return demos


def test_learning_from_several_demonstrations_fits_every_motion_on_all(human_demos: list[Demonstration]) -> None:
    pytest.importorskip("spacy")
    from manualbot.execute.learning import learn

    spec = load_task(TASK)
    d0, d1 = human_demos
    assert d0.meta["placements"] != d1.meta["placements"] and d0.meta["style"] != d1.meta["style"]
    k = learn(spec, seed=0, recording=[d0, d1, _cut(d0, 0.5)])
    assert k.ok, k.failure
    assert k.agreeing == [0, 1] and len(k.hands) == 3
    seg = next(s for s in k.stages if s.name == "segmentation")
    assert "left out (label sequence differs from the majority's): demo 2:" in seg.source
    lib = k.library
    assert lib is not None and len(lib) == len(k.groups) > 0
    spread = []
    for name, g in zip(lib.labels, k.groups, strict=True):
        meta = lib.meta(name)
        assert meta["n_demos"] == 2 and [x["demo"] for x in meta["demos"]] == [0, 1]
        assert meta["frame_demos"] == [0, 1], name
        spread.append(float(np.max(meta["frame_weight_var"])))
        assert np.array(meta["weight_var"]).shape == lib.get(name).weights.shape
    assert min(spread) > 0.0  # two people, two motions: every primitive has a spread
    # each demonstration's segment is expressed in the frame of its target in ITS scene: the
    # reaches to the part the hand acts on end elsewhere in the world (two layouts) but at the
    # same place in their own frames, and the motion's goal is the mean of those
    reach = next(m for m in k.motions_in_order() if m.label.endswith("reach") and m.frame.kind == "part")
    g = k.groups[lib.labels.index(reach.label)]
    ends_world, ends_own = [], []
    for d, s in g.members:
        cands, _ = perceive_demonstration(spec, [d0, d1][d], k.object_models)
        Y = segment_data(k.hands[d], s)[1]
        frame = segment_target(s, 0.5 * (k.hands[d].I + k.hands[d].T), cands)
        assert (frame.kind, frame.name) == (reach.frame.kind, reach.frame.name)
        ends_world.append(Y[-1, :3])
        ends_own.append(segment_in_frame(Y, frame)[-1, :3])
    shift = float(np.linalg.norm(ends_world[0] - ends_world[1]))
    assert shift > 0.01, "the two layouts should put the part apart"
    print(f"world shift {shift * 1000:.1f} mm, own-frame {np.linalg.norm(ends_own[0] - ends_own[1]) * 1000:.1f} mm")
    assert np.linalg.norm(ends_own[0] - ends_own[1]) < 0.5 * shift
    assert np.allclose(reach.dmp.goal[:3], np.mean(ends_own, axis=0), atol=1e-3)


def test_a_run_learns_from_several_recordings_and_succeeds(human_demos: list[Demonstration], tmp_path: Path) -> None:
    pytest.importorskip("spacy")
    res = run_task(TASK, seed=1, recording=human_demos)
    assert res.success, res.failure
    assert "2 demonstrations" in res.sources["motion"]
    learning = next(s for s in res.stages if s.name == "learning")
    assert "demonstrations per DMP: 2" in learning.source
    with pytest.raises(InvalidParameter):
        run_task(TASK, seed=1, recording=human_demos, demos=3)


def test_eval_learns_from_recordings_given_with_repeated_demo(human_demos: list[Demonstration], tmp_path: Path,
                                                              capsys) -> None:
    import json

    from manualbot.cli import main

    paths = [str(d.save(tmp_path / f"take{i}")) for i, d in enumerate(human_demos)]
    capsys.readouterr()
    rc = main(["eval", TASK, "--trials", "1", "--jobs", "1", "--demo", paths[0], "--demo", paths[1], "--json", "--min-rate", "0"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["trials"] == 1
    stages = {s["stage"]: s for s in out["learning"]}
    assert "tracking" in stages and "2 demonstrations" in stages["tracking"]["source"]
    assert "learned from demonstrations [0, 1]" in stages["segmentation"]["source"]


def test_cli_takes_demos_and_repeated_demo(capsys, tmp_path: Path) -> None:
    from manualbot.cli import build_parser, main

    args = build_parser().parse_args(["run", TASK, "--demo", "a", "--demo", "b", "--demos", "2"])
    assert args.demo == [Path("a"), Path("b")] and args.demos == 2
    args = build_parser().parse_args(["eval", TASK, "--human-demo", "--demos", "3"])
    assert args.demo is None and args.demos == 3 and args.human_demo
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", TASK, "--demos", "0"])
    capsys.readouterr()
    assert main(["eval", TASK, "--trials", "1", "--demos", "3", "--demo", str(tmp_path / "a"), "--demo", str(tmp_path / "b")]) == 1
    assert "2 recordings were given but demos=3" in capsys.readouterr().err
    assert main(["eval", "--all", "--demos", "2"]) == 1
    assert "--demo/--demos are for one task" in capsys.readouterr().err

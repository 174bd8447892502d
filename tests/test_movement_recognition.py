"""Movement recognition by DMP weights (thesis 3.2.2.3, issue 17 item 4).

The library is learned from one noisy demonstration of each synthetic task (seed 0); known
movements are the true segments of 20 other demonstrations per task (half of the water ones with
the cup displaced, new layout), unseen movements are loops, waves, zigzags, shakes and spirals
the library never saw. Seeds differ from the ones the default threshold was chosen on.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from manualbot.dmp import PrimitiveLibrary
from manualbot.errors import InvalidDemonstration, InvalidInput, InvalidParameter
from manualbot.movement_recognition import MovementRecognizer, RecognitionConfig, movement_features
from manualbot.segmentation import Segment, learn_library
from manualbot.sim.scene import sample_placements
from manualbot.task_folder import load_task
from manualbot.tracking.hand import HandTrajectory, smooth
from manualbot.sim.demonstrator import demo_truth

TASKS = ("dispensing-water", "open-microwave-door")


def _noisy(task: str, seed: int, placements: dict[str, tuple[float, float, float]] | None = None,
           sigma: float = 1e-3) -> tuple[HandTrajectory, list[Segment]]:
    t, truth = demo_truth(task, seed=seed, placements=placements)
    rng = np.random.default_rng(seed + 1000)
    mk = [smooth(getattr(truth, m) + rng.normal(0, sigma, (len(t), 3)), 5) for m in "BIT"]
    return HandTrajectory(t, *mk), [Segment(s["label"], s["start"], s["end"]) for s in truth.segments]


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def unseen_movement(kind: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A movement no demonstration holds: 1-3 s, 5-30 cm, any orientation, 1 mm tracker noise."""
    n = int(rng.uniform(1.0, 3.0) * 30)
    t = np.arange(n) / 30.0
    u = t / t[-1]
    s = u ** 3 * (10 - 15 * u + 6 * u * u)
    shapes = {
        "circle": [np.cos(2 * np.pi * s) - 1, np.sin(2 * np.pi * s), 0 * s],
        "figure8": [np.sin(2 * np.pi * s), np.sin(4 * np.pi * s) / 2, 0 * s],
        "wave": [s, 0.3 * np.sin(6 * np.pi * s), 0 * s],
        "zigzag": [s, 0.3 * (2 * np.abs((3 * s) % 1 - 0.5) - 0.5), 0 * s],
        "shake": [0.3 * np.sin(8 * np.pi * s) * np.sin(np.pi * s), 0 * s, 0 * s],
        "spiral": [s * np.cos(4 * np.pi * s), s * np.sin(4 * np.pi * s), s],
    }
    P = rng.uniform(0.05, 0.3) * np.column_stack(shapes[kind]) @ _rotation(rng).T
    P = smooth(P + rng.normal(0, 1e-3, P.shape), 5)
    L = smooth((0.06 + rng.normal(0, 1e-3, n))[:, None], 5)[:, 0]
    return t, np.column_stack([P, L])


@pytest.fixture(scope="module")
def library() -> PrimitiveLibrary:
    lib = PrimitiveLibrary()
    for task in TASKS:
        traj, segs = _noisy(task, 0)
        for prim in learn_library(traj, segs):
            lib.add(f"{task}/{prim.label}", prim.dmp, prim.meta)
    return lib


@pytest.fixture(scope="module")
def recognizer(library: PrimitiveLibrary) -> MovementRecognizer:
    return MovementRecognizer.from_library(library)


def test_known_movements_recognized(recognizer: MovementRecognizer) -> None:
    right = total = 0
    for task in TASKS:
        for seed in range(21, 41):
            cup = sample_placements(load_task(task), np.random.default_rng(seed)) if task == TASKS[0] and seed % 2 else None
            traj, segs = _noisy(task, seed, cup)
            for seg, r in zip(segs, recognizer.recognize_segments(traj, segs), strict=True):
                right += r.label == seg.label
                total += 1
    assert total == 20 * (12 + 5)
    assert right / total >= 0.95, f"accuracy {right / total:.3f}"


def test_unseen_movements_rejected(recognizer: MovementRecognizer) -> None:
    rng = np.random.default_rng(17)
    results = [recognizer.recognize(*unseen_movement(kind, rng))
               for kind in ("circle", "figure8", "wave", "zigzag", "shake", "spiral") for _ in range(20)]
    rate = np.mean([r.is_new for r in results])
    assert rate >= 0.90, f"rejection {rate:.3f}"
    # the threshold decides: a lax one takes them for known movements
    lax = MovementRecognizer(recognizer.signatures, RecognitionConfig(threshold=100.0))
    assert not any(lax.recognize(*unseen_movement("circle", rng)).is_new for _ in range(5))


def test_features_ignore_duration_amplitude_and_offset() -> None:
    t = np.linspace(0, 1.2, 37)
    u = t / t[-1]
    s = u ** 3 * (10 - 15 * u + 6 * u * u)
    Y = np.column_stack([0.2 * s, 0.05 * np.sin(np.pi * s), 0 * s, 0.06 - 0.02 * s])
    f = movement_features(t, Y)
    rms = float(np.sqrt(np.mean(f ** 2)))
    # larger and elsewhere: the same weights
    assert np.sqrt(np.mean((f - movement_features(t, 1.7 * Y + 0.3)) ** 2)) < 1e-6 * rms
    # another camera rate (90 Hz): nearly the same weights (the smoothing window is in seconds)
    t90 = np.linspace(0, 1.2, 109)
    fast = movement_features(t90, np.column_stack([np.interp(t90, t, Y[:, j]) for j in range(4)]))
    assert np.sqrt(np.mean((f - fast) ** 2)) < 0.02 * rms
    # another direction is another movement; twice as slow is far nearer than that
    other = movement_features(t, Y[:, [1, 0, 2, 3]])
    t2 = np.linspace(0, 2.4, 73)
    slow = movement_features(t2, np.column_stack([np.interp(t2 / 2, t, Y[:, j]) for j in range(4)]))
    assert np.sqrt(np.mean((f - other) ** 2)) > 3 * np.sqrt(np.mean((f - slow) ** 2))


def test_bad_input_and_config() -> None:
    with pytest.raises(InvalidParameter):
        RecognitionConfig(n_basis=1)
    with pytest.raises(InvalidParameter):
        RecognitionConfig(threshold=float("nan"))
    with pytest.raises(InvalidDemonstration):
        movement_features(np.arange(3.0), np.zeros((3, 4)))
    with pytest.raises(InvalidInput):
        movement_features(np.arange(5.0), np.zeros((4, 4)))
    with pytest.raises(InvalidInput):
        MovementRecognizer.from_library(PrimitiveLibrary())


def test_cli_segment_labels_by_recognition(library: PrimitiveLibrary, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from manualbot.cli import main

    library.save(tmp_path / "lib.json")
    traj, _ = _noisy("dispensing-water", 5)
    traj.to_csv(tmp_path / "hand.csv")
    assert main(["segment", str(tmp_path / "hand.csv"), "--json", "--library", str(tmp_path / "lib.json")]) == 0
    out = json.loads(capsys.readouterr().out)
    labels = [s["label"] for s in out["segments"]]
    recognized = [r["label"] for r in out["recognized"]]
    assert len(recognized) == len(labels) and np.mean([a == b for a, b in zip(labels, recognized)]) >= 0.9
    assert main(["segment", str(tmp_path / "hand.csv"), "--library", str(tmp_path / "lib.json"), "--threshold", "0.01"]) == 0
    assert "NEW" in capsys.readouterr().out

"""Mutation fuzz of the recording loaders (issue 16): a damaged folder header, NPZ or ROS bag
gives a manualbot error or a demonstration, never a raw exception (bounded case count here;
`python tests/test_tracking_fuzz.py N` runs N cases per format)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from manualbot.errors import ManualbotError
from manualbot.tracking import Demonstration, Intrinsics
from manualbot.tracking.formats import load_recording
from manualbot.tracking.rosbag import write_bag

pytest.importorskip("rosbags")

CASES = 60
ODD_VALUES: list[Any] = [None, -1, 0, 2**63, 1e308, float("nan"), "x", "", [], {}, [[]], [1, "a"], True,
                         "../../etc/passwd", "%s%n", "%999999999d", [0.0] * 3, {"fx": "a"}]


def _small_demo() -> Demonstration:
    rng = np.random.default_rng(0)
    return Demonstration(rng.integers(0, 255, (3, 24, 32, 3), dtype=np.uint8),
                         rng.integers(0, 3000, (3, 24, 32), dtype=np.uint16), np.arange(3) / 30,
                         Intrinsics(30.0, 30.0, 15.5, 11.5, 32, 24), np.eye(4))


def _mutate_bytes(b: bytes, rng: np.random.Generator) -> bytes:
    out = bytearray(b)
    kind = int(rng.integers(0, 4))
    if kind == 0:
        for _ in range(int(rng.integers(1, 10))):
            out[int(rng.integers(0, len(out)))] = int(rng.integers(0, 256))
    elif kind == 1:
        out = out[: int(rng.integers(0, len(out)))]
    elif kind == 2:
        i = int(rng.integers(0, len(out)))
        out[i:i] = os.urandom(int(rng.integers(1, 64)))
    else:  # a length field turned huge, zero or negative
        i = int(rng.integers(0, max(1, len(out) - 8)))
        out[i:i + 4] = [b"\xff\xff\xff\x7f", b"\x00\x00\x00\x00", b"\xff\xff\xff\xff", b"\x00\x00\x00\x80"][int(rng.integers(0, 4))]
    return bytes(out)


def _mutate_json(head: Any, rng: np.random.Generator) -> Any:
    """Replace, drop or nest one value somewhere in the header."""
    if isinstance(head, dict) and head:
        key = list(head)[int(rng.integers(0, len(head)))]
        action = int(rng.integers(0, 4))
        out = dict(head)
        if action == 0:
            del out[key]
        elif action == 1:
            out[key] = ODD_VALUES[int(rng.integers(0, len(ODD_VALUES)))]
        else:
            out[key] = _mutate_json(head[key], rng)
        return out
    if isinstance(head, list) and head:
        out_l = list(head)
        i = int(rng.integers(0, len(head)))
        out_l[i] = ODD_VALUES[int(rng.integers(0, len(ODD_VALUES)))] if rng.random() < 0.5 else _mutate_json(head[i], rng)
        return out_l if rng.random() < 0.8 else out_l[:i]
    return ODD_VALUES[int(rng.integers(0, len(ODD_VALUES)))]


def _check(target: Path) -> None:
    try:
        load_recording(target)
    except (ManualbotError, FileNotFoundError):
        pass


def run(tmp: Path, cases: int, seed: int = 0) -> int:
    rng = np.random.default_rng(seed)
    demo = _small_demo()
    seeds = {suffix: write_bag(demo, tmp / f"seed{suffix}").read_bytes() for suffix in (".bag", ".mcap", ".db3")}
    seeds[".npz"] = demo.save(tmp / "seed.npz").read_bytes()
    folder = demo.save(tmp / "folder")
    head = json.loads((folder / "demo.json").read_text())
    n = 0
    for _ in range(cases):
        for suffix, data in seeds.items():
            target = tmp / f"case{suffix}"
            target.write_bytes(_mutate_bytes(data, rng))
            _check(target)
            n += 1
        text = json.dumps(_mutate_json(head, rng)) if rng.random() < 0.8 else _mutate_bytes(json.dumps(head).encode(), rng).decode("latin-1")
        (folder / "demo.json").write_text(text, encoding="latin-1")
        _check(folder)
        n += 1
    return n


def test_mutated_recordings_give_manualbot_errors(tmp_path: Path) -> None:
    assert run(tmp_path, CASES) == 5 * CASES


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        print(run(Path(tmp), int(sys.argv[1]) if len(sys.argv) > 1 else 2000, seed=int(sys.argv[2]) if len(sys.argv) > 2 else 1), "cases, no raw exception")

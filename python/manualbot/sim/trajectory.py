"""Joint trajectories: the hand-over format between the executor and any robot backend.

A :class:`JointTrajectory` is time stamps (s) and joint angles (rad) for named joints, plus an
optional gripper command (m per finger, 0 = closed). It exports to CSV (header names columns and
units: ``t_s,arm_1_joint_rad,...``) and JSON (``{"joint_names", "t", "q", "gripper"}``) so an
external controller can play it, and loads back from both.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from manualbot.errors import FileFormatError, InvalidInput


@dataclass
class JointTrajectory:
    """Joint-space trajectory.

    Attributes:
        t: (N,) strictly increasing time stamps (s), starting at 0.
        q: (N, n) joint angles (rad).
        joint_names: n names.
        gripper: optional (N,) finger opening command (m per finger), NaN = unchanged.
        label: what produced it (skill name), for reports.
    """

    t: np.ndarray
    q: np.ndarray
    joint_names: tuple[str, ...]
    gripper: np.ndarray | None = None
    label: str = ""

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        self.q = np.asarray(self.q, dtype=float)
        if self.q.ndim != 2 or self.t.ndim != 1 or self.q.shape[0] != self.t.shape[0]:
            raise InvalidInput(f"t (N,) and q (N, n) must agree, got {self.t.shape} and {self.q.shape}")
        if self.q.shape[1] != len(self.joint_names):
            raise InvalidInput(f"q has {self.q.shape[1]} columns but {len(self.joint_names)} joint names")
        if self.t.size == 0 or not np.all(np.isfinite(self.t)) or not np.all(np.isfinite(self.q)):
            raise InvalidInput("trajectory must be non-empty and finite")
        if np.any(np.diff(self.t) <= 0):
            raise InvalidInput("trajectory time stamps must be strictly increasing")
        if self.gripper is not None:
            self.gripper = np.asarray(self.gripper, dtype=float)
            if self.gripper.shape != self.t.shape:
                raise InvalidInput("gripper must have one value per time stamp")

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def sample(self, t: float | np.ndarray) -> np.ndarray:
        """Joint angles at time(s) ``t`` by linear interpolation (clamped at the ends)."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.stack([np.interp(ts, self.t, self.q[:, j]) for j in range(self.q.shape[1])], axis=-1)
        return out[0] if np.ndim(t) == 0 else out

    def velocity(self) -> np.ndarray:
        """(N, n) joint velocities (rad/s) by finite differences."""
        if len(self.t) < 2:
            return np.zeros_like(self.q)
        return np.gradient(self.q, self.t, axis=0)

    @staticmethod
    def concatenate(parts: list[JointTrajectory], label: str = "") -> JointTrajectory:
        """Join trajectories end to end in time (each part re-based after the previous one)."""
        if not parts:
            raise InvalidInput("nothing to concatenate")
        names = parts[0].joint_names
        ts, qs, gs = [], [], []
        offset = 0.0
        for p in parts:
            if p.joint_names != names:
                raise InvalidInput("trajectories have different joints")
            tt = p.t - p.t[0] + offset
            if ts:
                tt = tt + 1e-3
            ts.append(tt)
            qs.append(p.q)
            gs.append(p.gripper if p.gripper is not None else np.full(len(p.t), np.nan))
            offset = float(tt[-1])
        return JointTrajectory(np.concatenate(ts), np.concatenate(qs), names, np.concatenate(gs), label)

    # ---- files --------------------------------------------------------------------------------
    def to_csv(self, path: str | Path) -> Path:
        """Write ``t_s, <joint>_rad..., gripper_m`` with a header row."""
        p = Path(path)
        g = self.gripper if self.gripper is not None else np.full(len(self.t), np.nan)
        with p.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t_s", *[f"{n}_rad" for n in self.joint_names], "gripper_m"])
            for row in np.column_stack([self.t, self.q, g]):
                w.writerow([f"{v:.6f}" if np.isfinite(v) else "" for v in row])
        return p

    @classmethod
    def from_csv(cls, path: str | Path, label: str = "") -> JointTrajectory:
        p = Path(path)
        with p.open(newline="") as fh:
            rows = list(csv.reader(fh))
        if not rows or rows[0][0] != "t_s" or rows[0][-1] != "gripper_m":
            raise FileFormatError(f"{p}: not a manualbot joint-trajectory CSV (header t_s,...,gripper_m)")
        names = tuple(h.removesuffix("_rad") for h in rows[0][1:-1])
        try:
            data = np.array([[float(v) if v != "" else np.nan for v in r] for r in rows[1:]], dtype=float)
        except ValueError as err:
            raise FileFormatError(f"{p}: non-numeric value: {err}") from err
        if data.ndim != 2 or data.shape[1] != len(names) + 2:
            raise FileFormatError(f"{p}: rows do not match the header")
        return cls(data[:, 0], data[:, 1:-1], names, data[:, -1], label)

    def to_json(self, path: str | Path) -> Path:
        p = Path(path)
        g = None if self.gripper is None else [None if not np.isfinite(v) else float(v) for v in self.gripper]
        p.write_text(json.dumps({"format": "manualbot.joint_trajectory/1", "units": {"t": "s", "q": "rad", "gripper": "m"},
                                 "label": self.label, "joint_names": list(self.joint_names), "t": self.t.tolist(),
                                 "q": self.q.tolist(), "gripper": g}))
        return p

    @classmethod
    def from_json(cls, path: str | Path) -> JointTrajectory:
        p = Path(path)
        try:
            d = json.loads(p.read_text())
            g = d.get("gripper")
            grip = None if g is None else np.array([np.nan if v is None else v for v in g], dtype=float)
            return cls(np.array(d["t"]), np.array(d["q"]), tuple(d["joint_names"]), grip, d.get("label", ""))
        except (KeyError, TypeError, ValueError) as err:
            raise FileFormatError(f"{p}: not a manualbot joint-trajectory JSON: {err}") from err


__all__ = ["JointTrajectory"]

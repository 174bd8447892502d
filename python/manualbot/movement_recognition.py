"""Movement recognition by DMP weights (thesis 3.2.2.3): which primitive of a library is a new
segment, or is it a movement the library has never seen?

A segment is described by the weights of a small DMP fitted to its recognition signals (hand
position B and finger distance L, metres), normalised so that only the *shape* counts:

* duration and frame rate: the segment is resampled to ``samples`` points over a unit duration
  (the DMP phase);
* amplitude: the signals are divided by the segment's largest extent (at least
  ``min_amplitude``, so that a hand at rest does not blow its noise up to a full movement);
* position: relative to the first sample (the Pastor DMP is translation invariant anyway);
* noise: then a Savitzky-Golay filter over ``smoothing_time`` seconds before fitting (DMP
  weights are accelerations: unsmoothed tracker noise would dominate them).

Each library primitive is rolled out and described the same way; its *spread* ``s`` is the RMS
weight change that tracker noise of ``noise`` metres causes (estimated from ``noise_copies``
noisy copies). The distance of a segment to a primitive is the RMS weight difference divided by
``sqrt(tolerance**2 + s**2)``: ``tolerance`` admits the variation between demonstrations,
the spread admits small, noise-sensitive movements (a press of a few millimetres). The nearest
primitive labels the segment when its distance is at most ``threshold``; above, the segment is a
new movement (``label`` None).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from manualbot.dmp import DMP, PrimitiveLibrary
from manualbot.errors import InvalidDemonstration, InvalidInput, InvalidParameter
from manualbot.segmentation import Segment, Segmentation
from manualbot.tracking.hand import HandTrajectory, savgol

# thesis 8-D state: x, y, z, axis (3), angle, finger distance -> recognition uses x, y, z, L
EIGHT_D_SIGNALS = (0, 1, 2, 7)


@dataclass(frozen=True)
class RecognitionConfig:
    """Feature and decision parameters (lengths in metres)."""

    n_basis: int = 10
    smoothing_time: float = 0.5  # Savitzky-Golay window [s] (15 frames at 30 Hz); at most the segment
    samples: int = 100
    min_amplitude: float = 0.02
    noise: float = 1e-3  # tracker position noise the spread is estimated for
    noise_copies: int = 8
    spread_factor: float = 1.0  # how many noise spreads a segment may lie off
    tolerance: float = 0.7  # RMS normalised weight difference between demonstrations of one movement
    threshold: float = 2.05  # normalised distance above which a segment is a new movement
    seed: int = 0  # noise copies are reproducible

    def __post_init__(self) -> None:
        if not 2 <= self.n_basis <= 100:
            raise InvalidParameter(f"n_basis must be in 2..100, got {self.n_basis}")
        if not (np.isfinite(self.smoothing_time) and self.smoothing_time >= 0):
            raise InvalidParameter(f"smoothing_time must be >= 0 s, got {self.smoothing_time}")
        if not 10 <= self.samples <= 10_000:
            raise InvalidParameter(f"samples must be in 10..10000, got {self.samples}")
        for name, v in (("min_amplitude", self.min_amplitude), ("tolerance", self.tolerance), ("threshold", self.threshold),
                        ("spread_factor", self.spread_factor)):
            if not (np.isfinite(v) and v > 0):
                raise InvalidParameter(f"{name} must be a positive number, got {v}")
        if not (np.isfinite(self.noise) and self.noise >= 0) or not 1 <= self.noise_copies <= 100:
            raise InvalidParameter("noise must be >= 0 and noise_copies in 1..100")


@dataclass(frozen=True)
class Recognition:
    """The answer for one segment: ``label`` None means a new movement."""

    label: str | None
    primitive: str | None
    distance: float  # normalised distance to the nearest primitive
    nearest: str
    nearest_label: str

    @property
    def is_new(self) -> bool:
        return self.label is None

    def to_dict(self) -> dict[str, object]:
        return {"label": self.label, "primitive": self.primitive, "distance": self.distance,
                "nearest": self.nearest, "nearest_label": self.nearest_label, "new_movement": self.is_new}


@dataclass(frozen=True)
class Signature:
    """A primitive in recognition space: its normalised weights and their noise spread."""

    name: str
    label: str
    features: np.ndarray
    spread: float


def movement_features(t: np.ndarray, Y: np.ndarray, config: RecognitionConfig | None = None) -> np.ndarray:
    """Normalised DMP weights, flat ``(n_basis * D,)``, of a segment ``Y`` (N, D) at times ``t`` (N,)."""
    cfg = config or RecognitionConfig()
    t = np.asarray(t, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if Y.ndim != 2 or t.ndim != 1 or Y.shape[0] != t.shape[0]:
        raise InvalidInput(f"need t (N,) and Y (N, D), got {t.shape} and {Y.shape}")
    if t.shape[0] < 4 or not np.all(np.isfinite(Y)) or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InvalidDemonstration(f"a segment needs >= 4 finite samples at increasing times, got {t.shape[0]}")
    # uniform samples over unit duration first, so the filter below treats every frame rate alike
    u = np.linspace(0.0, 1.0, cfg.samples)
    phase = (t - t[0]) / (t[-1] - t[0])
    Yr = np.column_stack([np.interp(u, phase, Y[:, j]) for j in range(Y.shape[1])])
    window = int(round(cfg.smoothing_time / float(t[-1] - t[0]) * (cfg.samples - 1))) | 1
    window = min(window, cfg.samples - 1 if cfg.samples % 2 == 0 else cfg.samples)
    if window >= 3:
        Yr = savgol(Yr, window, 2)
    amplitude = max(float(np.max(np.ptp(Yr, axis=0))), cfg.min_amplitude)
    dmp = DMP(Y.shape[1], n_basis=cfg.n_basis).fit(u, (Yr - Yr[0]) / amplitude)
    return np.asarray(dmp.weights, dtype=float).ravel()


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a * a)))


class MovementRecognizer:
    """Labels segments by their nearest primitive (see the module docstring)."""

    def __init__(self, signatures: Sequence[Signature], config: RecognitionConfig | None = None) -> None:
        if not signatures:
            raise InvalidInput("a recognizer needs at least one primitive")
        self.config = config or RecognitionConfig()
        self.signatures = list(signatures)
        self._F = np.stack([s.features for s in self.signatures])
        self._scale = np.sqrt(self.config.tolerance ** 2 + (self.config.spread_factor * np.array([s.spread for s in self.signatures])) ** 2)

    @classmethod
    def from_examples(cls, examples: Sequence[tuple[str, str, np.ndarray, np.ndarray]],
                      config: RecognitionConfig | None = None) -> MovementRecognizer:
        """From ``(name, label, t, Y)`` example segments (Y: recognition signals, metres)."""
        cfg = config or RecognitionConfig()
        rng = np.random.default_rng(cfg.seed)
        sigs = []
        for name, label, t, Y in examples:
            f = movement_features(t, Y, cfg)
            copies = [movement_features(t, Y + rng.normal(0.0, cfg.noise, Y.shape), cfg) for _ in range(cfg.noise_copies)]
            spread = float(np.sqrt(np.mean([_rms(c - f) ** 2 for c in copies]))) if cfg.noise > 0 else 0.0
            sigs.append(Signature(name, label, f, spread))
        return cls(sigs, cfg)

    @classmethod
    def from_library(cls, library: PrimitiveLibrary, config: RecognitionConfig | None = None,
                     frame_rate: float = 30.0) -> MovementRecognizer:
        """From a library of segment DMPs (``learn_library``: 8-D state, ``meta["label"]``), each
        rolled out at ``frame_rate`` Hz; other DMPs use their first (up to three) dimensions."""
        examples = []
        for prim in library:
            if not isinstance(prim.dmp, DMP) or not prim.dmp.is_fitted:
                continue
            dt = 1.0 / frame_rate
            roll = prim.dmp.rollout(dt=min(dt, prim.dmp.tau / 8))
            cols = list(EIGHT_D_SIGNALS) if prim.dmp.n_dims == 8 else list(range(min(3, prim.dmp.n_dims)))
            label = str(prim.meta.get("label", prim.label))
            examples.append((prim.label, label, roll.t, roll.y[:, cols]))
        if not examples:
            raise InvalidInput("the library holds no fitted joint-space DMP to recognise with")
        return cls.from_examples(examples, config)

    def distances(self, t: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Normalised distance of a segment to every primitive."""
        f = movement_features(t, Y, self.config)
        if f.shape != self._F.shape[1:]:
            raise InvalidInput(f"segment has {Y.shape[1]} signals, the primitives {self._F.shape[1] // self.config.n_basis}")
        return np.sqrt(np.mean((self._F - f) ** 2, axis=1)) / self._scale

    def recognize(self, t: np.ndarray, Y: np.ndarray) -> Recognition:
        """The nearest primitive of a segment, or a new movement."""
        d = self.distances(t, Y)
        k = int(np.argmin(d))
        sig = self.signatures[k]
        known = bool(d[k] <= self.config.threshold)
        return Recognition(sig.label if known else None, sig.name if known else None, float(d[k]), sig.name, sig.label)

    def recognize_segments(self, traj: HandTrajectory, segments: Sequence[Segment] | Segmentation) -> list[Recognition]:
        """Recognise every segment of a hand trajectory."""
        segs = segments.segments if isinstance(segments, Segmentation) else list(segments)
        out = []
        for seg in segs:
            t, Y = segment_signals(traj, seg)
            out.append(self.recognize(t, Y))
        return out


def segment_signals(traj: HandTrajectory, seg: Segment) -> tuple[np.ndarray, np.ndarray]:
    """(t, Y) recognition signals of one segment: B (3) and the finger distance, metres."""
    if seg.start < 0 or seg.end >= len(traj) or seg.end - seg.start < 3:
        raise InvalidInput(f"segment {seg} does not fit the trajectory's {len(traj)} frames (or is under 4 frames)")
    sl = slice(seg.start, seg.end + 1)
    Y = np.column_stack([traj.B[sl], traj.finger_distance[sl]])
    if not np.all(np.isfinite(Y)):
        raise InvalidDemonstration(f"segment {seg.label} {seg.start}-{seg.end} spans lost frames")
    return traj.t[sl], Y


__all__ = ["EIGHT_D_SIGNALS", "MovementRecognizer", "Recognition", "RecognitionConfig", "Signature",
           "movement_features", "segment_signals"]

"""Human-like hand motion for the synthetic demonstrator (world side).

The scripted demonstrator moves the glove along minimum-jerk paths: symmetric bell-shaped speed,
straight lines (or one fixed arc), exact stops, no tremor. People move differently, and each
person in their own way. :class:`HumanStyle` is one person's way of moving, drawn from a seed;
:class:`HumanMotion` applies it to the demonstrator's moves between waypoints:

- **speed**: an asymmetric bell (a beta-shaped velocity ``v ~ tau^(a-1) (1-tau)^(b-1)``) that
  peaks early (30-45 % of the move) with a long deceleration tail, the peak time varying per move;
  overall tempo and per-move duration vary;
- **hesitation**: some reaches and transports slow down mid-way (the speed dips to 35-60 %);
- **pauses**: the rests between moves are longer or shorter than scripted and vary per pause;
- **curved, asymmetric approaches**: the path bulges sideways (always to the person's side, with
  a per-move size) and upwards, the bulge's peak off the middle (an off-line via-point);
- **overshoot and correction**: on arriving at an object or a place the hand passes it by a few
  millimetres and comes back (not at a key: a finger would press it early);
- **wrist turning**: the hand rolls about the forearm during a move and is back on arrival;
- **tremor**: band-limited noise (8-12 Hz by default), 1-2 mm RMS, on the whole recording.

Every effect vanishes at a move's ends (position, orientation and finger distance arrive where
the script says), so the task is still done right; only the way there is human.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from manualbot.errors import InvalidParameter

MOVING_LABELS = ("reach", "transport", "withdraw")  # the free hand travels between places
ARRIVING_LABELS = ("reach", "transport")  # ends at a target: overshoot and correction
OVERSHOOT_SUB_ACTIONS = (None, "pick", "place")  # a small target to touch (a key) is approached carefully
_BELL_SHARPNESS = 7.0  # a + b of the beta velocity profile (minimum jerk's width is close to it)
_HESITATION_WIDTH = 0.06  # of a move's duration
_OVERSHOOT_FROM = 0.5  # the overshoot-and-return happens in the move's second half
_TREMOR_COMPONENTS = 12  # sinusoids per axis making up the band-limited tremor


@dataclass(frozen=True)
class HumanStyle:
    """One demonstrator's way of moving. Lengths in metres, times in seconds, angles in radians.

    Attributes:
        seed: seeds the style's per-move variation and its tremor.
        speed: every move's duration is multiplied by this (> 1: slower).
        peak_time: fraction of a move's duration at which its speed peaks (minimum jerk: 0.5).
        peak_spread: per-move spread (standard deviation) of ``peak_time``.
        curvature: sideways bulge of a move, as a fraction of its length.
        bend_side: +1 or -1, the side the bulge goes to (left / right of the direction of travel).
        lift: upward bulge of a move, as a fraction of its length.
        bulge_skew: exponent q of the bulge shape ``sin(pi s^q)``; q != 1 moves its peak off the middle.
        overshoot: how far the hand passes a target before correcting [m].
        hesitation_prob: chance that a reach or transport slows down mid-way.
        hesitation_depth: the speed at a hesitation, as a fraction of the speed without it.
        pause_scale: rests between moves are this times the scripted ones.
        pause_jitter: plus up to this much per rest [s].
        tremor: RMS of the 3-D tremor displacement [m].
        tremor_band: the tremor's frequency band [Hz].
        wrist_roll: peak roll of the wrist about the forearm during a move [rad].
    """

    seed: int
    speed: float = 1.0
    peak_time: float = 0.38
    peak_spread: float = 0.03
    curvature: float = 0.1
    bend_side: float = 1.0
    lift: float = 0.04
    bulge_skew: float = 1.0
    overshoot: float = 0.005
    hesitation_prob: float = 0.5
    hesitation_depth: float = 0.5
    pause_scale: float = 1.0
    pause_jitter: float = 0.15
    tremor: float = 0.0015
    tremor_band: tuple[float, float] = (8.0, 12.0)
    wrist_roll: float = 0.2

    def __post_init__(self) -> None:
        checks = [("speed", self.speed, 0.5, 2.0), ("peak_time", self.peak_time, 0.2, 0.6),
                  ("peak_spread", self.peak_spread, 0.0, 0.1), ("curvature", self.curvature, 0.0, 0.3),
                  ("lift", self.lift, 0.0, 0.2), ("bulge_skew", self.bulge_skew, 0.5, 2.0),
                  ("overshoot", self.overshoot, 0.0, 0.02), ("hesitation_prob", self.hesitation_prob, 0.0, 1.0),
                  ("hesitation_depth", self.hesitation_depth, 0.2, 1.0), ("pause_scale", self.pause_scale, 0.3, 3.0),
                  ("pause_jitter", self.pause_jitter, 0.0, 1.0), ("tremor", self.tremor, 0.0, 0.005),
                  ("wrist_roll", self.wrist_roll, 0.0, 0.6)]
        for name, v, lo, hi in checks:
            if not (math.isfinite(v) and lo <= v <= hi):
                raise InvalidParameter(f"HumanStyle.{name} must be in [{lo}, {hi}], got {v}")
        if self.bend_side not in (-1.0, 1.0):
            raise InvalidParameter(f"HumanStyle.bend_side must be +1 or -1, got {self.bend_side}")
        f0, f1 = self.tremor_band
        if not 0.5 <= f0 < f1 <= 14.0:
            raise InvalidParameter(f"HumanStyle.tremor_band must satisfy 0.5 <= low < high <= 14 Hz, got {self.tremor_band}")

    @classmethod
    def draw(cls, seed: int) -> HumanStyle:
        """A demonstrator drawn from ``seed``: every trait within the range people show."""
        rng = np.random.default_rng([int(seed), 0x7374796C])
        return cls(seed=int(seed), speed=float(rng.uniform(0.85, 1.25)), peak_time=float(rng.uniform(0.30, 0.45)),
                   peak_spread=float(rng.uniform(0.01, 0.04)), curvature=float(rng.uniform(0.05, 0.14)),
                   bend_side=float(rng.choice([-1.0, 1.0])), lift=float(rng.uniform(0.0, 0.08)),
                   bulge_skew=float(rng.uniform(0.7, 1.4)), overshoot=float(rng.uniform(0.003, 0.008)),
                   hesitation_prob=float(rng.uniform(0.3, 0.7)), hesitation_depth=float(rng.uniform(0.35, 0.6)),
                   pause_scale=float(rng.uniform(0.7, 1.6)), pause_jitter=float(rng.uniform(0.05, 0.3)),
                   tremor=float(rng.uniform(0.001, 0.002)), wrist_roll=float(rng.uniform(0.1, 0.35)))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["tremor_band"] = list(self.tremor_band)
        return d


def bell_profile(k: int, peak_time: float, hesitation: tuple[float, float] | None = None) -> np.ndarray:
    """Path fractions s (k,) at times tau = 1/k .. 1 of a move whose speed is an asymmetric bell
    peaking at ``peak_time`` (fraction of the duration); ``hesitation = (time, depth)`` slows the
    move around ``time`` to ``depth`` of its speed. s rises from 0 to exactly 1."""
    if k < 1:
        raise InvalidParameter(f"a move needs at least one frame, got {k}")
    if not 0.05 < peak_time < 0.95:
        raise InvalidParameter(f"peak_time must be in (0.05, 0.95), got {peak_time}")
    a = 1.0 + peak_time * (_BELL_SHARPNESS - 2.0)
    b = _BELL_SHARPNESS - a
    tf = np.linspace(0.0, 1.0, 2001)
    v = tf ** (a - 1.0) * (1.0 - tf) ** (b - 1.0)
    if hesitation is not None:
        th, depth = hesitation
        v = v * (1.0 - (1.0 - depth) * np.exp(-0.5 * ((tf - th) / _HESITATION_WIDTH) ** 2))
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]))])
    s /= s[-1]
    out = np.interp(np.arange(1, k + 1) / k, tf, s)
    out[-1] = 1.0
    return out


def band_limited_noise(n: int, dt: float, band: tuple[float, float], rms: float, rng: np.random.Generator,
                       dims: int = 3) -> np.ndarray:
    """(n, dims) noise with its power in ``band`` [Hz] (a sum of sinusoids of random frequency
    and phase with a slowly varying envelope), scaled so the RMS of its ``dims``-D magnitude is ``rms``."""
    if n < 1 or dims < 1:
        return np.zeros((max(n, 0), max(dims, 0)))
    t = np.arange(n) * dt
    out = np.zeros((n, dims))
    for d in range(dims):
        f = rng.uniform(band[0], band[1], _TREMOR_COMPONENTS)
        ph = rng.uniform(0.0, 2 * math.pi, _TREMOR_COMPONENTS)
        out[:, d] = np.sin(2 * math.pi * f[None, :] * t[:, None] + ph[None, :]).sum(axis=1)
    # tremor waxes and wanes (0.2-0.6 Hz envelope)
    env = 1.0 + 0.35 * np.sin(2 * math.pi * rng.uniform(0.2, 0.6) * t + rng.uniform(0, 2 * math.pi))
    out *= env[:, None]
    norm = math.sqrt(float(np.mean(np.sum(out * out, axis=1))))
    return out * (rms / norm) if norm > 0 else out


def _roll_about_z(angles: np.ndarray) -> np.ndarray:
    c, s = np.cos(angles), np.sin(angles)
    R = np.zeros((len(angles), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


class HumanMotion:
    """A :class:`HumanStyle` applied to one demonstration's moves (the demonstrator calls it where
    it builds the hand path between two waypoints, then once for the tremor on the whole path)."""

    def __init__(self, style: HumanStyle, dt: float) -> None:
        if not 0.0 < dt <= 1.0:
            raise InvalidParameter(f"dt must be in (0, 1] s, got {dt}")
        self.style = style
        self.dt = float(dt)
        self.rng = np.random.default_rng([style.seed, 0x68616E64])

    def frames(self, label: str, duration: float) -> int:
        """Frames a move of the scripted ``duration`` [s] takes this person (rests: ``label == 'idle'``)."""
        st = self.style
        if label == "idle":
            d = duration * st.pause_scale + self.rng.uniform(0.0, st.pause_jitter)
            return max(int(round(d / self.dt)), 1)
        d = duration * st.speed * self.rng.uniform(0.9, 1.12)
        return max(int(round(d / self.dt)), 3)

    def profile(self, label: str, k: int) -> np.ndarray:
        """Path fractions s (k,) of a move: the asymmetric bell, with a hesitation now and then."""
        st = self.style
        peak = float(np.clip(st.peak_time + self.rng.normal(0.0, st.peak_spread), 0.22, 0.55))
        hes = None
        if label in ARRIVING_LABELS and k >= 15 and self.rng.uniform() < st.hesitation_prob:
            hes = (float(self.rng.uniform(peak + 0.08, 0.65)), st.hesitation_depth)
        return bell_profile(k, peak, hes)

    def shape(self, label: str, B0: np.ndarray, B: np.ndarray, R: np.ndarray, s: np.ndarray,
              free: bool = True, sub_action: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The move's hand positions B (k, 3) and frames R (k, 3, 3), started from B0 along path
        fractions ``s``, bent as this person moves: a sideways and upward bulge, overshoot and
        correction on arriving, the wrist turning. ``free=False`` (the hand drives a part, e.g.
        a hinged part's grip) leaves the path alone; ``sub_action`` is the step the move belongs
        to (no overshoot when it is a press). The last frame is unchanged."""
        if not free or label not in MOVING_LABELS or len(B) < 3:
            return B, R
        st, rng = self.style, self.rng
        d = B[-1] - B0
        dist = float(np.linalg.norm(d))
        if dist < 0.02:
            return B, R
        u = d / dist
        side = np.cross([0.0, 0.0, 1.0], u)
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 0.2 else np.array([0.0, 1.0, 0.0])
        bulge = np.sin(math.pi * np.clip(s, 0.0, 1.0) ** (st.bulge_skew * rng.uniform(0.85, 1.15)))
        offset = st.curvature * dist * st.bend_side * rng.uniform(0.6, 1.3) * side
        offset = offset + st.lift * dist * rng.uniform(0.5, 1.5) * np.array([0.0, 0.0, 1.0])
        B = B + bulge[:, None] * offset[None, :]
        k = len(B)
        tau = np.arange(1, k + 1) / k
        if label in ARRIVING_LABELS and sub_action in OVERSHOOT_SUB_ACTIONS and st.overshoot > 0:
            B = B + self._overshoot(B, B0, u, dist, tau, st.overshoot * rng.uniform(0.7, 1.3))[:, None] * u[None, :]
        roll = st.wrist_roll * rng.uniform(0.5, 1.0) * rng.choice([-1.0, 1.0]) * (0.3 if label == "transport" else 1.0)
        R = R @ _roll_about_z(roll * np.sin(math.pi * tau) ** 2)
        B[-1] = B0 + d  # arrive exactly
        return B, R

    @staticmethod
    def _overshoot(B: np.ndarray, B0: np.ndarray, u: np.ndarray, dist: float, tau: np.ndarray, amount: float) -> np.ndarray:
        """Extra travel along u (k,): zero until mid-move, up and back to zero on arrival, sized
        (by bisection) so the hand passes the target by ``amount``."""
        w = np.clip((tau - _OVERSHOOT_FROM) / (1.0 - _OVERSHOOT_FROM), 0.0, 1.0)
        h = np.sin(math.pi * w) ** 2
        along = (B - B0) @ u - dist
        lo, hi = 0.0, dist + amount
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if float(np.max(along + mid * h)) < amount:
                lo = mid
            else:
                hi = mid
        return lo * h

    def tremble(self, B: list[np.ndarray], L: list[float]) -> tuple[list[np.ndarray], list[float]]:
        """The whole demonstration's hand positions and finger distances with tremor added (one
        continuous band-limited signal; the fingers tremble at a third of the hand's amplitude)."""
        n = len(B)
        st = self.style
        e = band_limited_noise(n, self.dt, st.tremor_band, st.tremor, self.rng)
        eL = band_limited_noise(n, self.dt, st.tremor_band, st.tremor / 3.0, self.rng, dims=1)[:, 0]
        return [np.asarray(b) + e[i] for i, b in enumerate(B)], [float(x) + float(eL[i]) for i, x in enumerate(L)]


__all__ = ["HumanStyle", "HumanMotion", "bell_profile", "band_limited_noise", "MOVING_LABELS", "ARRIVING_LABELS"]

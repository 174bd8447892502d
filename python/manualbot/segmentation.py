"""HandTrajectory -> labelled segments -> sub-actions -> DMP library.

The thesis cuts a demonstration at the hand's stop points, found with the mean squared velocity
(eq. 3.10) ``MSV = (vx^2 + vy^2 + vz^2) / 3`` of the hand position B, and tells grasping from
releasing by the change of the finger distance L (Table 3.2). Its thresholds were tuned by hand;
here they follow from the data:

1. velocities are Savitzky-Golay derivatives of B; moving phases are where MSV exceeds
   ``high_fraction`` x its peak (hysteresis entry), extended on both sides to the stop point: the
   first frame below ``low_fraction`` x peak or a local minimum of MSV, whichever comes first;
   moving phases shorter than ``min_move_frames`` are dropped;
2. in the pauses between moving phases, a fall of L by at least ``grasp_min_change`` at a rate
   above ``grasp_rate_fraction`` x the peak rate is *grasping*, a rise is *releasing*; a small
   excursion of the hand that comes back (at least ``press_min_displacement``) is *pressing*;
3. a moving phase is *reaching* before a grasp or press, *transporting* while an object is held
   towards a release, *withdrawing* after a grasp, release or press;
4. every grasp, release or press with the movement before and the withdrawal after it is one
   sub-action (``pick``, ``place``, ``press``) — the steps of the task plan.

:func:`learn_library` fits one DMP per segment on the thesis's 8-D state (position, orientation
axis + angle, finger distance) and stores them in a :class:`manualbot.dmp.PrimitiveLibrary`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from manualbot.errors import InvalidDemonstration, InvalidInput, InvalidParameter
from manualbot.tracking.hand import HandTrajectory, runs, savgol

MOTION_LABELS = ("reach", "transport", "withdraw", "move")
EVENT_LABELS = ("grasp", "release", "press")
SUB_ACTION_OF_EVENT = {"grasp": "pick", "release": "place", "press": "press"}


@dataclass(frozen=True)
class SegmentationConfig:
    """Data-relative thresholds (fractions of the demonstration's own peaks) and minimum durations."""

    derivative_window: int = 9  # Savitzky-Golay window for velocities [frames], odd
    high_fraction: float = 0.04  # MSV entry threshold / peak MSV (20 % of peak speed)
    low_fraction: float = 0.0005  # MSV stop threshold / peak MSV (2.2 % of peak speed)
    noise_factor: float = 4.0  # the stop threshold is at least this x the MSV noise floor
    min_move_frames: int = 5
    grasp_min_change: float = 0.012  # smallest finger-distance change of a grasp/release [m]
    grasp_rate_fraction: float = 0.12  # |dL/dt| threshold / peak |dL/dt|
    grasp_stop_fraction: float = 0.5  # grasp/release: |dL/dt| below this x the threshold ends the run
    grasp_level_fraction: float = 0.05  # grasp/release bounds: L within this x its change of the levels
    press_min_displacement: float = 0.004  # smallest press excursion [m]
    press_fraction: float = 0.15  # press interval: excursion above this fraction of its maximum
    min_peak_speed: float = 0.02  # below this peak speed [m/s] the hand never moved

    def __post_init__(self) -> None:
        if self.derivative_window % 2 != 1 or self.derivative_window < 5:
            raise InvalidParameter(f"derivative_window must be odd and >= 5, got {self.derivative_window}")
        if not 0 < self.low_fraction < self.high_fraction < 1:
            raise InvalidParameter("need 0 < low_fraction < high_fraction < 1")
        if self.min_move_frames < 1 or self.grasp_min_change <= 0 or self.press_min_displacement <= 0:
            raise InvalidParameter("min_move_frames, grasp_min_change, press_min_displacement must be positive")


@dataclass(frozen=True)
class Segment:
    """A labelled piece of a demonstration, frames ``start`` .. ``end`` inclusive."""

    label: str
    start: int
    end: int
    sub_action: str | None = None

    @property
    def n_frames(self) -> int:
        return self.end - self.start + 1

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class SubAction:
    """One step of the task (``pick``, ``place``, ``press``) made of consecutive segments."""

    label: str
    start: int
    end: int
    segments: tuple[Segment, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "start": self.start, "end": self.end,
                "segments": [s.label for s in self.segments]}


@dataclass
class Segmentation:
    """The segments plus the signals and thresholds they came from (for plots and reports)."""

    segments: list[Segment]
    sub_actions: list[SubAction]
    t: np.ndarray
    msv: np.ndarray  # mean squared velocity of B [m^2/s^2]
    finger_distance: np.ndarray  # L [m]
    finger_rate: np.ndarray  # dL/dt [m/s]
    thresholds: dict[str, float] = field(default_factory=dict)
    gaps: list[tuple[int, int]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"segments": [s.to_dict() for s in self.segments],
                "sub_actions": [s.to_dict() for s in self.sub_actions],
                "thresholds": self.thresholds, "gaps": [list(g) for g in self.gaps],
                "times": [[float(self.t[s.start]), float(self.t[s.end])] for s in self.segments]}


# ------------------------------------------------------------------------------ signals
def _derivative(x: np.ndarray, dt: float, window: int) -> np.ndarray:
    return savgol(x, window, 2, deriv=1, dt=dt)


def mean_squared_velocity(position: np.ndarray, t: np.ndarray, window: int = 9) -> np.ndarray:
    """Thesis eq. 3.10: (vx^2 + vy^2 + vz^2) / 3 per frame [m^2/s^2] from (N, 3) positions [m]."""
    dt = float(np.median(np.diff(t)))
    v = _derivative(np.asarray(position, float), dt, window)
    return np.mean(v * v, axis=1)


def _stops(signal: np.ndarray, low: float) -> np.ndarray:
    """Frames where a non-negative signal is below ``low`` or at a local minimum."""
    s = signal
    local_min = np.zeros(s.shape, bool)
    local_min[1:-1] = (s[1:-1] <= s[:-2]) & (s[1:-1] <= s[2:])
    local_min[[0, -1]] = True
    return (s < low) | local_min


def _extend(intervals: list[tuple[int, int]], signal: np.ndarray, low: float) -> list[tuple[int, int]]:
    """Grow every (start, end) to the nearest stop point on each side (vectorised search)."""
    if not intervals:
        return []
    stop = _stops(signal, low)
    below = signal < low
    idx = np.flatnonzero(stop)
    a = np.array([iv[0] for iv in intervals])
    b = np.array([iv[1] for iv in intervals])
    left = idx[np.maximum(np.searchsorted(idx, a, side="right") - 1, 0)]
    right = idx[np.minimum(np.searchsorted(idx, b, side="left"), idx.size - 1)]
    left = np.where(left > a, a, left)
    right = np.where(right < b, b, right)
    # a stop below the threshold is stationary itself; a local minimum is the boundary frame
    start = np.where(below[left] & (left < a), left + 1, left)
    end = np.where(below[right] & (right > b), right - 1, right)
    return [(int(s), int(e)) for s, e in zip(start, end, strict=True)]


def _fill_gaps(traj: HandTrajectory) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """B and L with lost frames linearly interpolated (reported, never dropped)."""
    gaps = traj.gaps()
    B = traj.B.copy()
    L = traj.finger_distance.copy()
    ok = traj.valid
    if ok.sum() < 2:
        raise InvalidDemonstration(f"only {int(ok.sum())} of {len(traj)} frames hold the hand")
    if gaps:
        idx = np.flatnonzero(ok)
        bad = np.flatnonzero(~ok)
        for c in range(3):
            B[bad, c] = np.interp(traj.t[bad], traj.t[idx], B[idx, c])
        L[bad] = np.interp(traj.t[bad], traj.t[idx], L[idx])
    return B, L, gaps


# ------------------------------------------------------------------------------ segmentation
def segment_task(traj: HandTrajectory, config: SegmentationConfig | None = None) -> Segmentation:
    """Cut a hand trajectory into labelled segments and sub-actions (see the module docstring)."""
    cfg = config or SegmentationConfig()
    if not isinstance(traj, HandTrajectory):
        raise InvalidInput("segment() needs a HandTrajectory")
    n = len(traj)
    if n < max(2 * cfg.derivative_window, 10):
        raise InvalidDemonstration(f"{n} frames are too few to segment (need >= {max(2 * cfg.derivative_window, 10)})")
    if np.any(np.diff(traj.t) <= 0):
        raise InvalidDemonstration("time stamps must be strictly increasing")
    B, L, gaps = _fill_gaps(traj)
    t = traj.t
    dt = float(np.median(np.diff(t)))
    w = cfg.derivative_window
    msv = np.mean(_derivative(B, dt, w) ** 2, axis=1)
    Ls = savgol(L[:, None], w, 2)[:, 0]
    Bs = savgol(B, w, 2)
    dL = _derivative(L[:, None], dt, w)[:, 0]
    peak = float(np.percentile(msv, 99.5))
    if np.sqrt(3 * peak) < cfg.min_peak_speed:
        raise InvalidDemonstration(
            f"the hand never moves (peak speed {np.sqrt(3 * peak) * 1e3:.1f} mm/s < "
            f"{cfg.min_peak_speed * 1e3:.0f} mm/s): nothing to segment")
    # noise floor: the quietest quarter of the frames (the hand rests for longer than that)
    floor = float(np.percentile(msv, 25))
    high = cfg.high_fraction * peak
    low = min(max(cfg.low_fraction * peak, cfg.noise_factor * floor), 0.5 * high)
    cores = [(a, b) for a, b in runs(msv > high) if b - a + 1 >= cfg.min_move_frames]
    moves = _extend(cores, msv, low)
    if not moves:
        raise InvalidDemonstration("no movement phase found")
    if moves[0][0] <= 0 and moves[-1][1] >= n - 1 and len(moves) == 1:
        raise InvalidDemonstration(
            "the hand never stops: a demonstration needs stop points (rest at the start/end and "
            "between sub-actions)")
    # pauses between (and around) the moving phases
    pauses: list[tuple[int, int]] = []
    prev_end = -1
    for a, b in moves:
        if a - prev_end > 1:
            pauses.append((prev_end + 1, a - 1))
        prev_end = max(prev_end, b)
    if prev_end < n - 1:
        pauses.append((prev_end + 1, n - 1))
    # events inside pauses
    peak_rate = float(np.max(np.abs(dL)))
    rate_thr = cfg.grasp_rate_fraction * peak_rate
    events: list[Segment] = []
    for p0, p1 in pauses:
        events.extend(_pause_events(p0, p1, Bs, Ls, L, dL, rate_thr, cfg))
    segs = sorted([Segment("move", a, b) for a, b in moves] + events, key=lambda s: (s.start, s.end))
    segs = _label_motions(segs, Ls)
    subs = group_sub_actions(segs)
    segs = [Segment(s.label, s.start, s.end, _sub_of(s, subs)) for s in segs]
    subs = group_sub_actions(segs)
    thresholds = {"msv_peak": peak, "msv_high": high, "msv_low": low, "msv_noise_floor": floor,
                  "finger_rate_threshold": rate_thr}
    return Segmentation(segs, subs, t, msv, Ls, dL, thresholds, gaps)


def segment(traj: HandTrajectory, config: SegmentationConfig | None = None) -> list[Segment]:
    """The labelled segments of a hand trajectory (reach, grasp, transport, release, press, withdraw)."""
    return segment_task(traj, config).segments


def _pause_events(p0: int, p1: int, B: np.ndarray, L: np.ndarray, L_raw: np.ndarray, dL: np.ndarray,
                  rate_thr: float, cfg: SegmentationConfig) -> list[Segment]:
    """Grasp / release / press inside the pause p0..p1 (L smoothed, L_raw as tracked: the level
    search uses the latter because smoothing rounds the corners where the fingers start)."""
    out: list[Segment] = []
    rate = np.abs(dL[p0:p1 + 1])
    if rate_thr > 0:
        cores = [(a + p0, b + p0) for a, b in runs(rate > rate_thr)]
        for (ac, bc), (a, b) in zip(cores, _extend(cores, np.abs(dL), cfg.grasp_stop_fraction * rate_thr), strict=True):
            a, b = max(a, p0), min(b, p1)
            change = L[b] - L[a]
            if b - a + 1 >= 3 and abs(change) >= cfg.grasp_min_change:
                a, b = _level_bounds(L_raw, (a, b), (ac, bc), p0, p1, cfg.grasp_level_fraction)
                out.append(Segment("grasp" if change < 0 else "release", a, b))
    if out:
        return _merge_same(out)
    # pressing: the hand leaves its rest position a little and comes back
    if p1 - p0 + 1 < 5:
        return out
    ref = np.median(B[p0:p0 + 3], axis=0)  # rest position at the start of the pause
    dist = np.linalg.norm(B[p0:p1 + 1] - ref, axis=1)
    k = int(np.argmax(dist))
    D = float(dist[k])
    if D >= cfg.press_min_displacement and np.linalg.norm(B[p1] - ref) < 0.5 * D:
        # excursion along the press direction (projected: unbiased by noise across it)
        u = (B[p0 + k] - ref) / D
        d = (B[p0:p1 + 1] - ref) @ u
        above = d > cfg.press_fraction * D
        r = [(a, b) for a, b in runs(above) if a <= k <= b]
        if r:
            a, b = r[0]
            # the last frame at rest before and the first one back at rest after the excursion
            out.append(Segment("press", max(a - 1, 0) + p0, min(b + 1, p1 - p0) + p0))
    return out


def _level_bounds(L: np.ndarray, ext: tuple[int, int], core: tuple[int, int], p0: int, p1: int,
                  frac: float) -> tuple[int, int]:
    """Refine a finger-distance change to the last frame still at the level before it and the
    first frame at the level after it (within ``frac`` of the change); ``ext`` are the
    rate-based bounds, ``core`` the frames above the rate threshold, ``p0..p1`` the pause."""
    a, b = ext
    ac, bc = core
    rest_b = L[max(a - 4, p0):a + 1]
    rest_a = L[b:min(b + 5, p1 + 1)]
    before, after = float(np.median(rest_b)), float(np.median(rest_a))
    # tolerance: a fraction of the change, but above the noise of L at rest (3 robust sigmas)
    noise = 1.4826 * float(np.median(np.abs(np.concatenate([rest_b - before, rest_a - after]))))
    tol = max(frac * abs(after - before), 3.0 * noise)
    # two frames in a row, so that one noisy sample does not move a boundary
    away = np.abs(L[a:bc + 2] - before) > tol
    left = np.flatnonzero(away[:-1] & away[1:])
    back = np.abs(L[ac:b + 2] - after) <= tol
    right = np.flatnonzero(back[:-1] & back[1:])
    start = a + int(left[0]) - 1 if left.size else a
    end = ac + int(right[0]) if right.size else b
    return (max(start, a), min(end, b)) if start < end else (a, b)


def _merge_same(events: list[Segment]) -> list[Segment]:
    out: list[Segment] = []
    for e in sorted(events, key=lambda s: s.start):
        if out and out[-1].label == e.label and e.start <= out[-1].end + 2:
            out[-1] = Segment(e.label, out[-1].start, max(e.end, out[-1].end))
        else:
            out.append(e)
    return out


def _label_motions(segs: list[Segment], L: np.ndarray) -> list[Segment]:
    """Name every moving phase from the events around it."""
    labels = [s.label for s in segs]
    out: list[Segment] = []
    holding = False
    for k, s in enumerate(segs):
        if s.label in EVENT_LABELS:
            if s.label == "grasp":
                holding = True
            elif s.label == "release":
                holding = False
            out.append(s)
            continue
        prev_ev = labels[k - 1] if k > 0 and labels[k - 1] in EVENT_LABELS else None
        nxt = next((labels[j] for j in range(k + 1, len(segs)) if labels[j] in EVENT_LABELS), None)
        nxt_adjacent = k + 1 < len(segs) and labels[k + 1] in EVENT_LABELS
        if prev_ev is not None and not (prev_ev == "grasp" and nxt_adjacent and labels[k + 1] == "release"):
            label = "withdraw"
        elif nxt_adjacent and nxt in ("grasp", "press") and not holding:
            label = "reach"
        elif holding and nxt == "release":
            label = "transport"
        elif nxt_adjacent and nxt == "press":
            label = "reach"
        else:
            label = "move"
        out.append(Segment(label, s.start, s.end))
    return out


def group_sub_actions(segs: list[Segment]) -> list[SubAction]:
    """Group segments into sub-actions: [reach | transport] event [withdraw] per event."""
    subs: list[SubAction] = []
    k = 0
    while k < len(segs):
        s = segs[k]
        if s.label in EVENT_LABELS:
            members = [s]
            if k > 0 and segs[k - 1].label in ("reach", "transport") and not _claimed(subs, segs[k - 1]):
                members.insert(0, segs[k - 1])
            if k + 1 < len(segs) and segs[k + 1].label == "withdraw":
                members.append(segs[k + 1])
                k += 1
            subs.append(SubAction(SUB_ACTION_OF_EVENT[s.label], members[0].start, members[-1].end, tuple(members)))
        k += 1
    return subs


def _claimed(subs: list[SubAction], seg: Segment) -> bool:
    return any(seg in sa.segments for sa in subs)


def _sub_of(seg: Segment, subs: list[SubAction]) -> str | None:
    for sa in subs:
        if seg in sa.segments:
            return sa.label
    return None


# ------------------------------------------------------------------------------ learning
def segment_data(traj: HandTrajectory, seg: Segment) -> tuple[np.ndarray, np.ndarray]:
    """(t, Y) of one segment: t from 0 [s], Y the (n, 8) thesis state (m, unit axis, rad, m)."""
    sl = slice(seg.start, seg.end + 1)
    Y = traj.as_8d()[sl]
    t = traj.t[sl] - traj.t[seg.start]
    return t, Y


def learn_library(traj: HandTrajectory, segments: list[Segment] | Segmentation, n_basis: int = 50,
                  formulation: str = "pastor") -> Any:
    """Fit one DMP per segment (8-D: position, axis, angle, finger distance) into a library.

    Labels are ``"<index>-<label>"`` in demonstration order; ``meta`` holds the label, the
    sub-action, the frame range, the start time and the state units.
    """
    from manualbot.dmp import DMP, PrimitiveLibrary

    segs = segments.segments if isinstance(segments, Segmentation) else list(segments)
    if not segs:
        raise InvalidInput("no segments to learn from")
    lib = PrimitiveLibrary()
    for k, seg in enumerate(segs):
        if seg.start < 0 or seg.end >= len(traj) or seg.end <= seg.start:
            raise InvalidInput(f"segment {seg} lies outside the trajectory's {len(traj)} frames")
        if not np.all(traj.valid[seg.start:seg.end + 1]):
            raise InvalidDemonstration(f"segment {k} ({seg.label}) spans lost frames; re-track or cut it")
        t, Y = segment_data(traj, seg)
        dmp = DMP(Y.shape[1], n_basis=n_basis, formulation=formulation)
        dmp.fit(t, Y)
        lib.add(f"{k:02d}-{seg.label}", dmp, meta={
            "label": seg.label, "sub_action": seg.sub_action, "start": seg.start, "end": seg.end,
            "t_start": float(traj.t[seg.start]),
            "state": ["x [m]", "y [m]", "z [m]", "axis_x", "axis_y", "axis_z", "angle [rad]", "finger_distance [m]"],
        })
    return lib

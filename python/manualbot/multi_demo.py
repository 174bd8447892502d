"""Several demonstrations of one task -> one library whose primitives keep the spread.

1. every demonstration is segmented on its own (:func:`manualbot.segmentation.segment_task`);
2. each is aligned to a reference demonstration by dynamic time warping on layout-free frame
   signals (hand speed / its peak, finger distance scaled to its range, finger rate / its peak),
   so demonstrations at other speeds, with longer pauses or in another layout line up;
3. a reference segment's partner in another demonstration is that demonstration's segment of the
   same label that overlaps the warped frames most, by at least half its length (none: the
   demonstration lacks it; ``meta["n_demos"]`` says how many had it);
4. each primitive is fitted with :meth:`DMP.fit_many` on all partners, and every partner is also
   fitted alone: ``meta["weight_mean"]`` / ``meta["weight_var"]`` (n_basis x n_dims lists) hold
   the mean and the variance of each basis weight over the demonstrations, ``meta["n_demos"]``
   how many held the segment and ``meta["demos"]`` their frame ranges.

Demonstrations whose label sequences agree need no warping: :func:`agreeing_demonstrations` keeps
those that agree with the most common sequence, and :func:`group_agreeing` pairs their segments by
position (what ``manualbot run/eval --demos N`` learns from, see
:mod:`manualbot.execute.learning`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from manualbot.dmp import DMP, PrimitiveLibrary
from manualbot.errors import InvalidDemonstration, InvalidInput, InvalidParameter
from manualbot.segmentation import Segment, Segmentation, segment_data, segment_task
from manualbot.tracking.hand import HandTrajectory, savgol

MAX_DEMOS = 100
DTW_SAMPLES = 400  # signals are resampled to at most this many frames before warping


@dataclass(frozen=True)
class SegmentGroup:
    """One movement of the task as several demonstrations performed it: ``members`` are
    (demonstration index, its segment), the first the reference."""

    index: int  # position in the reference's segment sequence
    label: str
    sub_action: str | None
    members: list[tuple[int, Segment]]


@dataclass(frozen=True)
class Alignment:
    """``matches[i][d]``: demonstration d's partner of reference segment i (None: it has none)."""

    reference: int
    segments: list[list[Segment]]  # per demonstration
    matches: list[list[Segment | None]]
    costs: list[float]  # DTW cost per demonstration (mean per warped frame pair)


def dtw_path(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Dynamic time warping of (N, F) and (M, F) signals (Euclidean frame cost).

    Returns the warping path as (K, 2) index pairs from (0, 0) to (N-1, M-1) and the mean cost
    along it."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or min(len(a), len(b)) < 1:
        raise InvalidInput(f"dtw needs (N, F) and (M, F) signals, got {a.shape} and {b.shape}")
    if len(a) * len(b) > (4 * DTW_SAMPLES) ** 2:
        raise InvalidInput(f"dtw of {len(a)} x {len(b)} frames is too large; resample first")
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    n, m = cost.shape
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for i in range(1, n + 1):
        diag_up = np.minimum(D[i - 1, :-1], D[i - 1, 1:]) + cost[i - 1]
        row = D[i]
        for j in range(1, m + 1):  # the left neighbour is sequential
            row[j] = min(diag_up[j - 1], row[j - 1] + cost[i - 1, j - 1])
    path = [(n - 1, m - 1)]
    i, j = n, m
    while (i, j) != (1, 1):
        steps = ((i - 1, j - 1), (i - 1, j), (i, j - 1))
        i, j = min((s for s in steps if s[0] >= 1 and s[1] >= 1), key=lambda s: D[s])
        path.append((i - 1, j - 1))
    p = np.array(path[::-1])
    return p, float(D[n, m] / len(p))


def alignment_signals(traj: HandTrajectory, window: int = 9) -> np.ndarray:
    """(N, 3) layout-free frame signals: speed / peak, L scaled to [0, 1], dL/dt / peak."""
    B = traj.B.copy()
    L = traj.finger_distance.copy()
    ok = np.isfinite(B).all(axis=1) & np.isfinite(L)
    if ok.sum() < 2:
        raise InvalidDemonstration("a demonstration to align holds fewer than 2 tracked frames")
    idx = np.flatnonzero(ok)
    for c in range(3):
        B[:, c] = np.interp(traj.t, traj.t[idx], B[idx, c])
    L = np.interp(traj.t, traj.t[idx], L[idx])
    dt = float(np.median(np.diff(traj.t)))
    w = min(window, len(traj) if len(traj) % 2 else len(traj) - 1)
    if w < 5:
        raise InvalidDemonstration(f"{len(traj)} frames are too few to align")
    speed = np.linalg.norm(savgol(B, w, 2, deriv=1, dt=dt), axis=1)
    rate = savgol(L[:, None], w, 2, deriv=1, dt=dt)[:, 0]
    level = (L - L.min()) / max(float(np.ptp(L)), 1e-6)
    return np.column_stack([speed / max(float(speed.max()), 1e-9), level, rate / max(float(np.abs(rate).max()), 1e-9)])


def _resample_index(n: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, DTW_SAMPLES)).round().astype(int))


def align_segments(trajectories: Sequence[HandTrajectory], segmentations: Sequence[Segmentation | Sequence[Segment]] | None = None,
                   reference: int = 0) -> Alignment:
    """Match every segment of the reference demonstration with its partner in each other one."""
    trajs = list(trajectories)
    if not 1 <= len(trajs) <= MAX_DEMOS:
        raise InvalidParameter(f"need 1..{MAX_DEMOS} demonstrations, got {len(trajs)}")
    if not 0 <= reference < len(trajs):
        raise InvalidParameter(f"reference {reference} is not one of the {len(trajs)} demonstrations")
    if segmentations is None:
        segmentations = [segment_task(tr) for tr in trajs]
    if len(segmentations) != len(trajs):
        raise InvalidInput(f"{len(segmentations)} segmentations for {len(trajs)} demonstrations")
    segs = [list(s.segments) if isinstance(s, Segmentation) else list(s) for s in segmentations]
    ref_idx = _resample_index(len(trajs[reference]))
    ref_sig = alignment_signals(trajs[reference])[ref_idx]
    matches: list[list[Segment | None]] = [[None] * len(trajs) for _ in segs[reference]]
    costs = []
    for d, tr in enumerate(trajs):
        if d == reference:
            for i, s in enumerate(segs[reference]):
                matches[i][d] = s
            costs.append(0.0)
            continue
        idx = _resample_index(len(tr))
        path, cost = dtw_path(ref_sig, alignment_signals(tr)[idx])
        costs.append(cost)
        ref_frames, demo_frames = ref_idx[path[:, 0]], idx[path[:, 1]]
        taken: set[int] = set()
        for i, s in enumerate(segs[reference]):
            inside = (ref_frames >= s.start) & (ref_frames <= s.end)
            if not inside.any():
                continue
            lo, hi = int(demo_frames[inside].min()), int(demo_frames[inside].max())
            best, best_overlap = None, 0
            for k, c in enumerate(segs[d]):
                overlap = min(hi, c.end) - max(lo, c.start) + 1
                # at least half the candidate must lie in the warped frames: a segment squeezed
                # onto a few frames (the demonstration lacks it) claims no neighbour
                if c.label == s.label and k not in taken and overlap > best_overlap and 2 * overlap >= c.n_frames:
                    best, best_overlap = k, overlap
            if best is not None:
                taken.add(best)
                matches[i][d] = segs[d][best]
    return Alignment(reference, segs, matches, costs)


def learn_library_many(trajectories: Sequence[HandTrajectory],
                       segmentations: Sequence[Segmentation | Sequence[Segment]] | None = None,
                       n_basis: int = 50, formulation: str = "pastor", reference: int = 0) -> PrimitiveLibrary:
    """One primitive per reference segment, fitted jointly on its partners in every demonstration
    (see the module docstring); labels ``"<index>-<label>"`` as :func:`learn_library`."""
    trajs = list(trajectories)
    al = align_segments(trajs, segmentations, reference)
    groups = [SegmentGroup(i, s.label, s.sub_action, [(reference, s)] + [(d, m) for d, m in enumerate(partners)
                                                                          if m is not None and d != reference])
              for i, (s, partners) in enumerate(zip(al.segments[reference], al.matches, strict=True))]
    return learn_library_groups(trajs, groups, n_basis, formulation)


def agreeing_demonstrations(segmentations: Sequence[Segmentation | Sequence[Segment]]) -> tuple[list[int], dict[int, str]]:
    """The demonstrations whose segment label sequence (labels and sub-actions, in order) is the
    most common one (a tie goes to the sequence seen first), and for each other one its sequence
    (why it was left out)."""
    seqs = [label_sequence(s) for s in segmentations]
    if not 1 <= len(seqs) <= MAX_DEMOS:
        raise InvalidParameter(f"need 1..{MAX_DEMOS} demonstrations, got {len(seqs)}")
    majority = max(seqs, key=seqs.count)  # max keeps the first of equal counts
    keep = [d for d, q in enumerate(seqs) if q == majority]
    return keep, {d: " ".join(q) for d, q in enumerate(seqs) if q != majority}


def label_sequence(segmentation: Segmentation | Sequence[Segment]) -> tuple[str, ...]:
    """``("reach:pick", "grasp:pick", ...)``: a demonstration's segments as label:sub-action."""
    segs = segmentation.segments if isinstance(segmentation, Segmentation) else segmentation
    return tuple(f"{s.label}:{s.sub_action or ''}" for s in segs)


def group_agreeing(trajectories: Sequence[HandTrajectory], segmentations: Sequence[Segmentation | Sequence[Segment]],
                   demos: Sequence[int]) -> tuple[list[SegmentGroup], list[str]]:
    """Demonstrations ``demos`` agree in their label sequence, so their i-th segments are the same
    movement: one group per position, holding the segments the hand was tracked through from end
    to end. Returns the groups with at least one such segment and notes on the segments left out."""
    segs = [list(s.segments) if isinstance(s, Segmentation) else list(s) for s in segmentations]
    if len(segs) != len(trajectories):
        raise InvalidInput(f"{len(segs)} segmentations for {len(trajectories)} demonstrations")
    if not demos or len({len(segs[d]) for d in demos}) != 1:
        raise InvalidInput("group_agreeing needs demonstrations with one common label sequence")
    groups, notes = [], []
    for i, first in enumerate(segs[demos[0]]):
        members = []
        for d in demos:
            s = segs[d][i]
            if bool(np.all(trajectories[d].valid[s.start:s.end + 1])):
                members.append((d, s))
            else:
                notes.append(f"demo {d} {s.label} frames {s.start}-{s.end} (hand lost in it)")
        if members:
            groups.append(SegmentGroup(i, first.label, first.sub_action, members))
    return groups, notes


def continuous_orientations(states: Sequence[np.ndarray]) -> list[np.ndarray]:
    """(N, 8) thesis states (position, unit axis, angle, finger distance) with their orientations
    on one side of the quaternion double cover: continuous in each and on the side of the first
    state's start in all. Axis-angle flips where a rotation passes pi (axis -> -axis); a single
    fit reproduces the flip, but an average of a flipped and an unflipped demonstration is no
    rotation at all. Angles then lie in [0, 2 pi) (the same rotations)."""
    out, ref = [], None
    for Y in states:
        Y = np.array(Y, dtype=float)
        half = 0.5 * Y[:, 6]
        q = np.column_stack([np.cos(half), np.sin(half)[:, None] * Y[:, 3:6]])
        flips = np.concatenate([[False], np.einsum("ij,ij->i", q[1:], q[:-1]) < 0])
        q *= np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)[:, None]
        if ref is None:
            ref = q[0]
        elif float(np.dot(q[0], ref)) < 0:
            q = -q
        s = np.linalg.norm(q[:, 1:], axis=1)
        turned = s > 1e-12  # the axis of no rotation stays as it was
        Y[turned, 3:6] = q[turned, 1:] / s[turned, None]
        Y[:, 6] = 2.0 * np.arctan2(s, q[:, 0])
        Y[:, 6] = np.where(Y[:, 6] < 0, Y[:, 6] + 2 * np.pi, Y[:, 6])
        out.append(Y)
    return out


def weight_spread(data: Sequence[tuple[np.ndarray, np.ndarray]], n_basis: int, formulation: str) -> tuple[DMP, np.ndarray]:
    """The DMP fitted jointly on ``data`` [(t, Y), ...] (:meth:`DMP.fit_many`: the typical motion)
    and the (n_demos, n_basis, n_dims) weights of each demonstration fitted alone. Several 8-D
    thesis states are first put on one orientation side (:func:`continuous_orientations`)."""
    if len(data) > 1 and data[0][1].shape[1] == 8:
        data = list(zip([t for t, _ in data], continuous_orientations([Y for _, Y in data]), strict=True))
    dims = data[0][1].shape[1]
    joint = DMP(dims, n_basis=n_basis, formulation=formulation).fit_many(list(data))
    singles = np.stack([DMP(dims, n_basis=n_basis, formulation=formulation).fit(t, Y).weights for t, Y in data])
    return joint, singles


def learn_library_groups(trajectories: Sequence[HandTrajectory], groups: Sequence[SegmentGroup], n_basis: int = 50,
                         formulation: str = "pastor") -> PrimitiveLibrary:
    """One primitive per group, in order (labels ``"<index>-<label>"``), fitted jointly on its
    members with the spread in ``meta`` (see the module docstring); the first member gives the
    frame range and start time."""
    trajs = list(trajectories)
    lib = PrimitiveLibrary()
    for i, g in enumerate(groups):
        if not g.members:
            raise InvalidInput(f"segment group {g.index} ({g.label}) has no member")
        data = []
        for d, s in g.members:
            if not np.all(trajs[d].valid[s.start:s.end + 1]):
                raise InvalidDemonstration(f"demonstration {d}: segment {s.label} {s.start}-{s.end} spans lost frames")
            data.append(segment_data(trajs[d], s))
        joint, singles = weight_spread(data, n_basis, formulation)
        d0, s0 = g.members[0]
        lib.add(f"{i:02d}-{g.label}", joint, meta={
            "label": g.label, "sub_action": g.sub_action, "start": s0.start, "end": s0.end,
            "t_start": float(trajs[d0].t[s0.start]), "n_demos": len(g.members),
            "demos": [{"demo": d, "start": s.start, "end": s.end} for d, s in g.members],
            "weight_mean": singles.mean(axis=0).tolist(), "weight_var": singles.var(axis=0).tolist(),
            "state": ["x [m]", "y [m]", "z [m]", "axis_x", "axis_y", "axis_z", "angle [rad]", "finger_distance [m]"],
        })
    return lib


__all__ = [
    "Alignment", "SegmentGroup", "agreeing_demonstrations", "align_segments", "alignment_signals", "continuous_orientations", "dtw_path",
    "group_agreeing",
    "label_sequence", "learn_library_groups", "learn_library_many", "weight_spread",
]

"""Kinematics of the Schunk LWA3 and of general serial arms (Python face of ``crates/ik``).

Units: metres and radians. A pose is a 4x4 homogeneous matrix of the tool frame in the arm's
base frame (``T_base_tool``); joint configurations are float arrays of length ``arm.n_joints``.

>>> arm = Arm.lwa3(tool_length=0.1)
>>> T = arm.fk([0.1, 0.5, -0.2, 1.0, 0.3, -0.7, 0.2])
>>> q = arm.ik(T)                                   # closed form, all 7 joints
>>> bool(np.allclose(arm.fk(q), T, atol=1e-9))
True

Solvers (``method=``):

- ``"arm_angle"``: closed-form 7-DOF IK of S-R-S arms of the LWA3 layout, parametrised by the
  arm angle (Shimizu et al. 2008); the arm angle and branch nearest ``q_ref`` within the limits.
- ``"thesis"``: the thesis's analytic IK (joint 3 held at 0, joint 4 positive).
- ``"numeric"``: damped least squares with joint limits, for any URDF chain.
- ``"auto"`` (default): ``"arm_angle"`` when the arm has the LWA3 layout, else ``"numeric"``.

The LWA3 layout is recognised in any chain (``Arm.lwa3()`` and URDF files alike) and checked
numerically against the chain's forward kinematics (``arm.has_closed_form``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from manualbot import _core, limits
from manualbot.errors import FileFormatError, InvalidInput, InvalidParameter, Unreachable

Method = Literal["auto", "arm_angle", "thesis", "numeric"]

__all__ = ["Arm", "Joint", "JointPath", "Method", "matrix_to_quaternion", "quaternion_to_matrix", "pose_matrix", "pose_to_position_quaternion"]


@dataclass(frozen=True)
class Joint:
    """One joint of a serial chain.

    ``origin`` is the pose (4x4, metres) of this joint's frame in the previous joint's frame (the
    base frame for the first joint) at q = 0; the child frame is ``origin @ motion(q)``, a
    rotation by ``q`` about ``axis`` (revolute) or a translation by ``q`` along it (prismatic).
    """

    name: str
    type: str  # "revolute" | "prismatic" | "fixed"
    origin: NDArray[np.float64]  # (4, 4)
    axis: NDArray[np.float64]  # (3,) unit vector in the joint frame
    lower: float  # rad (or m); -inf when unlimited
    upper: float  # rad (or m); +inf when unlimited
    velocity: float  # rad/s (or m/s); +inf when unknown

    @property
    def limits(self) -> tuple[float, float]:
        """(lower, upper)."""
        return (self.lower, self.upper)

    def motion(self, q: float) -> NDArray[np.float64]:
        """The joint's 4x4 motion for position ``q``."""
        m = np.eye(4)
        if self.type == "revolute":
            m[:3, :3] = _axis_angle(self.axis, q)
        elif self.type == "prismatic":
            m[:3, 3] = self.axis * q
        return m


@dataclass(frozen=True)
class JointPath:
    """A joint path from :meth:`Arm.ik_path`.

    ``q`` (N, n) holds NaN rows where ``ok`` is False (unreachable). ``discontinuities`` are the
    indices i where the step from the previous reachable configuration to ``q[i]`` exceeds the
    velocity limits (with ``dt``) or ``max_step``; index 0 means the step from ``q_start``.
    ``step_ratio[i]`` is that step's largest joint change over the allowed one (<= 1: continuous).
    """

    q: NDArray[np.float64]
    ok: NDArray[np.bool_]
    discontinuities: NDArray[np.int64]
    step_ratio: NDArray[np.float64]

    @property
    def reachable(self) -> bool:
        """Every pose was solved within the joint limits."""
        return bool(self.ok.all())

    @property
    def continuous(self) -> bool:
        """Every pose was solved and no step breaks the continuity rule."""
        return self.reachable and self.discontinuities.size == 0

    def unreachable_stretches(self) -> list[tuple[int, int]]:
        """Half-open index ranges ``[start, stop)`` of consecutive unreachable poses."""
        bad = np.flatnonzero(~self.ok)
        if bad.size == 0:
            return []
        breaks = np.flatnonzero(np.diff(bad) > 1)
        starts = np.concatenate([[bad[0]], bad[breaks + 1]])
        stops = np.concatenate([bad[breaks], [bad[-1]]]) + 1
        return [(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]

    def check(self) -> None:
        """Raise :class:`~manualbot.errors.Unreachable` unless the path is reachable and continuous."""
        problems = []
        stretches = self.unreachable_stretches()
        if stretches:
            problems.append("unreachable poses " + ", ".join(f"{a}..{b - 1}" for a, b in stretches))
        if self.discontinuities.size:
            shown = ", ".join(str(int(i)) for i in self.discontinuities[:10])
            more = "" if self.discontinuities.size <= 10 else f" (+{self.discontinuities.size - 10} more)"
            problems.append(f"discontinuous steps at {shown}{more}")
        if problems:
            raise Unreachable("joint path is not executable: " + "; ".join(problems))


def _axis_angle(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def _array(x: ArrayLike, name: str, shape: tuple[int | None, ...]) -> NDArray[np.float64]:
    if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == shape and x.flags.c_contiguous:
        return x  # fast path for single poses / configurations
    try:
        a = np.ascontiguousarray(x, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as err:
        raise InvalidInput(f"{name} must be a float array: {err}") from None
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape, strict=True)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise InvalidInput(f"{name} must have shape {want}, got {a.shape}")
    return a


def _check_link_names(base: object, tip: object) -> None:
    for what, name in (("base", base), ("tip", tip)):
        if not isinstance(name, str) or not name:
            raise InvalidParameter(f"{what} must be a link name, got {name!r}")
        try:
            name.encode("utf-8")
        except UnicodeEncodeError:
            raise InvalidParameter(f"{what} link name {name!r} is not valid Unicode") from None


def pose_matrix(position: ArrayLike, quaternion_wxyz: ArrayLike, *, atol: float = 1e-6) -> NDArray[np.float64]:
    """4x4 pose from a position (m) and a unit quaternion ``(w, x, y, z)``.

    Raises :class:`~manualbot.errors.InvalidInput` when the quaternion's norm differs from 1 by
    more than ``atol`` or a value is NaN/inf.
    """
    p = _array(position, "position", (3,))
    q = _array(quaternion_wxyz, "quaternion", (4,))
    if not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise InvalidInput("pose holds NaN or inf")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > atol:
        raise InvalidInput(f"quaternion (w x y z) has norm {norm:.6f}, expected a unit quaternion")
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix(q / norm)
    T[:3, 3] = p
    return T


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` (w, x, y, z) -> rotation matrices ``(..., 3, 3)``; the one
    quaternion -> rotation conversion of manualbot (the inverse of :func:`matrix_to_quaternion`)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=-2)


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` -> unit quaternions ``(..., 4)`` (w, x, y, z) with
    w >= 0; NaN where a matrix holds NaN. The one rotation -> quaternion conversion of manualbot
    (tracking, poses, the simulator's scene all use it)."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    # Shepperd: pick the largest of 4w^2, 4x^2, 4y^2, 4z^2 for numerical stability.
    cands = np.stack([tr, m00, m11, m22], axis=-1)
    k = np.argmax(np.nan_to_num(cands, nan=-np.inf), axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    with np.errstate(invalid="ignore", divide="ignore"):
        s0 = np.sqrt(np.maximum(1.0 + tr, 0)) * 2
        s1 = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 0)) * 2
        s2 = np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 0)) * 2
        s3 = np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 0)) * 2
        q0 = np.stack([0.25 * s0, (R[..., 2, 1] - R[..., 1, 2]) / s0,
                       (R[..., 0, 2] - R[..., 2, 0]) / s0, (R[..., 1, 0] - R[..., 0, 1]) / s0], -1)
        q1 = np.stack([(R[..., 2, 1] - R[..., 1, 2]) / s1, 0.25 * s1,
                       (R[..., 0, 1] + R[..., 1, 0]) / s1, (R[..., 0, 2] + R[..., 2, 0]) / s1], -1)
        q2 = np.stack([(R[..., 0, 2] - R[..., 2, 0]) / s2, (R[..., 0, 1] + R[..., 1, 0]) / s2,
                       0.25 * s2, (R[..., 1, 2] + R[..., 2, 1]) / s2], -1)
        q3 = np.stack([(R[..., 1, 0] - R[..., 0, 1]) / s3, (R[..., 0, 2] + R[..., 2, 0]) / s3,
                       (R[..., 1, 2] + R[..., 2, 1]) / s3, 0.25 * s3], -1)
    allq = np.stack([q0, q1, q2, q3], axis=-2)
    q = np.take_along_axis(allq, k[..., None, None], axis=-2)[..., 0, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def pose_to_position_quaternion(T: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(position (3,), unit quaternion ``(w, x, y, z)`` with w >= 0) of a 4x4 pose."""
    M = _array(T, "pose", (4, 4))
    return M[:3, 3].copy(), matrix_to_quaternion(M[:3, :3])


class Arm:
    """A serial arm: forward kinematics, Jacobian, and IK (single, batch, path).

    Build one with :meth:`lwa3` or :meth:`from_urdf`.
    """

    def __init__(self, core: _core.IkArm) -> None:
        self._core = core
        joints, tail = core.joints(True)
        self._joints = tuple(_joint(j) for j in joints)
        self._T_flange = np.asarray(tail)
        self._urdf_joints = tuple(_joint(j) for j in core.joints(False)[0])
        lower, upper, velocity = core.limits()
        self._limits = (np.asarray(lower), np.asarray(upper))
        self._velocity = np.asarray(velocity)
        self._auto = "arm_angle" if core.has_closed_form else "numeric"

    # -- construction -------------------------------------------------------------------------

    @classmethod
    def lwa3(cls, tool_length: float = 0.0) -> Arm:
        """The Schunk LWA3 (``../shared/data/lwa3/lwa3.urdf``: ``base_link`` to ``tool0``).

        Lengths l1..l4 = 0.300, 0.328, 0.2765, 0.1825 m; limits +-3.1415 rad (roll joints 1, 3,
        5, 7) and +-1.97 rad (pitch joints 2, 4, 6); 2.0 rad/s per joint (the URDF's values).
        ``tool_length`` (m) moves the tool frame along the flange's z axis.
        """
        return cls(_core.IkArm.lwa3(limits.real("tool_length", tool_length, nonnegative=True)))

    @classmethod
    def from_urdf(cls, path: str | Path, base: str = "base_link", tip: str = "tool0") -> Arm:
        """The chain ``base`` -> ``tip`` of a URDF file (revolute, continuous, prismatic and fixed
        joints). Raises :class:`~manualbot.errors.FileFormatError` for a malformed URDF (unknown
        joint types, loops, no chain between the links) and ``FileNotFoundError`` for a missing
        file."""
        p = Path(path)
        if p.exists() and not p.is_file():
            raise FileFormatError(f"{p}: not a regular file (a URDF file was expected)")
        if not p.is_file():
            raise FileNotFoundError(f"URDF file not found: {p}")
        _check_link_names(base, tip)
        return cls(_core.IkArm.from_urdf(str(p), base, tip))

    @classmethod
    def from_urdf_string(cls, text: str, base: str = "base_link", tip: str = "tool0") -> Arm:
        """As :meth:`from_urdf`, from URDF text (at most ``limits.MAX_URDF_BYTES``, elements
        nested at most ``limits.MAX_URDF_DEPTH`` deep)."""
        if not isinstance(text, str):
            raise InvalidInput(f"URDF text must be a str, got {type(text).__name__}")
        _check_link_names(base, tip)
        try:
            text.encode("utf-8")
        except UnicodeEncodeError as err:
            raise FileFormatError(f"URDF text is not valid Unicode: {err}") from None
        return cls(_core.IkArm.from_urdf_string(text, base, tip))

    # -- description --------------------------------------------------------------------------

    @property
    def n_joints(self) -> int:
        """Number of movable joints."""
        return int(self._core.n_joints)

    @property
    def limits(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(lower, upper) joint limits (rad or m), each (n,)."""
        return (self._limits[0].copy(), self._limits[1].copy())

    @property
    def velocity_limits(self) -> NDArray[np.float64]:
        """Joint velocity limits (rad/s or m/s), (n,)."""
        return self._velocity.copy()

    @property
    def joints(self) -> list[Joint]:
        """The movable joints in order; fixed URDF joints are folded into the next joint's
        ``origin`` and the trailing ones into :attr:`T_flange`, so that
        ``fk(q) == prod(j.origin @ j.motion(q_j)) @ T_flange``."""
        return list(self._joints)

    @property
    def T_flange(self) -> NDArray[np.float64]:
        """Fixed 4x4 transform from the last movable joint's frame to the tool frame (for the
        LWA3: a translation of ``tool_length`` along z)."""
        return self._T_flange.copy()

    @property
    def urdf_joints(self) -> list[Joint]:
        """Every joint of the chain as in the URDF, fixed joints included (chaining them
        reproduces ``fk`` without :attr:`T_flange`)."""
        return list(self._urdf_joints)

    @property
    def has_closed_form(self) -> bool:
        """True when the arm has the LWA3 S-R-S layout (``"arm_angle"``/``"thesis"`` apply)."""
        return bool(self._core.has_closed_form)

    @property
    def base_link(self) -> str:
        return str(self._core.base_link)

    @property
    def tip_link(self) -> str:
        return str(self._core.tip_link)

    def __repr__(self) -> str:
        kind = "S-R-S closed form" if self.has_closed_form else "numeric IK"
        return f"Arm({self.base_link!r} -> {self.tip_link!r}, {self.n_joints} joints, {kind})"

    # -- forward kinematics -------------------------------------------------------------------

    def _q(self, q: ArrayLike, name: str = "q") -> NDArray[np.float64]:
        return _array(q, name, (self.n_joints,))

    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tool pose (4, 4) in the base frame at configuration ``q`` (n,)."""
        return self._core.fk(self._q(q))

    def fk_batch(self, Q: ArrayLike) -> NDArray[np.float64]:
        """Tool poses (B, 4, 4) of configurations ``Q`` (B, n); parallel, GIL released."""
        return self._core.fk_batch(_array(Q, "Q", (None, self.n_joints)))

    def link_frames(self, q: ArrayLike) -> NDArray[np.float64]:
        """Frames (J, 4, 4) of every URDF joint's child link at ``q`` (last: the tool)."""
        return self._core.link_frames(self._q(q))

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """Geometric Jacobian (6, n) of the tool frame in the base frame: rows 0-2 linear
        velocity (m/s per rad/s), rows 3-5 angular velocity."""
        return self._core.jacobian(self._q(q))

    def arm_angle(self, q: ArrayLike) -> float:
        """The arm angle (rad) of ``q``: the elbow's angle about the shoulder-wrist line."""
        return float(self._core.arm_angle(self._q(q)))

    # -- inverse kinematics -------------------------------------------------------------------

    def _method(self, method: Method) -> str:
        if not isinstance(method, str):
            raise InvalidParameter(f"method must be a name, got {method!r}")
        if method == "auto":
            return self._auto
        return method

    def ik(self, T: ArrayLike, method: Method = "auto", q_ref: ArrayLike | None = None) -> NDArray[np.float64]:
        """Joint configuration (n,) reaching tool pose ``T`` (4, 4) within the joint limits.

        ``q_ref``: the configuration to stay near (e.g. the current one). Raises
        :class:`~manualbot.errors.Unreachable` when no solution exists within the limits and
        :class:`~manualbot.errors.InvalidInput` when ``T`` is not a rigid transform.
        """
        ref = None if q_ref is None else self._q(q_ref, "q_ref")
        return self._core.ik(_array(T, "T", (4, 4)), self._method(method), ref)

    def ik_batch(
        self, Ts: ArrayLike, method: Method = "auto", q_ref: ArrayLike | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """IK of many poses ``Ts`` (B, 4, 4) in parallel (GIL released).

        Returns ``(Q (B, n), ok (B,))``; rows of unreachable poses are NaN with ``ok`` False.
        """
        ref = None if q_ref is None else self._q(q_ref, "q_ref")
        Q, ok = self._core.ik_batch(_array(Ts, "Ts", (None, 4, 4)), self._method(method), ref)
        return Q, ok

    def ik_path(
        self,
        Ts: ArrayLike,
        q_start: ArrayLike | None = None,
        *,
        dt: float | None = None,
        max_step: float = 0.2,
        method: Method = "auto",
    ) -> JointPath:
        """A continuous joint path through the tool poses ``Ts`` (N, 4, 4).

        Each pose is solved nearest the previous solution (``q_start`` for the first), so the
        branch and arm angle never switch silently. With ``dt`` (s between poses) a step is
        continuous when every joint stays within its velocity limit; without it when no joint
        moves more than ``max_step`` (rad). Where the closed form would jump, a numeric solve from
        the previous configuration is tried. Unreachable poses and remaining jumps are reported in
        the result (``ok``, ``discontinuities``), never hidden; :meth:`JointPath.check` turns them
        into an exception.
        """
        start = None if q_start is None else self._q(q_start, "q_start")
        q, ok, disc, ratio = self._core.ik_path(
            _array(Ts, "Ts", (None, 4, 4)), start, limits.optional_real("dt", dt, positive=True),
            limits.real("max_step", max_step, positive=True), self._method(method)
        )
        return JointPath(q=q, ok=ok, discontinuities=disc, step_ratio=ratio)

    def thesis_branches(self, T: ArrayLike) -> NDArray[np.float64]:
        """Every solution (K, 7), K <= 4, of the thesis solver (joint 3 = 0, joint 4 > 0) within
        the joint limits."""
        return self._core.thesis_branches(_array(T, "T", (4, 4)))

    def within_limits(self, q: ArrayLike, tol: float = 1e-9) -> bool:
        """True when every joint of ``q`` lies within its limits (+- ``tol``)."""
        a = self._q(q)
        tol = limits.real("tol", tol, nonnegative=True)
        lo, hi = self._limits
        return bool(np.all(a >= lo - tol) and np.all(a <= hi + tol))


def _joint(t: Sequence[object]) -> Joint:
    name, kind, origin, axis, lower, upper, velocity = t
    return Joint(
        name=str(name),
        type=str(kind),
        origin=np.asarray(origin),
        axis=np.asarray(axis),
        lower=float(lower),  # type: ignore[arg-type]
        upper=float(upper),  # type: ignore[arg-type]
        velocity=float(velocity),  # type: ignore[arg-type]
    )

"""Dynamic Movement Primitives: learn a movement from a demonstration, replay it anywhere.

The numerics live in the Rust crate ``dmp-core``; this module is its documented Python face.

A DMP is a spring–damper pulled towards a goal ``g`` plus a learned forcing term ``f(s)`` that
reproduces the demonstrated shape, driven by a phase ``s`` that decays from 1 to 0.01 over the
duration ``tau`` (the canonical system ``tau * ds/dt = -alpha * s``)::

    pastor   (default):  tau dv/dt = K (g - x) - D v - K (g - x0) s + K f(s),   tau dx/dt = v
    ijspeert (original): tau dv/dt = K (g - x) - D v + (g - x0) f(s)

``f(s) = s * sum_i psi_i(s) w_i / sum_i psi_i(s)`` with Gaussian basis functions whose centres
are evenly spaced in time and whose widths are ``1 / (c_{i+1} - c_i)**2`` (neighbours cross at
``exp(-1/4)`` of their peak). Units are those of the data (the project uses metres, radians and
seconds).

Example::

    dmp = DMP(n_dims=3, n_basis=50).fit(t, Y)
    traj = dmp.rollout(goal=Y[-1] + [0.08, -0.04, 0.0])  # ends on the moved goal
    exe = dmp.start_execution()
    for k in range(1000):
        exe.step(0.01, goal=new_goal if k == 500 else None)
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from manualbot import _core, atomicio, limits
from manualbot.errors import InvalidDemonstration, InvalidInput, InvalidParameter, LibraryFormatError, ManualbotError, NotFound

FloatArray = NDArray[np.float64]

DEFAULT_ALPHA = math.log(100.0)
"""Canonical decay: the phase is 1 % at ``t = tau``."""

DEFAULT_K = 100.0
DEFAULT_SETTLE = 2e-4
"""A rollout has reached its goal when every dimension is within this fraction of its extent
(0.06 mm for a 30 cm reach)."""
DEFAULT_GOAL_ALPHA = 4.0
HOFFMANN_GAMMA = 1000.0
HOFFMANN_BETA = 20.0 / math.pi


def _vector(name: str, value: ArrayLike | None) -> FloatArray | None:
    if value is None:
        return None
    arr = limits.array(name, value, np.float64)
    if arr.ndim != 1:
        raise InvalidInput(f"{name} must be a 1-D array, got shape {arr.shape}")
    return arr


def _matrix(name: str, value: ArrayLike, *, error: type[Exception] = InvalidInput) -> FloatArray:
    try:
        arr = limits.array(name, value, np.float64)
    except InvalidInput as err:
        raise error(str(err)) from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise error(f"{name} must be a 2-D array (N, D), got shape {arr.shape}")
    return arr


def _run_tail(tail: float | None, settling: bool, tau: float | None, dmp: DMP) -> float:
    """The tail to roll out: as given; when settling, up to one more duration; else none."""
    if tail is not None:
        return float(tail)
    return float(dmp.tau if tau is None else tau) if settling else 0.0


def settled_length(t: FloatArray, y: FloatArray, goal: FloatArray, tau: float, settle: float = DEFAULT_SETTLE) -> int:
    """Samples up to the first one at or after ``tau`` where every dimension j is within
    ``settle * max(extent_j, 0.01 * largest extent)`` of ``goal`` (extent: the range of y_j);
    all samples when none is."""
    if not (math.isfinite(settle) and settle > 0):
        raise InvalidInput(f"settle must be a positive fraction, got {settle}")
    extent = np.ptp(y, axis=0)
    tol = settle * np.maximum(extent, 0.01 * float(extent.max(initial=0.0)))
    near = np.all(np.abs(y - goal) <= tol, axis=1) & (t >= tau - 1e-9 * max(tau, 1.0))
    idx = np.flatnonzero(near)
    return int(idx[0]) + 1 if idx.size else len(t)


@dataclass(frozen=True)
class Trajectory:
    """A sampled trajectory: ``t`` (N,) seconds, ``y``, ``yd``, ``ydd`` (N, D)."""

    t: FloatArray
    y: FloatArray
    yd: FloatArray
    ydd: FloatArray

    @classmethod
    def _from_core(cls, d: dict[str, FloatArray]) -> Trajectory:
        return cls(t=d["t"], y=d["y"], yd=d["yd"], ydd=d["ydd"])

    def __len__(self) -> int:
        return len(self.t)

    def to_csv(self, path: str | Path, columns: Sequence[str] | None = None, units: str = "") -> Path:
        """Write ``t`` and the positions with a header naming the columns (and units)."""
        path = Path(path)
        names = list(columns) if columns is not None else [f"y{j}" for j in range(self.y.shape[1])]
        if len(names) != self.y.shape[1]:
            raise InvalidInput(f"{len(names)} column names for {self.y.shape[1]} dimensions")
        if not all(isinstance(n, str) and n and not set(n) & set(",\n\r") for n in names) or not isinstance(units, str) or set(units) & set("\n\r"):
            raise InvalidInput("column names must be non-empty strings without commas or line breaks, units one line")
        header = ",".join(["t", *names])
        comment = f"# units: t [s]{', ' + units if units else ''}\n"
        with atomicio.atomic_open(path, "w") as fh:
            fh.write(comment + header + "\n")
            np.savetxt(fh, np.column_stack([self.t, self.y]), delimiter=",", fmt="%.9g")
        return path


@dataclass(frozen=True)
class PoseTrajectory:
    """A Cartesian rollout: position part plus unit quaternions ``q`` (N, 4, wxyz), angular
    velocity ``omega`` (N, 3, rad/s) and acceleration ``omega_dot`` (N, 3, rad/s²)."""

    t: FloatArray
    p: FloatArray
    pd: FloatArray
    pdd: FloatArray
    q: FloatArray
    omega: FloatArray
    omega_dot: FloatArray


class Execution:
    """A DMP executed step by step; the goal may change at any step.

    A new goal is approached through the filter ``tau dg/dt = goal_alpha (g_new - g)``, which
    keeps the acceleration near the demonstration's instead of jumping by ``K dg / tau²``.
    """

    def __init__(self, core: Any) -> None:
        self._core = core

    def step(self, dt: float, goal: ArrayLike | None = None) -> Execution:
        """Advance ``dt`` seconds, requesting ``goal`` first when given."""
        self._core.step(limits.real("dt", dt, positive=True), _vector("goal", goal))
        return self

    def run(self, dt: float, n_steps: int) -> Trajectory:
        """Advance ``n_steps`` steps of ``dt`` seconds; return the new samples."""
        return Trajectory._from_core(self._core.run(limits.real("dt", dt, positive=True), limits.count("n_steps", n_steps, limits.MAX_ROLLOUT_VALUES)))

    @property
    def t(self) -> float:
        return self._core.t

    @property
    def phase(self) -> float:
        return self._core.phase

    @property
    def y(self) -> FloatArray:
        return self._core.y

    @property
    def yd(self) -> FloatArray:
        return self._core.yd

    @property
    def ydd(self) -> FloatArray:
        return self._core.ydd

    @property
    def goal(self) -> FloatArray:
        """The goal the system is attracted to now (filtered)."""
        return self._core.goal

    @property
    def goal_target(self) -> FloatArray:
        """The goal requested last."""
        return self._core.goal_target


def _config(n_dims: object, n_basis: object, formulation: object, K: object, D: object, alpha: object, goal_alpha: object) -> tuple:
    """The DMP settings checked for type and against :mod:`manualbot.limits`."""
    if not isinstance(formulation, str):
        raise InvalidParameter(f"formulation must be 'pastor' or 'ijspeert', got {formulation!r}")
    return (limits.count("n_dims", n_dims, limits.MAX_DMP_DIMS, 1), limits.count("n_basis", n_basis, limits.MAX_BASIS, 1), formulation,
            limits.real("K", K, positive=True), limits.optional_real("D", D, positive=True), limits.real("alpha", alpha, positive=True),
            limits.real("goal_alpha", goal_alpha, nonnegative=True))


class DMP:
    """A multi-dimensional DMP with one basis shared by every dimension.

    Parameters: ``n_dims`` ≥ 1; ``n_basis`` ≥ 1 Gaussian basis functions; ``formulation``
    ``"pastor"`` (improved, goal-independent forcing; start = goal works) or ``"ijspeert"``
    (original, forcing scaled by ``g - x0``); stiffness ``K`` (default 100) and damping ``D``
    (default ``2 sqrt(K)``, critical); canonical decay ``alpha`` (default ln 100); goal-filter rate
    ``goal_alpha`` for online goal changes (0 = jump at once).
    """

    def __init__(
        self,
        n_dims: int,
        n_basis: int = 50,
        formulation: str = "pastor",
        K: float = DEFAULT_K,
        D: float | None = None,
        alpha: float = DEFAULT_ALPHA,
        goal_alpha: float = DEFAULT_GOAL_ALPHA,
    ) -> None:
        self._core = _core.Dmp(*_config(n_dims, n_basis, formulation, K, D, alpha, goal_alpha))

    @classmethod
    def _wrap(cls, core: Any) -> DMP:
        obj = cls.__new__(cls)
        obj._core = core
        return obj

    # -- learning ---------------------------------------------------------------------------
    def fit(self, t: ArrayLike, Y: ArrayLike, Yd: ArrayLike | None = None, Ydd: ArrayLike | None = None) -> DMP:
        """Learn from one demonstration: ``t`` (N,) seconds, strictly increasing (need not be
        uniform); ``Y`` (N, D). Velocities/accelerations are finite differences unless given."""
        return self.fit_many([(t, Y, Yd, Ydd)])

    def fit_many(self, demos: Iterable[tuple[ArrayLike, ...]]) -> DMP:
        """Learn one set of weights from several demonstrations ``[(t, Y), ...]`` jointly."""
        prepared = []
        if isinstance(demos, str | bytes) or not isinstance(demos, Iterable):
            raise InvalidDemonstration(f"demos must be a list of (t, Y) tuples, got {type(demos).__name__}")
        for i, demo in enumerate(demos):
            if not isinstance(demo, tuple | list) or not 2 <= len(demo) <= 4:
                raise InvalidDemonstration(f"demonstration {i} must be (t, Y[, Yd[, Ydd]])")
            t = _matrix("t", demo[0], error=InvalidDemonstration).ravel()
            Y = _matrix("Y", demo[1], error=InvalidDemonstration)
            Yd = None if len(demo) < 3 or demo[2] is None else _matrix("Yd", demo[2], error=InvalidDemonstration)
            Ydd = None if len(demo) < 4 or demo[3] is None else _matrix("Ydd", demo[3], error=InvalidDemonstration)
            prepared.append((t, Y, Yd, Ydd))
        self._core.fit_many(prepared)
        return self

    # -- replay -----------------------------------------------------------------------------
    def rollout(
        self,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        dt: float | None = None,
        tail: float | None = None,
        obstacles: ArrayLike | None = None,
        gamma: float = HOFFMANN_GAMMA,
        beta: float = HOFFMANN_BETA,
        settle: float = DEFAULT_SETTLE,
    ) -> Trajectory:
        """Replay from ``start`` to ``goal`` over ``tau`` seconds (defaults: the demonstration's)
        at step ``dt``. ``obstacles`` (M, 3) adds the Hoffmann et al. (2009) avoidance coupling
        on the first three dimensions.

        The movement ends at the goal by default (``tail=None``): with a new start or goal it
        runs past ``tau`` (at most another ``tau``) until every dimension is within ``settle`` x
        its extent of the goal (see :func:`settled_length`) - about ``0.6 tau`` more for a goal
        moved by 3 % of the movement, because the spring-damper lags the moved goal. With the
        demonstrated start and goal it is the demonstration's ``tau``. ``tail`` seconds instead
        give a fixed length (``0``: exactly ``tau``, possibly short of a moved goal; the forcing
        fades out over ``0.2 tau`` after ``tau``)."""
        obs = None if obstacles is None else _obstacles(obstacles)
        s0, g = _vector("start", start), _vector("goal", goal)
        tau, dt, tail = _timing(tau, dt, tail)
        settling = tail is None and not self._demonstrated(s0, g)
        run_tail = _run_tail(tail, settling, tau, self)
        traj = Trajectory._from_core(self._core.rollout(s0, g, tau, dt, run_tail, obs, limits.real("gamma", gamma, positive=True),
                                                        limits.real("beta", beta, positive=True)))
        if not settling:
            return traj
        g = self.goal if g is None else g
        k = settled_length(traj.t, traj.y, g, float(self.tau if tau is None else tau), settle)
        return Trajectory(traj.t[:k], traj.y[:k], traj.yd[:k], traj.ydd[:k])

    def rollout_batch(
        self,
        goals: ArrayLike,
        start: ArrayLike | None = None,
        tau: float | None = None,
        dt: float | None = None,
        tail: float | None = None,
        settle: float = DEFAULT_SETTLE,
    ) -> FloatArray:
        """Positions of one rollout per goal, ``(B, N, D)``, in parallel with the GIL released;
        ``tail=None`` runs until every rollout has settled on its goal (as :meth:`rollout`)."""
        G, s0 = _matrix("goals", goals), _vector("start", start)
        tau, dt, tail = _timing(tau, dt, tail)
        settling = tail is None and not all(self._demonstrated(s0, g) for g in G)
        ys = self._core.rollout_batch(G, s0, tau, dt, _run_tail(tail, settling, tau, self))
        if not settling or ys.shape[0] == 0:
            return ys
        step = float(self.dt if dt is None else dt)
        t = np.arange(ys.shape[1]) * step
        k = max(settled_length(t, y, g, float(self.tau if tau is None else tau), settle) for y, g in zip(ys, G, strict=True))
        return ys[:, :k]

    def _demonstrated(self, start: FloatArray | None, goal: FloatArray | None) -> bool:
        """True when start and goal are the demonstrated ones: the replay ends on the goal at
        ``tau`` (nothing lags behind a moved goal), so it needs no settling tail."""
        if not self.is_fitted:
            return True  # the core raises NotFitted
        return all(v is None or (v.shape == ref.shape and np.array_equal(v, ref))
                   for v, ref in ((start, self.start), (goal, self.goal)))

    def start_execution(
        self,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        obstacles: ArrayLike | None = None,
        gamma: float = HOFFMANN_GAMMA,
        beta: float = HOFFMANN_BETA,
    ) -> Execution:
        """Begin step-by-step execution (see :class:`Execution`)."""
        obs = None if obstacles is None else _obstacles(obstacles)
        return Execution(self._core.start_execution(_vector("start", start), _vector("goal", goal), limits.optional_real("tau", tau, positive=True), obs,
                                                    limits.real("gamma", gamma, positive=True), limits.real("beta", beta, positive=True)))

    def forcing(self, s: ArrayLike) -> FloatArray:
        """The learned forcing term at phases ``s``, ``(len(s), D)``."""
        return self._core.forcing(limits.array("s", s, np.float64).ravel())

    # -- parameters -------------------------------------------------------------------------
    n_dims = property(lambda self: self._core.n_dims)
    n_basis = property(lambda self: self._core.n_basis)
    formulation = property(lambda self: self._core.formulation)
    K = property(lambda self: self._core.K)
    D = property(lambda self: self._core.D)
    alpha = property(lambda self: self._core.alpha)
    goal_alpha = property(lambda self: self._core.goal_alpha)
    is_fitted = property(lambda self: self._core.is_fitted)
    weights = property(lambda self: self._core.weights, doc="(n_basis, n_dims) weights.")
    start = property(lambda self: self._core.start, doc="Demonstrated start (mean for fit_many).")
    goal = property(lambda self: self._core.goal, doc="Demonstrated goal (mean for fit_many).")
    tau = property(lambda self: self._core.tau, doc="Demonstrated duration [s].")
    dt = property(lambda self: self._core.dt, doc="Demonstrated mean sample spacing [s].")
    centres = property(lambda self: self._core.centres)
    widths = property(lambda self: self._core.widths)

    def to_dict(self) -> dict[str, Any]:
        """All parameters as plain JSON-ready values."""
        return {
            "kind": "dmp",
            "n_dims": self.n_dims,
            "n_basis": self.n_basis,
            "formulation": self.formulation,
            "K": self.K,
            "D": self.D,
            "alpha": self.alpha,
            "goal_alpha": self.goal_alpha,
            "weights": self.weights.tolist() if self.is_fitted else None,
            "start": self.start.tolist(),
            "goal": self.goal.tolist(),
            "tau": self.tau,
            "dt": self.dt,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DMP:
        """Inverse of :meth:`to_dict`; every field is checked (type, range, shape)."""
        if not isinstance(d, dict):
            raise LibraryFormatError(f"DMP parameters must be an object, got {type(d).__name__}")
        try:
            cfg = _config(d["n_dims"], d["n_basis"], d["formulation"], d["K"], d["D"], d["alpha"], d["goal_alpha"])
            if d.get("weights") is None:
                return cls._wrap(_core.Dmp(*cfg))
            n_dims, n_basis = cfg[0], cfg[1]
            weights = limits.array("weights", d["weights"], np.float64, finite=True)
            if weights.shape != (n_basis, n_dims):
                raise InvalidInput(f"weights must have shape ({n_basis}, {n_dims}), got {weights.shape}")
            core = _core.Dmp.from_parts(
                *cfg[:4], limits.real("D", d["D"], positive=True), *cfg[5:],
                weights,
                limits.array("start", d["start"], np.float64, ndim=1),
                limits.array("goal", d["goal"], np.float64, ndim=1),
                limits.real("tau", d["tau"], positive=True),
                limits.real("dt", d["dt"], positive=True),
            )
        except KeyError as err:
            raise LibraryFormatError(f"bad DMP parameters: missing field {err}") from None
        except ManualbotError as err:
            raise LibraryFormatError(f"bad DMP parameters: {err}") from None
        return cls._wrap(core)

    def __repr__(self) -> str:
        state = f"tau={self.tau:.3g}s" if self.is_fitted else "unfitted"
        return f"DMP(n_dims={self.n_dims}, n_basis={self.n_basis}, formulation={self.formulation!r}, {state})"


def _timing(tau: object, dt: object, tail: object) -> tuple[float | None, float | None, float | None]:
    """Checked ``tau``, ``dt`` (None: the demonstration's) and ``tail`` (None: settle on the goal)."""
    return (limits.optional_real("tau", tau, positive=True), limits.optional_real("dt", dt, positive=True),
            limits.optional_real("tail", tail, nonnegative=True))


def _obstacles(obstacles: ArrayLike) -> FloatArray:
    obs = _matrix("obstacles", obstacles)
    if obs.shape[1] != 3:
        raise InvalidInput(f"obstacles must have shape (M, 3), got {obs.shape}")
    limits.count("the number of obstacles", len(obs), limits.MAX_OBSTACLES)
    return obs


class CartesianDMP:
    """Position (3-D DMP, Pastor form) plus orientation as a unit quaternion (Ude et al. 2014).

    Orientation: ``tau deta/dt = K (2 log(g*conj(q)) - 2 log(g*conj(q0)) s + f(s)) - D eta``,
    ``tau dq/dt = 1/2 eta * q``; quaternions are (w, x, y, z)."""

    def __init__(self, n_basis: int = 50, K: float = DEFAULT_K, D: float | None = None, alpha: float = DEFAULT_ALPHA, goal_alpha: float = DEFAULT_GOAL_ALPHA) -> None:
        _, nb, _, k, d, a, ga = _config(3, n_basis, "pastor", K, D, alpha, goal_alpha)
        self._core = _core.CartesianDmp(nb, k, d, a, ga)

    def fit(self, t: ArrayLike, P: ArrayLike, Q: ArrayLike) -> CartesianDMP:
        """Learn from ``t`` (N,), positions ``P`` (N, 3) and unit quaternions ``Q`` (N, 4, wxyz)."""
        t_arr = _matrix("t", t, error=InvalidDemonstration).ravel()
        self._core.fit(t_arr, _matrix("P", P, error=InvalidDemonstration), _matrix("Q", Q, error=InvalidDemonstration))
        return self

    def rollout(
        self,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        q_start: ArrayLike | None = None,
        q_goal: ArrayLike | None = None,
        tau: float | None = None,
        dt: float | None = None,
        tail: float | None = None,
        settle: float = DEFAULT_SETTLE,
    ) -> PoseTrajectory:
        """Replay position and orientation; like :meth:`DMP.rollout`, a new start, goal or
        orientation ends on the goal by default (``tail=None``: position and quaternion
        components settled, at most ``2 tau`` more), ``tail`` seconds give a fixed length."""
        p0, g, q0, qg = (_vector(n, v) for n, v in (("start", start), ("goal", goal), ("q_start", q_start), ("q_goal", q_goal)))
        tau, dt, tail = _timing(tau, dt, tail)
        demonstrated = all(v is None or (v.shape == ref.shape and np.array_equal(v, ref)) for v, ref in
                           ((p0, self.position.start), (g, self.position.goal), (q0, self._core.q_start), (qg, self._core.q_goal)))
        settling = tail is None and not demonstrated
        # a moved orientation settles more slowly than a position: up to two durations more
        run_tail = float(tail) if tail is not None else (2.0 * float(self.tau if tau is None else tau) if settling else 0.0)
        d = self._core.rollout(p0, g, q0, qg, tau, dt, run_tail)
        k = len(d["t"])
        if settling:
            target = np.concatenate([self.position.goal if g is None else g, self._core.q_goal if qg is None else qg])
            k = settled_length(d["t"], np.column_stack([d["y"], d["q"]]), target, float(self.tau if tau is None else tau), settle)
        return PoseTrajectory(t=d["t"][:k], p=d["y"][:k], pd=d["yd"][:k], pdd=d["ydd"][:k], q=d["q"][:k],
                              omega=d["omega"][:k], omega_dot=d["omega_dot"][:k])

    @property
    def position(self) -> DMP:
        return DMP._wrap(self._core.position)

    @property
    def tau(self) -> float:
        return self._core.position.tau

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": "cartesian_dmp",
            "position": self.position.to_dict(),
            "orientation_weights": self._core.orientation_weights.tolist(),
            "q_start": self._core.q_start.tolist(),
            "q_goal": self._core.q_goal.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CartesianDMP:
        if not isinstance(d, dict):
            raise LibraryFormatError(f"Cartesian DMP parameters must be an object, got {type(d).__name__}")
        try:
            position = DMP.from_dict(d["position"])
            weights = limits.array("orientation_weights", d["orientation_weights"], np.float64, finite=True)
            if weights.ndim != 2 or weights.shape != (position.n_basis, 3):
                raise InvalidInput(f"orientation_weights must have shape ({position.n_basis}, 3), got {weights.shape}")
            core = _core.CartesianDmp.from_parts(
                position._core, weights, limits.array("q_start", d["q_start"], np.float64, ndim=1),
                limits.array("q_goal", d["q_goal"], np.float64, ndim=1),
            )
        except KeyError as err:
            raise LibraryFormatError(f"bad Cartesian DMP parameters: missing field {err}") from None
        except ManualbotError as err:
            if isinstance(err, LibraryFormatError):
                raise
            raise LibraryFormatError(f"bad Cartesian DMP parameters: {err}") from None
        obj = cls.__new__(cls)
        obj._core = core
        return obj


class DMPSequence:
    """DMPs of one dimension played in order, each starting where the last ended, at rest."""

    def __init__(self, dmps: Sequence[DMP]) -> None:
        if isinstance(dmps, str | bytes) or not isinstance(dmps, Iterable):
            raise InvalidInput(f"a DMP sequence takes a list of DMPs, got {type(dmps).__name__}")
        self.dmps = list(dmps)
        if not self.dmps:
            raise InvalidInput("a DMP sequence needs at least one DMP")
        if not all(isinstance(d, DMP) for d in self.dmps):
            raise InvalidInput("every item of a DMP sequence must be a DMP")

    def rollout(
        self,
        start: ArrayLike | None = None,
        goals: Sequence[ArrayLike | None] | None = None,
        taus: Sequence[float | None] | None = None,
        dt: float = 0.01,
        max_tail: float | None = None,
    ) -> tuple[Trajectory, list[int]]:
        """Return the joined trajectory and the sample index where each segment ends.

        Each segment runs past its duration until it is at rest (or ``max_tail`` seconds, by
        default twice the longest segment's duration)."""
        goals = list(goals) if goals is not None else []
        taus = [None if t is None else limits.real(f"taus[{i}]", t, positive=True) for i, t in enumerate(taus or [])]
        if max_tail is None:
            max_tail = 2.0 * max((t if t is not None else d.tau) for d, t in zip(self.dmps, taus + [None] * len(self.dmps)))
        traj, joints = _core._dmp_sequence_rollout(
            [d._core for d in self.dmps],
            _vector("start", start),
            [_vector(f"goals[{i}]", g) for i, g in enumerate(goals)],
            taus,
            limits.real("dt", dt, positive=True),
            limits.real("max_tail", max_tail, nonnegative=True),
        )
        return Trajectory._from_core(traj), list(joints)


# -- the labelled library ------------------------------------------------------------------

LIBRARY_FORMAT = "manualbot.primitive_library"
LIBRARY_VERSION = 1


@dataclass
class Primitive:
    """A labelled movement primitive with free-form metadata (units, source demonstration …)."""

    label: str
    dmp: DMP | CartesianDMP
    meta: dict[str, Any] = field(default_factory=dict)


class PrimitiveLibrary:
    """Labelled DMPs ('approach', 'grasp', 'withdraw', …) saved to and loaded from JSON."""

    def __init__(self) -> None:
        self._items: dict[str, Primitive] = {}

    def add(self, label: str, dmp: DMP | CartesianDMP, meta: dict[str, Any] | None = None, *, replace: bool = False) -> Primitive:
        if not isinstance(label, str) or not label:
            raise InvalidInput("a primitive label must be a non-empty string")
        if label in self._items and not replace:
            raise InvalidInput(f"the library already has a primitive {label!r} (pass replace=True)")
        if not isinstance(dmp, (DMP, CartesianDMP)):
            raise InvalidInput(f"expected a DMP or CartesianDMP, got {type(dmp).__name__}")
        item = Primitive(label, dmp, dict(meta or {}))
        self._items[label] = item
        return item

    def get(self, label: str) -> DMP | CartesianDMP:
        try:
            return self._items[label].dmp
        except (KeyError, TypeError):
            raise NotFound(f"no primitive {label!r}; the library has {sorted(self._items)}") from None

    def meta(self, label: str) -> dict[str, Any]:
        self.get(label)
        return self._items[label].meta

    @property
    def labels(self) -> list[str]:
        return list(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, label: object) -> bool:
        return label in self._items

    def __iter__(self) -> Iterator[Primitive]:
        return iter(self._items.values())

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": LIBRARY_FORMAT,
            "version": LIBRARY_VERSION,
            "primitives": [{"label": p.label, "meta": p.meta, "dmp": p.dmp.to_dict()} for p in self._items.values()],
        }

    def save(self, path: str | Path) -> Path:
        """Write the library as JSON (atomically: a crash never leaves half a file)."""
        path = Path(path)
        atomicio.write_text(path, json.dumps(self.to_dict(), indent=1, allow_nan=False))
        return path

    @classmethod
    def from_dict(cls, data: Any, source: str = "library") -> PrimitiveLibrary:
        if not isinstance(data, dict) or data.get("format") != LIBRARY_FORMAT:
            raise LibraryFormatError(f"{source}: not a manualbot primitive library (missing format {LIBRARY_FORMAT!r})")
        version = data.get("version")
        if version != LIBRARY_VERSION:
            raise LibraryFormatError(f"{source}: library version {version!r} is not supported (this manualbot reads version {LIBRARY_VERSION})")
        lib = cls()
        items = data.get("primitives", [])
        if not isinstance(items, list):
            raise LibraryFormatError(f"{source}: 'primitives' must be a list, got {type(items).__name__}")
        for i, item in enumerate(items):
            if not isinstance(item, dict) or not isinstance(item.get("label"), str) or not item["label"] or not isinstance(item.get("dmp"), dict):
                raise LibraryFormatError(f"{source}: primitive {i} lacks a label or parameters")
            if not isinstance(item.get("meta") or {}, dict):
                raise LibraryFormatError(f"{source}: primitive {item['label']!r} has meta that is not an object")
            if item["label"] in lib:
                raise LibraryFormatError(f"{source}: primitive {item['label']!r} appears twice")
            label, params = item["label"], item["dmp"]
            kind = params.get("kind", "dmp")
            try:
                if kind == "dmp":
                    dmp: DMP | CartesianDMP = DMP.from_dict(params)
                elif kind == "cartesian_dmp":
                    dmp = CartesianDMP.from_dict(params)
                else:
                    raise LibraryFormatError(f"unknown kind {kind!r}")
            except LibraryFormatError as err:
                raise LibraryFormatError(f"{source}: primitive {label!r}: {err}") from None
            lib.add(label, dmp, item.get("meta") or {})
        return lib

    @classmethod
    def load(cls, path: str | Path) -> PrimitiveLibrary:
        path = Path(path)
        return cls.from_dict(limits.read_json(path, LibraryFormatError), source=str(path))


# -- demonstration files -------------------------------------------------------------------


@dataclass(frozen=True)
class DemonstrationData:
    """A demonstration read from CSV: ``t`` (N,), ``Y`` (N, D), column names and units note."""

    t: FloatArray
    Y: FloatArray
    columns: list[str]
    units: str = ""


NON_DIMENSION_COLUMNS = frozenset({"valid", "interpolated"})


def read_demonstration_csv(path: str | Path, columns: Sequence[str] | None = None) -> DemonstrationData:
    """Read a CSV whose header names the columns, ``t`` (seconds) first.

    ``#`` lines are comments (the first one is kept as the units note). Without ``columns``,
    every column but ``t`` and the validity flags is a dimension."""
    path = Path(path)
    try:
        lines = limits.read_bytes(path, limits.MAX_CSV_BYTES, "CSV file").decode("utf-8").splitlines()
    except UnicodeDecodeError:
        raise InvalidDemonstration(f"{path}: not a text CSV file") from None
    comments = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if ln.strip() and not ln.startswith("#")]
    if len(body) < 2:
        raise InvalidDemonstration(f"{path}: needs a header line and at least one row")
    header = [c.strip() for c in body[0].split(",")]
    if header[0] != "t":
        raise InvalidDemonstration(f"{path}: the first column must be 't' (seconds), got {header[0]!r}")
    try:
        data = np.array([[float(v) for v in ln.split(",")] for ln in body[1:]], dtype=np.float64)
    except ValueError as err:
        raise InvalidDemonstration(f"{path}: non-numeric value: {err}") from None
    if data.ndim != 2 or data.shape[1] != len(header):
        raise InvalidDemonstration(f"{path}: rows do not all have the {len(header)} values the header names")
    wanted = list(columns) if columns else [c for c in header[1:] if c not in NON_DIMENSION_COLUMNS]
    missing = [c for c in wanted if c not in header]
    if missing:
        raise InvalidDemonstration(f"{path}: no column(s) {missing}; the header has {header}")
    idx = [header.index(c) for c in wanted]
    units = comments[0].lstrip("# ").strip() if comments else ""
    return DemonstrationData(t=data[:, 0].copy(), Y=np.ascontiguousarray(data[:, idx]), columns=wanted, units=units)


__all__ = [
    "DMP",
    "CartesianDMP",
    "DMPSequence",
    "DemonstrationData",
    "Execution",
    "PoseTrajectory",
    "Primitive",
    "PrimitiveLibrary",
    "Trajectory",
    "read_demonstration_csv",
]

"""The object database of recognition (thesis §4.4): views of known objects with their VFH,
CRH, centroid, view pose and label, plus one surface model per object for pose refinement.

Views are described exactly as :func:`~manualbot.perception.segment_objects` describes a
cluster (voxel grid, radius normals facing the sensor, VFH, CRH about the centroid), so a
cluster and a view of the same object at the same viewpoint get the same histograms. The
database is one ``.npz``-format file; loading checks its format version and that its
descriptor settings are the ones asked for.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from os import PathLike
from pathlib import Path
from typing import Literal

import numpy as np

from manualbot import _core, atomicio, limits
from manualbot.errors import InvalidInput, InvalidParameter, LibraryFormatError, NotFound

from .features import IcpTarget
from .meshes import Mesh, read_mesh, scan_arguments, viewpoints_around

__all__ = ["DescriptorSettings", "ObjectDatabase", "build_database", "describe_view", "FORMAT_VERSION"]

#: Version of the database file layout; :meth:`ObjectDatabase.load` refuses other versions.
FORMAT_VERSION = 1

Metric = Literal["chi_squared", "l1", "l2", "hellinger"]


@dataclass(frozen=True)
class DescriptorSettings:
    """How views and clusters are described (must match between database and scene).

    Attributes:
        voxel_size: voxel grid edge, metres (``segment_objects``'s default 0.005).
        normal_radius: normal-estimation radius, metres (0.03).
        vfh_size_component: VFH size bins filled.
        model_voxel: voxel edge of the per-object surface model used by ICP, metres.
    """

    voxel_size: float = 0.005
    normal_radius: float = 0.03
    vfh_size_component: bool = False
    model_voxel: float = 0.004

    def __post_init__(self) -> None:
        # checked here so a settings file with "abc" or NaN fails on load, not mid-recognition
        for name in ("voxel_size", "normal_radius", "model_voxel"):
            object.__setattr__(self, name, limits.real(name, getattr(self, name), positive=True))
        if not isinstance(self.vfh_size_component, bool | np.bool_):
            raise InvalidParameter(f"vfh_size_component must be true or false, got {self.vfh_size_component!r}")
        object.__setattr__(self, "vfh_size_component", bool(self.vfh_size_component))


def describe_view(points: np.ndarray, settings: DescriptorSettings, normals: np.ndarray | None = None) -> dict:
    """Voxel grid → normals → VFH and CRH of one view in its camera frame (sensor at the origin),
    in Rust (``pointcloud::describe``).

    Returns a dict of ``points`` (voxels), ``normals``, ``vfh`` ``(308,)``, ``crh`` ``(90,)`` and
    ``centroid`` ``(3,)``. Raises :class:`InvalidInput` when the view sees (almost) nothing.
    """
    pts = _points("points", points)
    nrm = None if normals is None else _points("normals", normals)
    vox, nrm, c, h, r = _core._db_describe_view(pts, nrm, settings.voxel_size, settings.normal_radius, settings.vfh_size_component)
    return {"points": vox, "normals": nrm, "centroid": np.asarray(c), "vfh": h, "crh": r}


def _points(name: str, a: np.ndarray) -> np.ndarray:
    """``(N, 3)`` C-contiguous float32."""
    pts = limits.array(name, a, np.float32)
    if pts.size % 3:
        raise InvalidInput(f"{name} must have shape (N, 3), got {pts.shape}")
    return np.ascontiguousarray(pts.reshape(-1, 3))


_METRICS = ("chi_squared", "l1", "l2", "hellinger")


class ObjectDatabase:
    """Views of known objects and their surface models.

    Per view: ``labels[i]``, ``vfh[i]`` ``(308,)``, ``crh[i]`` ``(90,)``, ``centroids[i]``
    (camera frame, metres) and ``view_poses[i]`` ``T_object_camera`` ``(4, 4)``. Per label: a
    model ``(M, 3)`` of surface points in the object frame with normals.
    """

    def __init__(self, settings: DescriptorSettings | None = None) -> None:
        self.settings = settings or DescriptorSettings()
        self.labels: list[str] = []
        self.vfh = np.zeros((0, 308), np.float32)
        self.crh = np.zeros((0, 90), np.float32)
        self.centroids = np.zeros((0, 3), np.float64)
        self.view_poses = np.zeros((0, 4, 4), np.float64)
        self.models: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._model_parts: dict[str, list[np.ndarray]] = {}
        # label -> (the model's point array it was built from, its prepared ICP target)
        self._icp_targets: dict[str, tuple[np.ndarray, IcpTarget]] = {}
        # prepared Rust structures, each with the arrays it was built from (rebuilt when replaced)
        self._recognizer: tuple[tuple, object] | None = None
        self._indexes: dict[str, tuple[np.ndarray, object]] = {}

    def __len__(self) -> int:
        return len(self.labels)

    def icp_target(self, label: str) -> IcpTarget:
        """The surface model of ``label`` prepared for ICP (kd-tree built once, rebuilt only
        when the model is replaced)."""
        if label not in self.models:
            raise NotFound(f"no surface model for {label!r}; the database has {sorted(self.models)}")
        points, normals = self.models[label]
        cached = self._icp_targets.get(label)
        if cached is None or cached[0] is not points:
            cached = (points, IcpTarget(points, normals))
            self._icp_targets[label] = cached
        return cached[1]

    def __getstate__(self) -> dict:
        """Pickles (e.g. to Ray workers) without the prepared Rust structures; they are rebuilt
        on first use."""
        d = dict(self.__dict__)
        d["_icp_targets"], d["_recognizer"], d["_indexes"] = {}, None, {}
        return d

    def _state(self) -> tuple:
        """The arrays the prepared structures depend on (every change replaces one of them)."""
        return (self.vfh, self.crh, self.centroids, self.view_poses, *(a for m in self.models.values() for a in m))

    def recognizer(self) -> _core.Recognizer:
        """The views and object models prepared for :func:`~manualbot.perception.recognition.recognize`
        in Rust (each model's kd-tree, normals and distance field built once, rebuilt only when
        the database changes)."""
        state = self._state()
        if self._recognizer is not None and len(self._recognizer[0]) == len(state) and all(a is b for a, b in zip(self._recognizer[0], state, strict=True)):
            return self._recognizer[1]  # type: ignore[return-value]
        if len(self) == 0:
            raise InvalidInput("the object database is empty")
        names = list(self.models)
        missing = sorted(set(self.labels) - set(names))
        if missing:
            raise InvalidInput(f"views of {missing} but no surface model for them")
        objects = np.array([names.index(lab) for lab in self.labels], np.int64)
        models = [(np.ascontiguousarray(p, np.float32), np.ascontiguousarray(n, np.float32)) for p, n in self.models.values()]
        rec = _core.Recognizer(names, objects, np.ascontiguousarray(self.vfh, np.float32), np.ascontiguousarray(self.crh, np.float32),
                               np.ascontiguousarray(self.centroids, np.float64), np.ascontiguousarray(self.view_poses, np.float64), models)
        self._recognizer = (state, rec)
        return rec

    def __repr__(self) -> str:
        return f"ObjectDatabase({len(self)} views of {sorted(set(self.labels))})"

    @property
    def objects(self) -> list[str]:
        """The labels, in order of first appearance."""
        return list(dict.fromkeys(self.labels))

    def add_view(self, label: str, points: np.ndarray, normals: np.ndarray | None = None, view_pose: np.ndarray | None = None) -> None:
        """Adds one view of ``label``: ``points`` ``(N, 3)`` in the camera frame, metres.

        ``view_pose`` is ``T_object_camera`` (default identity: the object frame is this view's
        camera frame). With ``normals`` the points are taken as already voxelized.
        """
        if not isinstance(label, str) or not label:
            raise InvalidInput(f"label must be a non-empty string, got {label!r}")
        d = describe_view(points, self.settings, normals)
        T = np.eye(4) if view_pose is None else limits.array("view_pose", view_pose, np.float64)
        if T.shape != (4, 4):
            raise InvalidInput(f"view_pose must be a (4, 4) transform, got shape {T.shape}")
        if not np.all(np.isfinite(T)) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
            raise InvalidInput("view_pose must be a rigid 4x4 transform")
        self._append(label, d["vfh"][None], d["crh"][None], d["centroid"][None], T[None],
                     d["points"] @ T[:3, :3].T.astype(np.float32) + T[:3, 3].astype(np.float32))
        self._rebuild_model(label)

    def _append(self, label: str, vfh: np.ndarray, crh: np.ndarray, centroids: np.ndarray, view_poses: np.ndarray, surface: np.ndarray) -> None:
        """Adds described views of ``label`` and their points in the object frame."""
        self.labels += [str(label)] * len(vfh)
        self.vfh = np.vstack([self.vfh, vfh])
        self.crh = np.vstack([self.crh, crh])
        self.centroids = np.vstack([self.centroids, centroids])
        self.view_poses = np.concatenate([self.view_poses, view_poses])
        self._model_parts.setdefault(label, []).append(surface)

    def add_mesh(
        self, label: str, mesh: Mesh, views: int = 80, noise: bool = True, seed: int = 0,
        min_elevation: float = -np.pi / 2, max_elevation: float = np.pi / 2, distance: float = 1.0,
        progress: Callable[[int, int], None] | None = None,
    ) -> int:
        """Virtually scans ``mesh`` from ``views`` viewpoints and adds every view that sees it;
        returns the number added. Scanning, describing the views and the surface model are one
        Rust call (``progress(done, total)`` is called when it returns)."""
        if not isinstance(label, str) or not label:
            raise InvalidInput(f"label must be a non-empty string, got {label!r}")
        mesh_args = scan_arguments(mesh, viewpoints_around(mesh, views, distance, min_elevation, max_elevation), noise=noise, seed=seed)
        s = self.settings
        prior = np.concatenate(self._model_parts[label]) if label in self._model_parts else None
        kept, vfh, crh, centroids, surface, model_points, model_normals = _core._db_scan_object(
            mesh_args, s.voxel_size, s.normal_radius, s.vfh_size_component, s.model_voxel, prior)
        if progress is not None:
            progress(views, views)
        if len(kept) == 0:
            raise InvalidInput(f"no view of mesh {label!r} saw it (is it within {distance} m of the camera range?)")
        self._append(label, vfh, crh, centroids, mesh_args[2][kept], surface)
        self.models[label] = (model_points, model_normals)
        return len(kept)

    def _rebuild_model(self, label: str) -> None:
        self.models[label] = _core._db_surface_model(np.concatenate(self._model_parts[label]), self.settings.model_voxel)

    def merge(self, other: ObjectDatabase) -> None:
        """Adds all views and models of ``other`` (same settings required)."""
        if other.settings != self.settings:
            raise InvalidParameter(f"cannot merge databases with different settings: {self.settings} vs {other.settings}")
        self.labels += other.labels
        self.vfh = np.vstack([self.vfh, other.vfh])
        self.crh = np.vstack([self.crh, other.crh])
        self.centroids = np.vstack([self.centroids, other.centroids])
        self.view_poses = np.concatenate([self.view_poses, other.view_poses])
        for k, model in other.models.items():
            known = k in self._model_parts
            self._model_parts.setdefault(k, []).extend(other._model_parts.get(k, [model[0]]))
            if known:
                self._rebuild_model(k)
            else:
                self.models[k] = model

    def knn(self, vfh: np.ndarray, k: int = 5, metric: Metric = "chi_squared") -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` views nearest to a VFH: ``(indices, distances)``, nearest first, ties by
        index (exact).

        ``metric``: ``chi_squared`` ``Σ (a-b)²/(a+b)``, ``l1``, ``l2``, or ``hellinger``
        ``sqrt(1 - Σ sqrt(â b̂))`` of the sum-normalised histograms. Searched in a kd-tree over
        the histograms (built once per metric, in Rust) whose per-bin node boxes give an exact
        lower bound of each metric, so the answer equals a scan of every view.
        """
        if metric not in _METRICS:
            raise InvalidParameter(f"metric must be chi_squared, l1, l2 or hellinger, got {metric!r}")
        if len(self) == 0:
            raise InvalidInput("the database is empty")
        q = limits.array("vfh", vfh, np.float32).reshape(-1)
        if q.shape != (self.vfh.shape[1],):
            raise InvalidInput(f"vfh must have {self.vfh.shape[1]} bins, got {q.shape}")
        return self.histogram_index(metric).knn(q, limits.count("k", k, limits.MAX_SIZE))

    def histogram_index(self, metric: Metric = "chi_squared") -> _core.HistogramIndex:
        """The kd-tree over the views' VFHs for ``metric`` (built on first use, rebuilt when
        views are added)."""
        cached = self._indexes.get(metric)
        if cached is None or cached[0] is not self.vfh:
            cached = (self.vfh, _core.HistogramIndex(np.ascontiguousarray(self.vfh, np.float32), metric))
            self._indexes[metric] = cached
        return cached[1]  # type: ignore[return-value]

    # -- files -----------------------------------------------------------------------------
    def save(self, path: str | PathLike[str]) -> None:
        """Writes the database to one file (NumPy ``.npz`` layout, any file name)."""
        meta = {"format": "manualbot-object-db", "version": FORMAT_VERSION, "settings": asdict(self.settings),
                "labels": self.labels, "objects": list(self.models)}
        arrays = {"vfh": self.vfh, "crh": self.crh, "centroids": self.centroids, "view_poses": self.view_poses,
                  "meta": np.frombuffer(json.dumps(meta).encode(), np.uint8)}
        for i, (k, (p, n)) in enumerate(self.models.items()):
            arrays[f"model_points_{i}"], arrays[f"model_normals_{i}"] = p, n
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        atomicio.write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | PathLike[str], settings: DescriptorSettings | None = None) -> ObjectDatabase:
        """Reads a database written by :meth:`save`.

        Raises :class:`~manualbot.errors.LibraryFormatError` for a file of another format or
        version, or built with other descriptor settings than ``settings`` (when given).
        """
        p = Path(path)
        meta = _read_meta(p)
        n = len(meta["labels"])
        names = [f"{kind}_{i}" for i in range(len(meta["objects"])) for kind in ("model_points", "model_normals")]
        arrays = limits.read_npz(p, ["vfh", "crh", "centroids", "view_poses", *names], error=LibraryFormatError)
        try:
            stored = DescriptorSettings(**meta["settings"])
        except (TypeError, InvalidParameter) as e:
            raise LibraryFormatError(f"{p}: bad descriptor settings {meta['settings']}: {e}") from None
        if settings is not None and settings != stored:
            raise LibraryFormatError(f"{p}: built with descriptor settings {stored}, expected {settings}")
        db = cls(stored)
        db.labels = list(meta["labels"])
        db.vfh = _member(p, arrays, "vfh", (n, 308), np.float32, histogram=True)
        db.crh = _member(p, arrays, "crh", (n, 90), np.float32)
        db.centroids = _member(p, arrays, "centroids", (n, 3), np.float64)
        db.view_poses = _member(p, arrays, "view_poses", (n, 4, 4), np.float64)
        R = db.view_poses[:, :3, :3]
        rigid = (np.abs(R @ R.transpose(0, 2, 1) - np.eye(3)) <= 1e-4 + 1e-5).all(axis=(1, 2)) & np.isclose(db.view_poses[:, 3], [0, 0, 0, 1]).all(axis=1)
        if not rigid.all():
            raise LibraryFormatError(f"{p}: view_poses[{int(np.argmin(rigid))}] is not a rigid transform")
        for i, k in enumerate(meta["objects"]):
            pts = _member(p, arrays, f"model_points_{i}", (-1, 3), np.float32)
            nrm = _member(p, arrays, f"model_normals_{i}", (len(pts), 3), np.float32)
            db.models[k] = (pts, nrm)
            db._model_parts[k] = [pts]
        return db


def _read_meta(p: Path) -> dict:
    """The JSON ``meta`` member of a database file, its fields checked for type."""
    raw = limits.read_npz(p, ["meta"], error=LibraryFormatError)["meta"]
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise LibraryFormatError(f"{p}: not an object database (meta is not a byte string)")
    try:
        meta = limits.parse_json(raw.tobytes().decode("utf-8"), f"{p}: meta", LibraryFormatError)
    except UnicodeDecodeError:
        raise LibraryFormatError(f"{p}: not an object database (meta is not UTF-8)") from None
    if not isinstance(meta, dict) or meta.get("format") != "manualbot-object-db":
        raise LibraryFormatError(f"{p}: not an object database")
    if meta.get("version") != FORMAT_VERSION:
        raise LibraryFormatError(f"{p}: database version {meta.get('version')!r}, this manualbot reads version {FORMAT_VERSION}")
    for field_name, kind in (("labels", list), ("objects", list), ("settings", dict)):
        if not isinstance(meta.get(field_name), kind):
            raise LibraryFormatError(f"{p}: meta field {field_name!r} must be a {kind.__name__}, got {type(meta.get(field_name)).__name__}")
    for field_name in ("labels", "objects"):
        if not all(isinstance(v, str) and v for v in meta[field_name]):
            raise LibraryFormatError(f"{p}: meta field {field_name!r} must hold non-empty strings")
    if len(set(meta["objects"])) != len(meta["objects"]):
        raise LibraryFormatError(f"{p}: meta field 'objects' names an object twice")
    if len(meta["objects"]) > limits.MAX_ARCHIVE_MEMBERS:
        raise LibraryFormatError(f"{p}: {len(meta['objects'])} objects, over the limit of {limits.MAX_ARCHIVE_MEMBERS}")
    return meta


def _member(p: Path, arrays: dict[str, np.ndarray], name: str, shape: tuple[int, ...], dtype: type, histogram: bool = False) -> np.ndarray:
    """Archive member ``name`` checked for shape (-1: any), numeric dtype and finiteness."""
    a = arrays[name]
    if a.dtype.kind not in "iuf" or a.ndim != len(shape) or any(want not in (-1, got) for want, got in zip(shape, a.shape, strict=True)):
        raise LibraryFormatError(f"{p}: member {name!r} has shape {a.shape} and dtype {a.dtype}, expected {shape} numbers")
    with np.errstate(over="ignore"):
        a = np.ascontiguousarray(a, dtype=dtype)
    if not np.isfinite(a).all():
        raise LibraryFormatError(f"{p}: member {name!r} holds NaN or infinite values")
    if histogram and (a < 0).any():
        raise LibraryFormatError(f"{p}: member {name!r} holds negative histogram bins")
    return a

def _build_one(label: str, mesh: Mesh | str, views: int, settings: DescriptorSettings, seed: int, kwargs: dict) -> ObjectDatabase:
    m = read_mesh(mesh) if isinstance(mesh, str | Path) else mesh
    db = ObjectDatabase(settings)
    db.add_mesh(label, m, views=views, seed=seed, **kwargs)
    return db


def build_database(
    meshes: Mapping[str, Mesh | str | PathLike[str]],
    views: int = 80,
    executor: Literal["local", "ray"] = "local",
    settings: DescriptorSettings | None = None,
    seed: int = 0,
    progress: bool = False,
    ray_address: str | None = None,
    **scan_kwargs: object,
) -> ObjectDatabase:
    """A database of ``views`` virtual scans of each mesh (``{label: Mesh or mesh file}``).

    ``executor="local"`` scans in this process (ray casting parallel in Rust);
    ``executor="ray"`` builds one partial database per mesh as a Ray task (``pip install
    manualbot[distributed]``; connects to ``ray_address`` or the running/auto-started local
    cluster) and merges them. ``progress`` prints a progress bar to stderr.
    """
    st = settings or DescriptorSettings()
    items = [(str(k), str(v) if isinstance(v, PathLike) else v) for k, v in meshes.items()]
    if not items:
        raise InvalidInput("build_database needs at least one mesh")
    db = ObjectDatabase(st)
    if executor == "local":
        for i, (label, mesh) in enumerate(items):
            db.merge(_build_one(label, mesh, views, st, seed + i, dict(scan_kwargs)))
            if progress:
                _bar(i + 1, len(items), label)
    elif executor == "ray":
        try:
            import ray
        except ImportError as e:
            raise InvalidParameter("executor='ray' needs Ray: pip install 'manualbot[distributed]'") from e
        if not ray.is_initialized():
            ray.init(address=ray_address, ignore_reinit_error=True, log_to_driver=False)
        task = ray.remote(_build_one)
        refs = [task.remote(label, mesh, views, st, seed + i, dict(scan_kwargs)) for i, (label, mesh) in enumerate(items)]
        for i, ref in enumerate(refs):
            db.merge(ray.get(ref))
            if progress:
                _bar(i + 1, len(items), items[i][0])
    else:
        raise InvalidParameter(f"executor must be 'local' or 'ray', got {executor!r}")
    return db


def _bar(done: int, total: int, what: str) -> None:
    import sys

    w = 30
    fill = int(w * done / total)
    sys.stderr.write(f"\r[{'#' * fill}{'.' * (w - fill)}] {done}/{total} {what:<20}")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()

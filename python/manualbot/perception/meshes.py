"""Triangle meshes of the thesis's test objects, mesh files, and virtual scanning.

The procedural objects (:func:`cup`, :func:`can`, :func:`box`, :func:`bottle`) are written by
the project with parametric sizes, so recognition works out of the box; users add their own
meshes with :func:`read_mesh` (OBJ, STL, PLY). Object frames: z up, the base on ``z = 0``,
centred on the z axis; metres.

:func:`virtual_scan` renders a mesh from viewpoints on a sphere through a Kinect-like camera by
ray casting in Rust (``pointcloud::scan``), giving partial views exactly as the sensor would.
"""

from __future__ import annotations

import io
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import numpy as np

from manualbot import _core, atomicio, limits
from manualbot.errors import FileFormatError, InvalidInput, InvalidParameter

__all__ = [
    "Mesh", "cup", "can", "box", "bottle", "standard_objects", "read_mesh", "write_mesh", "merge",
    "Camera", "ScanView", "virtual_scan", "scan_poses", "scan_arguments", "viewpoints_around", "sphere_viewpoints",
]


@dataclass
class Mesh:
    """A triangle mesh.

    Attributes:
        vertices: ``(V, 3)`` float64 positions, metres.
        faces: ``(F, 3)`` int64 vertex indices, counter-clockwise seen from outside.
        name: a label (the file stem or the procedural object's name).
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        self.vertices = limits.array("vertices", self.vertices, np.float64, finite=True)
        self.faces = limits.array("faces", self.faces, np.int64)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise InvalidInput(f"vertices must have shape (V, 3), got {self.vertices.shape}")
        if self.faces.ndim != 2 or self.faces.shape[1] != 3:
            raise InvalidInput(f"faces must have shape (F, 3), got {self.faces.shape}")
        if len(self.faces) > limits.MAX_MESH_FACES:
            raise InvalidInput(f"the mesh has {len(self.faces)} faces, over the limit of {limits.MAX_MESH_FACES}")
        wrong = ((self.faces < 0) | (self.faces >= len(self.vertices))).any(axis=1)
        if wrong.any():
            i = int(np.argmax(wrong))
            raise InvalidInput(f"face {i} {self.faces[i].tolist()} refers to a vertex outside 0..{len(self.vertices) - 1}")

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(min, max)`` corners of the axis-aligned bounding box, metres."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def transformed(self, T: np.ndarray) -> Mesh:
        """The mesh moved by the 4x4 transform ``T`` (new frame <- mesh frame)."""
        T = limits.array("T", T, np.float64, finite=True)
        if T.shape != (4, 4):
            raise InvalidInput(f"T must be a (4, 4) transform, got shape {T.shape}")
        return Mesh(self.vertices @ T[:3, :3].T + T[:3, 3], self.faces.copy(), self.name)

    def area(self) -> float:
        """Surface area, square metres."""
        a, b, c = (self.vertices[self.faces[:, i]] for i in range(3))
        return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def merge(meshes: list[Mesh], name: str = "scene") -> Mesh:
    """One mesh holding all of ``meshes`` (e.g. a scene of objects on a table)."""
    if not meshes:
        raise InvalidInput("merge needs at least one mesh")
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=True)]),
        name,
    )


def _lathe(profile: np.ndarray, segments: int, name: str) -> Mesh:
    """Surface of revolution about z of a profile ``(K, 2)`` of ``(r, z)`` from the axis back to
    the axis (r = 0 at both ends), a closed manifold surface."""
    segments = limits.count("segments", segments, limits.MAX_MESH_SEGMENTS, minimum=3)
    z = profile[:, 1]
    inner = profile[1:-1]
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack(
        [inner[:, :1] * np.cos(phi)[None], inner[:, :1] * np.sin(phi)[None], np.repeat(inner[:, 1:2], segments, 1)], axis=-1
    ).reshape(-1, 3)
    bottom, top = np.array([[0.0, 0.0, z[0]]]), np.array([[0.0, 0.0, z[-1]]])
    verts = np.concatenate([bottom, ring, top])
    k = len(inner)
    j = np.arange(segments)
    jn = (j + 1) % segments
    ring_start = 1 + np.arange(k - 1)[:, None] * segments  # each ring and the next: two triangles a quad
    a, b = ring_start + j, ring_start + jn
    c, d = a + segments, b + segments
    last = 1 + (k - 1) * segments
    quads = np.stack([np.stack([a, b, d], axis=-1), np.stack([a, d, c], axis=-1)], axis=1).reshape(-1, 3)
    faces = [np.stack([np.zeros(segments, int), 1 + jn, 1 + j], axis=1), quads,
             np.stack([last + j, last + jn, np.full(segments, len(verts) - 1)], axis=1)]
    return Mesh(verts, np.concatenate(faces), name)


def can(radius: float = 0.033, height: float = 0.122, segments: int = 48) -> Mesh:
    """A closed cylinder (a drinks can), base at ``z = 0``; metres."""
    _positive(radius=radius, height=height)
    return _lathe(np.array([[0, 0], [radius, 0], [radius, height], [0, height]], float), segments, "can")


def bottle(
    radius: float = 0.035, height: float = 0.22, neck_radius: float = 0.013, neck_height: float = 0.06, segments: int = 48
) -> Mesh:
    """A bottle: cylindrical body, a conical shoulder and a capped neck; metres."""
    _positive(radius=radius, height=height, neck_radius=neck_radius, neck_height=neck_height)
    if neck_radius >= radius or neck_height >= 0.7 * height:
        raise InvalidParameter("need neck_radius < radius and neck_height < 0.7 * height")
    body = height - neck_height - 2.0 * (radius - neck_radius)
    if body <= 0:
        raise InvalidParameter("bottle too short for its shoulder")
    prof = [[0, 0], [radius, 0], [radius, body], [neck_radius, height - neck_height], [neck_radius, height], [0, height]]
    return _lathe(np.array(prof, float), segments, "bottle")


def box(size: tuple[float, float, float] = (0.06, 0.095, 0.14)) -> Mesh:
    """A rectangular box of edges ``(x, y, z)``, base at ``z = 0``; metres."""
    sx, sy, sz = (float(s) for s in size)
    _positive(x=sx, y=sy, z=sz)
    c = np.array([[(i & 1), (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], float)
    v = (c - [0.5, 0.5, 0.0]) * [sx, sy, sz]
    f = [[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4], [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]]
    return Mesh(v, np.array(f), "box")


def cup(
    radius: float = 0.04, height: float = 0.095, wall: float = 0.004, handle: bool = True, segments: int = 48
) -> Mesh:
    """An open cup (wall thickness ``wall``) with a ring handle on the +x side; metres."""
    _positive(radius=radius, height=height, wall=wall)
    if wall >= radius / 2 or wall >= height / 4:
        raise InvalidParameter("wall too thick for the cup")
    prof = [[0, 0], [radius, 0], [radius, height], [radius - wall, height], [radius - wall, wall], [0, wall]]
    body = _lathe(np.array(prof, float), segments, "cup")
    if not handle:
        return body
    # a half torus in the x-z plane, its ends sunk into the wall
    R, rt = 0.32 * height, 0.09 * height
    t = np.linspace(-np.pi / 2, np.pi / 2, 25)
    cx, cz = radius - 0.15 * R, 0.52 * height
    centre = np.stack([cx + R * np.cos(t), np.zeros_like(t), cz + R * np.sin(t)], axis=1)
    ts = np.stack([-R * np.sin(t), np.zeros_like(t), R * np.cos(t)], axis=1)
    ts /= np.linalg.norm(ts, axis=1, keepdims=True)
    e2 = np.array([0.0, 1.0, 0.0])
    e1 = np.cross(e2, ts)
    psi = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = centre[:, None] + rt * (np.cos(psi)[None, :, None] * e1[:, None] + 0.6 * np.sin(psi)[None, :, None] * e2)
    m, s = ring.shape[:2]
    verts = np.concatenate([ring.reshape(-1, 3), centre[[0, -1]]])
    j, jn = np.arange(s), (np.arange(s) + 1) % s
    a, b = np.arange(m - 1)[:, None] * s + j, np.arange(m - 1)[:, None] * s + jn
    quads = np.stack([np.stack([a, a + s, b + s], -1), np.stack([a, b + s, b], -1)], axis=1).reshape(-1, 3)
    faces = [quads, np.stack([np.full(s, m * s), jn, j], 1), np.stack([np.full(s, m * s + 1), (m - 1) * s + j, (m - 1) * s + jn], 1)]
    return merge([body, Mesh(verts, np.concatenate(faces))], "cup")


def standard_objects() -> dict[str, Mesh]:
    """The thesis's four test objects at their default sizes: ``{"cup", "can", "box", "bottle"}``."""
    return {"cup": cup(), "can": can(), "box": box(), "bottle": bottle()}


def _positive(**values: float) -> None:
    for k, v in values.items():
        limits.real(f"{k} (metres)", v, positive=True)


# ---------------------------------------------------------------------------------------- files

def read_mesh(path: str | PathLike[str], scale: float | Sequence[float] = 1.0) -> Mesh:
    """Reads a triangle mesh from OBJ, STL (ASCII or binary) or PLY (ASCII or binary little endian).

    Polygons are fan-triangulated. ``scale`` converts file units to metres (0.001 for a file in
    millimetres); three values ``(sx, sy, sz)`` scale each axis of the mesh's frame (an object
    at its true size: a can mesh of radius 3.3 cm and height 12.2 cm with ``(1.27, 1.27, 1.72)``
    is one of 4.2 cm and 21 cm). Raises ``FileNotFoundError``, :class:`~manualbot.errors.FileFormatError`
    naming the file and what is wrong, or :class:`~manualbot.errors.InvalidParameter` for a
    scale that is not 1 or 3 finite numbers > 0.
    """
    factors = limits.array("scale", scale, np.float64).reshape(-1)
    if factors.shape not in ((1,), (3,)) or not (np.isfinite(factors).all() and (factors > 0).all()):
        raise InvalidParameter(f"scale must be 1 or 3 finite numbers > 0, got {factors.tolist()}")
    p = Path(path)
    data = limits.read_bytes(p, limits.MAX_MESH_BYTES, "mesh file")
    ext = p.suffix.lower()
    try:
        if ext in (".obj", ".ply"):
            v, f = _core._pc_parse_mesh(data, str(p), ext == ".obj")  # pointcloud::io_obj / io_ply; errors name the file
        elif ext == ".stl":
            v, f = _read_stl(data)
        else:
            raise FileFormatError(f"{p}: unknown mesh extension {ext!r} (use .obj, .stl or .ply)")
    except (ValueError, IndexError, KeyError, TypeError, OverflowError, UnicodeDecodeError, MemoryError) as e:
        if isinstance(e, FileFormatError):  # the Rust readers name the file themselves
            raise FileFormatError(str(e) if ext in (".obj", ".ply") else f"{p}: {e}") from None
        raise FileFormatError(f"{p}: malformed {ext[1:].upper()} file: {type(e).__name__}: {e}") from None
    if len(v) == 0 or len(f) == 0:
        raise FileFormatError(f"{p}: no {'vertices' if len(v) == 0 else 'faces'}")
    if f.min() < 0 or f.max() >= len(v):
        raise FileFormatError(f"{p}: a face refers to vertex {int(f.max() if f.max() >= len(v) else f.min())} of {len(v)}")
    if len(f) > limits.MAX_MESH_FACES:
        raise FileFormatError(f"{p}: {len(f)} faces, over the limit of {limits.MAX_MESH_FACES}")
    if not np.isfinite(v).all() or not np.isfinite(v * factors).all():
        raise FileFormatError(f"{p}: a vertex coordinate is NaN or infinite")
    return Mesh(v * factors, f, p.stem)


def _read_stl(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    if data[:5].lower() == b"solid" and b"facet" in data[:1000]:
        nums = re.findall(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", data)
        tri = np.array(nums, dtype=np.float64).reshape(-1, 3)
    else:
        if len(data) < 84:
            raise FileFormatError("binary STL shorter than its 84-byte header")
        n = int(np.frombuffer(data, "<u4", 1, 80)[0])
        if len(data) < 84 + 50 * n:
            raise FileFormatError(f"binary STL declares {n} triangles but holds {(len(data) - 84) // 50}")
        rec = np.frombuffer(data, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), n, 84)
        tri = rec["v"].reshape(-1, 3).astype(np.float64)
    if len(tri) % 3:
        raise FileFormatError("STL vertex count is not a multiple of 3")
    v, inv = np.unique(tri, axis=0, return_inverse=True)
    return v, inv.reshape(-1, 3).astype(np.int64)


def write_mesh(path: str | PathLike[str], mesh: Mesh) -> None:
    """Writes ``mesh`` as OBJ, binary STL or binary PLY (by the file extension), metres."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext == ".obj":
        buf = io.StringIO()
        buf.write(f"# {mesh.name}\n")
        np.savetxt(buf, mesh.vertices, fmt="v %.9g %.9g %.9g")
        np.savetxt(buf, mesh.faces + 1, fmt="f %d %d %d")
        atomicio.write_text(p, buf.getvalue())
    elif ext == ".stl":
        tri = mesh.vertices[mesh.faces].astype("<f4")
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        rec = np.zeros(len(tri), np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
        rec["n"], rec["v"] = n, tri
        atomicio.write_bytes(p, b"manualbot".ljust(80, b" ") + np.uint32(len(tri)).tobytes() + rec.tobytes())
    elif ext == ".ply":
        head = (
            f"ply\nformat binary_little_endian 1.0\nelement vertex {len(mesh.vertices)}\nproperty float x\n"
            f"property float y\nproperty float z\nelement face {len(mesh.faces)}\nproperty list uchar int vertex_indices\nend_header\n"
        )
        fr = np.zeros(len(mesh.faces), np.dtype([("k", "u1"), ("i", "<i4", 3)]))
        fr["k"], fr["i"] = 3, mesh.faces
        atomicio.write_bytes(p, head.encode() + mesh.vertices.astype("<f4").tobytes() + fr.tobytes())
    else:
        raise InvalidParameter(f"unknown mesh extension {ext!r} (use .obj, .stl or .ply)")


# ------------------------------------------------------------------------------------- scanning

@dataclass(frozen=True)
class Camera:
    """A pinhole depth camera (x right, y down, z forward); pixels and metres."""

    width: int = 640
    height: int = 480
    fx: float = 525.0
    fy: float = 525.0
    cx: float = 319.5
    cy: float = 239.5
    min_depth: float = 0.4
    max_depth: float = 8.0

    @classmethod
    def kinect(cls) -> Camera:
        """The Kinect v1 depth camera: 640×480, f = 525 px, 0.4–8 m."""
        return cls()

    def _tuple(self) -> tuple:
        return (limits.count("camera width", self.width, 16384, 1), limits.count("camera height", self.height, 16384, 1),
                limits.real("fx", self.fx, positive=True), limits.real("fy", self.fy, positive=True),
                limits.real("cx", self.cx), limits.real("cy", self.cy),
                limits.real("min_depth", self.min_depth, nonnegative=True), limits.real("max_depth", self.max_depth, positive=True))


@dataclass
class ScanView:
    """One rendered view.

    Attributes:
        points: ``(N, 3)`` float32 hits in the camera frame, metres.
        pose: ``(4, 4)`` ``T_mesh_camera``, the camera in the mesh frame.
        pixels: ``(N,)`` int64 pixel index ``v * width + u`` of each point.
    """

    points: np.ndarray
    pose: np.ndarray
    pixels: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


def sphere_viewpoints(
    views: int, radius: float, center: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
    min_elevation: float = -np.pi / 2, max_elevation: float = np.pi / 2,
) -> np.ndarray:
    """``(views, 4, 4)`` camera poses on a sphere (Fibonacci lattice) looking at ``center``.

    Elevations in radians above the x-y plane; image "up" points towards +z.
    """
    c = limits.array("center", center, np.float64, finite=True).reshape(-1)
    if c.shape != (3,):
        raise InvalidInput(f"center must have 3 values, got {c.shape}")
    return _core._scan_viewpoints(limits.count("views", views, limits.MAX_VIEWS, 1), limits.real("radius", radius, positive=True),
                                  [float(x) for x in c], limits.real("min_elevation", min_elevation), limits.real("max_elevation", max_elevation))


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera pose ``T_world_camera`` (4x4, metres) at ``eye`` looking at ``target``: optical
    frame (z forward, x right, y down), image "up" towards world +z. ``eye`` above ``target``
    but not straight above it (the horizontal direction would be undefined)."""
    eye, target = (limits.array(name, v, np.float64, ndim=1, finite=True) for name, v in (("eye", eye), ("target", target)))
    if eye.shape != (3,) or target.shape != (3,):
        raise InvalidInput(f"eye and target must be 3-D points, got {eye.shape} and {target.shape}")
    z = target - eye
    x = np.cross(z, [0.0, 0.0, 1.0])
    if not (np.linalg.norm(z) > 0 and np.linalg.norm(x) > 1e-12 * np.linalg.norm(z)):
        raise InvalidInput("look_at needs an eye apart from the target and not straight above or below it")
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, eye
    return T


def scan_arguments(
    mesh: Mesh, poses: np.ndarray, camera: Camera | None = None, noise: bool = True, seed: int = 0,
    sigma_coefficient: float = 2.85e-3, quantize: bool = True,
) -> tuple:
    """The checked ``(vertices, faces, poses (P, 4, 4), camera, noise)`` the scanning bindings
    take (see :func:`scan_poses`)."""
    cam = Camera.kinect() if camera is None else camera
    if not isinstance(cam, Camera):
        raise InvalidInput(f"camera must be a Camera, got {type(cam).__name__}")
    if not isinstance(mesh, Mesh):
        raise InvalidInput(f"mesh must be a Mesh, got {type(mesh).__name__}")
    P = limits.array("poses", poses, np.float64)
    if P.size % 16 or P.size == 0:
        raise InvalidInput(f"poses must be (4, 4) or (P, 4, 4), got shape {P.shape}")
    P = np.ascontiguousarray(P.reshape(-1, 4, 4))
    limits.count("the number of poses", len(P), limits.MAX_VIEWS)
    nz = (limits.real("sigma_coefficient", sigma_coefficient, nonnegative=True), (0.075, 0.125) if quantize else None,
          limits.integer("seed", seed, 0, limits.MAX_U64)) if noise else None
    return mesh.vertices, mesh.faces, P, cam._tuple(), nz


def scan_poses(
    mesh: Mesh, poses: np.ndarray, camera: Camera | None = None, noise: bool = True, seed: int = 0,
    sigma_coefficient: float = 2.85e-3, quantize: bool = True,
) -> list[ScanView]:
    """Renders ``mesh`` from given camera poses ``T_mesh_camera`` (``(4, 4)`` or ``(P, 4, 4)``).

    With ``noise`` the depth gets Kinect-like error: Gaussian σ = ``sigma_coefficient``·z² m and
    (``quantize``) 1/8-pixel disparity steps over a 7.5 cm baseline. Deterministic per ``seed``.
    Raises :class:`~manualbot.errors.InvalidInput` for an empty, huge (> 5 M faces), non-finite
    or non-manifold mesh.
    """
    args = scan_arguments(mesh, poses, camera, noise, seed, sigma_coefficient, quantize)
    out = _core._scan_virtual(args)
    return [ScanView(pts, args[2][i].copy(), px) for i, (pts, px) in enumerate(out)]


def viewpoints_around(mesh: Mesh, views: int, distance: float, min_elevation: float = -np.pi / 2, max_elevation: float = np.pi / 2) -> np.ndarray:
    """``(views, 4, 4)`` camera poses on a sphere of ``distance`` metres around the mesh's
    bounding-box centre, looking at it (elevations in radians)."""
    if not isinstance(mesh, Mesh):
        raise InvalidInput(f"mesh must be a Mesh, got {type(mesh).__name__}")
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise InvalidInput(f"mesh {mesh.name!r} is empty ({len(mesh.vertices)} vertices, {len(mesh.faces)} faces)")
    lo, hi = mesh.bounds
    return sphere_viewpoints(views, distance, (lo + hi) / 2, min_elevation, max_elevation)


def virtual_scan(
    mesh: Mesh, views: int = 80, camera: Camera | None = None, noise: bool = True, distance: float = 1.0,
    min_elevation: float = -np.pi / 2, max_elevation: float = np.pi / 2, seed: int = 0,
) -> list[ScanView]:
    """Partial views of ``mesh`` from ``views`` viewpoints on a sphere of ``distance`` metres
    around its bounding-box centre (elevations limited to ``min_elevation..max_elevation``,
    radians), as a Kinect-like ``camera`` (default :meth:`Camera.kinect`) would see them.

    Views that see nothing are returned with zero points (the caller decides).
    """
    return scan_poses(mesh, viewpoints_around(mesh, views, distance, min_elevation, max_elevation), camera, noise=noise, seed=seed)

"""An MJCF model read without a simulator: bodies, joints, geoms and sites, and their poses.

The robot is given an appliance's model (the CAD it was made from, as a task folder's MJCF
file). This module reads that file as data — the kinematic tree, the solids and the named
frames — so the robot can pose the model and render it (:mod:`manualbot.model_render`) without
the simulator. It follows MJCF's rules for what it reads:

- orientations as ``quat``, ``axisangle``, ``euler`` (the compiler's ``eulerseq``), ``xyaxes``
  or ``zaxis``; angles in the compiler's unit;
- ``<default>`` classes (nested, ``class`` and ``childclass``) and ``<frame>`` elements;
- geoms ``box``, ``sphere``, ``capsule``, ``cylinder``, ``ellipsoid`` and ``mesh`` (OBJ, STL or
  PLY assets with ``scale``, or inline ``vertex``/``face``), with ``fromto``; a geom whose colour
  is fully transparent is not drawn (as MuJoCo does not draw it);
- ``hinge`` and ``slide`` joints (``pos``, ``axis``, ``range``, ``ref``).

Anything else that would change where a solid is (``plane``, ``hfield`` or ``sdf`` geoms, ``ball``
or ``free`` joints) is refused with :class:`~manualbot.errors.TaskFormatError` naming the
element, rather than drawn wrongly. Units: metres, radians (degrees when the compiler says so).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from manualbot.errors import NotFound, TaskFormatError
from manualbot.kinematics import quaternion_to_matrix
from manualbot.perception.meshes import Mesh, read_mesh

#: MuJoCo's default geom colour; a geom that keeps it shows its material's colour.
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)
_SIZES = {"box": 3, "sphere": 1, "capsule": 2, "cylinder": 2, "ellipsoid": 3}
_REFUSED_GEOMS = ("plane", "hfield", "sdf")


@dataclass(frozen=True)
class Body:
    """A body: its parent's index (−1 for the model's top body), its pose in the parent's frame
    (4x4) and the indices of the joints that move it, in order."""

    name: str
    parent: int
    T_parent_body: np.ndarray
    joints: tuple[int, ...]


@dataclass(frozen=True)
class Joint:
    """A hinge (rotation about ``axis`` through ``pos``) or slide (translation along ``axis``),
    in its body's frame; ``range`` in radians or metres, ``ref`` the value at which the body
    stands at its declared pose."""

    name: str
    body: int
    kind: str
    pos: np.ndarray
    axis: np.ndarray
    range: tuple[float, float] | None
    ref: float


@dataclass(frozen=True)
class Geom:
    """A visible solid: ``kind`` and ``params`` as :class:`manualbot._core.SolidSet` takes them
    (half sizes, radii; a mesh geom's ``params`` is ``(0,)`` and its ``mesh`` holds the
    vertices in the geom's frame), its pose in its body's frame and its colour."""

    name: str
    body: int
    kind: str
    params: tuple[float, ...]
    T_body_geom: np.ndarray
    rgba: tuple[float, float, float, float]
    mesh: Mesh | None = None


@dataclass(frozen=True)
class Site:
    """A named frame on a body (pose in the body's frame)."""

    name: str
    body: int
    T_body_site: np.ndarray


@dataclass(frozen=True)
class MjcfModel:
    """The kinematic tree and solids of one MJCF model (see module doc)."""

    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    geoms: tuple[Geom, ...]
    sites: tuple[Site, ...]
    _joint_index: dict[str, int] = field(repr=False, default_factory=dict)
    _site_index: dict[str, int] = field(repr=False, default_factory=dict)

    @classmethod
    def read(cls, text: str, base_dir: Path, where: str = "model") -> MjcfModel:
        """Reads MJCF ``text``; mesh files resolve against ``base_dir``. Raises
        :class:`~manualbot.errors.TaskFormatError` naming ``where`` and the element."""
        if "<!DOCTYPE" in text or "<!ENTITY" in text:  # entity expansion is a way to exhaust memory
            raise TaskFormatError(f"{where}: DTDs and entities are not allowed in a model")
        try:
            root = ET.fromstring(text)
        except ET.ParseError as err:
            raise TaskFormatError(f"{where}: not well-formed XML: {err}") from err
        return _Reader(root, base_dir, where).model()

    def joint(self, name: str) -> Joint:
        if name not in self._joint_index:
            raise NotFound(f"the model has no joint {name!r} (joints: {', '.join(self._joint_index) or 'none'})")
        return self.joints[self._joint_index[name]]

    def site(self, name: str) -> Site:
        if name not in self._site_index:
            raise NotFound(f"the model has no site {name!r} (sites: {', '.join(self._site_index) or 'none'})")
        return self.sites[self._site_index[name]]

    def body_poses(self, T_world_model: np.ndarray, qpos: dict[str, float] | None = None) -> np.ndarray:
        """(B, 4, 4) world poses of the bodies with the model's frame at ``T_world_model`` and the
        joints named in ``qpos`` at those values (others at their ``ref``). Batched: one product
        per joint slot and per tree level, not per body."""
        qpos = qpos or {}
        unknown = set(qpos) - set(self._joint_index)
        if unknown:
            raise NotFound(f"the model has no joint {sorted(unknown)[0]!r}")
        local = np.stack([b.T_parent_body for b in self.bodies]) if self.bodies else np.zeros((0, 4, 4))
        motions = self._joint_motions(np.array([qpos.get(j.name, j.ref) - j.ref for j in self.joints], float))
        for slot in range(max((len(b.joints) for b in self.bodies), default=0)):  # a body's joints act in order
            moved = [i for i, b in enumerate(self.bodies) if len(b.joints) > slot]
            local[moved] = local[moved] @ motions[[self.bodies[i].joints[slot] for i in moved]]
        level = [0] * len(self.bodies)
        for i, b in enumerate(self.bodies):  # parents come before their children
            level[i] = 0 if b.parent < 0 else level[b.parent] + 1
        out = np.empty_like(local)
        parents = np.array([b.parent for b in self.bodies], dtype=np.int64)
        for d in range(max(level, default=-1) + 1):
            idx = np.flatnonzero(np.asarray(level) == d)
            base = np.asarray(T_world_model, float)[None] if d == 0 else out[parents[idx]]
            out[idx] = base @ local[idx]
        return out

    def _joint_motions(self, q: np.ndarray) -> np.ndarray:
        """(J, 4, 4) motion of each joint's body at offsets ``q`` (J,) from its ``ref``: a turn
        about the axis through the joint's position, or a slide along it."""
        n = len(self.joints)
        T = np.repeat(np.eye(4)[None], n, axis=0)
        if n == 0:
            return T
        axis = np.stack([j.axis for j in self.joints])
        pos = np.stack([j.pos for j in self.joints])
        hinge = np.array([j.kind == "hinge" for j in self.joints])
        K = np.zeros((n, 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
        K -= np.transpose(K, (0, 2, 1))
        th = np.where(hinge, q, 0.0)[:, None, None]
        R = np.eye(3)[None] + np.sin(th) * K + (1.0 - np.cos(th)) * (K @ K)
        T[:, :3, :3] = R
        T[:, :3, 3] = np.where(hinge[:, None], pos - np.einsum("nij,nj->ni", R, pos), axis * q[:, None])
        return T

    def geom_poses(self, body_poses: np.ndarray) -> np.ndarray:
        """(G, 4, 4) world poses of the geoms, from :meth:`body_poses`."""
        if not self.geoms:
            return np.zeros((0, 4, 4))
        return body_poses[[g.body for g in self.geoms]] @ np.stack([g.T_body_geom for g in self.geoms])

    def site_pose(self, name: str, body_poses: np.ndarray) -> np.ndarray:
        """4x4 world pose of site ``name``, from :meth:`body_poses`."""
        s = self.site(name)
        return body_poses[s.body] @ s.T_body_site

    def subtree(self, body: int) -> list[int]:
        """``body`` and every body below it."""
        inside = {body}
        for i, b in enumerate(self.bodies):
            if b.parent in inside:
                inside.add(i)
        return sorted(inside)


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b``."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if np.linalg.norm(v) < 1e-12:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


class _Reader:
    def __init__(self, root: ET.Element, base_dir: Path, where: str) -> None:
        if root.tag != "mujoco":
            raise TaskFormatError(f"{where}: the root element must be <mujoco>, got <{root.tag}>")
        self.root, self.base_dir, self.where = root, base_dir, where
        comp = root.find("compiler")
        self.degrees = comp is None or comp.get("angle", "degree") == "degree"
        self.eulerseq = "xyz" if comp is None else comp.get("eulerseq", "xyz")
        if len(self.eulerseq) != 3 or any(c not in "xyzXYZ" for c in self.eulerseq):
            raise TaskFormatError(f"{where}: <compiler eulerseq={self.eulerseq!r}> must be 3 of x y z X Y Z")
        self.defaults: dict[str, tuple[str | None, dict[str, dict[str, str]]]] = {}
        for d in root.findall("default"):
            self._read_default(d, None)
        self.materials = {m.get("name", ""): m for m in root.iter("material")}
        self.mesh_assets = {m.get("name") or Path(m.get("file", "")).stem: m for m in root.findall("asset/mesh")}
        self.meshes: dict[str, Mesh] = {}
        self.bodies: list[Body] = []
        self.joints: list[Joint] = []
        self.geoms: list[Geom] = []
        self.sites: list[Site] = []

    # --- defaults -------------------------------------------------------------------------
    def _read_default(self, el: ET.Element, parent: str | None) -> None:
        name = el.get("class", "main")
        if name in self.defaults:
            raise TaskFormatError(f"{self.where}: <default class={name!r}> is declared twice")
        self.defaults[name] = (parent, {c.tag: dict(c.attrib) for c in el if c.tag != "default"})
        for c in el.findall("default"):
            self._read_default(c, name)

    def _attrs(self, el: ET.Element, cls: str) -> dict[str, str]:
        """The element's attributes over its class's defaults (and theirs, up the class tree)."""
        cls = el.get("class", cls)
        if cls not in self.defaults and cls != "main":
            raise TaskFormatError(f"{self.where}: <{el.tag} class={cls!r}>: no such default class")
        chain: list[dict[str, str]] = []
        c: str | None = cls
        while c is not None and c in self.defaults:
            parent, by_tag = self.defaults[c]
            chain.append(by_tag.get(el.tag, {}))
            c = parent
        out: dict[str, str] = {}
        for d in reversed(chain):
            out.update(d)
        out.update(el.attrib)
        return out

    # --- numbers and frames ---------------------------------------------------------------
    def _vec(self, a: dict[str, str], key: str, n: int, default: tuple[float, ...] | None, tag: str) -> np.ndarray:
        if key not in a:
            if default is None:
                raise TaskFormatError(f"{self.where}: <{tag}> needs {key}=")
            return np.array(default, float)
        try:
            v = np.array([float(x) for x in a[key].split()], float)
        except ValueError:
            raise TaskFormatError(f"{self.where}: <{tag} {key}={a[key]!r}> is not a list of numbers") from None
        if len(v) != n or not np.isfinite(v).all():
            raise TaskFormatError(f"{self.where}: <{tag} {key}={a[key]!r}> must be {n} finite numbers")
        return v

    def _angle(self, v: float) -> float:
        return math.radians(v) if self.degrees else v

    def _frame(self, a: dict[str, str], tag: str) -> np.ndarray:
        """The 4x4 pose of an element from ``pos`` and its one orientation attribute."""
        T = np.eye(4)
        T[:3, 3] = self._vec(a, "pos", 3, (0.0, 0.0, 0.0), tag)
        given = [k for k in ("quat", "axisangle", "euler", "xyaxes", "zaxis") if k in a]
        if len(given) > 1:
            raise TaskFormatError(f"{self.where}: <{tag}> has several orientations ({', '.join(given)}); give one")
        if given:
            T[:3, :3] = self._orientation(a, given[0], tag)
        return T

    def _orientation(self, a: dict[str, str], kind: str, tag: str) -> np.ndarray:
        if kind == "quat":
            q = self._vec(a, "quat", 4, None, tag)
            n = np.linalg.norm(q)
            if n < 1e-12:
                raise TaskFormatError(f"{self.where}: <{tag} quat> is zero")
            return quaternion_to_matrix(q / n)
        if kind == "axisangle":
            v = self._vec(a, "axisangle", 4, None, tag)
            return _axis_rotation(self._unit(v[:3], tag, "axisangle"), self._angle(float(v[3])))
        if kind == "euler":
            e = self._vec(a, "euler", 3, None, tag)
            R = np.eye(3)
            for ax, ang in zip(self.eulerseq, e):
                Ri = _axis_rotation(np.eye(3)["xyz".index(ax.lower())], self._angle(float(ang)))
                R = R @ Ri if ax.islower() else Ri @ R  # lower case: axes that turn with the frame
            return R
        if kind == "xyaxes":
            v = self._vec(a, "xyaxes", 6, None, tag)
            x = self._unit(v[:3], tag, "xyaxes")
            y = v[3:] - np.dot(v[3:], x) * x
            y = self._unit(y, tag, "xyaxes")
            return np.column_stack([x, y, np.cross(x, y)])
        z = self._unit(self._vec(a, "zaxis", 3, None, tag), tag, "zaxis")
        return _rotation_between(np.array([0.0, 0.0, 1.0]), z)

    def _unit(self, v: np.ndarray, tag: str, key: str) -> np.ndarray:
        n = float(np.linalg.norm(v))
        if n < 1e-12:
            raise TaskFormatError(f"{self.where}: <{tag} {key}> has a zero axis")
        return v / n

    # --- the tree -------------------------------------------------------------------------
    def model(self) -> MjcfModel:
        wb = self.root.find("worldbody")
        if wb is None:
            raise TaskFormatError(f"{self.where}: no <worldbody>")
        self._children(wb, -1, np.eye(4), "main")
        return MjcfModel(tuple(self.bodies), tuple(self.joints), tuple(self.geoms), tuple(self.sites),
                         {j.name: i for i, j in enumerate(self.joints)}, {s.name: i for i, s in enumerate(self.sites)})

    def _children(self, el: ET.Element, body: int, T_body_frame: np.ndarray, cls: str) -> None:
        """Reads the geoms, sites, bodies and frames in ``el``; ``T_body_frame`` is where ``el``'s
        frame sits in the body ``body`` (a ``<frame>`` only offsets its children)."""
        for c in el:
            if c.tag == "body":
                a = self._attrs(c, cls)
                self._body(c, body, T_body_frame @ self._frame(a, "body"), c.get("childclass", cls))
            elif c.tag == "frame":
                a = self._attrs(c, cls)
                self._children(c, body, T_body_frame @ self._frame(a, "frame"), c.get("childclass", cls))
            elif c.tag == "geom":
                self._geom(c, body, T_body_frame, cls)
            elif c.tag == "site":
                if body < 0:
                    raise TaskFormatError(f"{self.where}: site {c.get('name', '?')!r} is in <worldbody> itself; put it "
                                          "in the appliance's body")
                a = self._attrs(c, cls)
                self.sites.append(Site(c.get("name", f"site{len(self.sites)}"), body, T_body_frame @ self._frame(a, "site")))
            elif c.tag in ("joint", "freejoint"):
                if body < 0:
                    raise TaskFormatError(f"{self.where}: <{c.tag}> outside a body")

    def _body(self, el: ET.Element, parent: int, T_parent_body: np.ndarray, cls: str) -> None:
        index = len(self.bodies)
        name = el.get("name", f"body{index}")
        joints: list[int] = []
        for j in el:
            if j.tag == "freejoint":
                raise TaskFormatError(f"{self.where}: body {name!r} has a free joint: an appliance's parts must be "
                                      "hinged or sliding")
            if j.tag != "joint":
                continue
            a = self._attrs(j, cls)
            kind = a.get("type", "hinge")
            if kind not in ("hinge", "slide"):
                raise TaskFormatError(f"{self.where}: joint {a.get('name', '?')!r} is a {kind} joint; the robot's "
                                      "model reader takes hinge and slide joints")
            rng = None
            if "range" in a and a.get("limited", "auto") != "false":
                lo, hi = self._vec(a, "range", 2, None, "joint")
                rng = (self._angle(lo), self._angle(hi)) if kind == "hinge" else (float(lo), float(hi))
            ref = float(a.get("ref", "0"))
            joints.append(len(self.joints))
            self.joints.append(Joint(a.get("name", f"joint{len(self.joints)}"), index, kind,
                                     self._vec(a, "pos", 3, (0.0, 0.0, 0.0), "joint"),
                                     self._unit(self._vec(a, "axis", 3, (0.0, 0.0, 1.0), "joint"), "joint", "axis"),
                                     rng, self._angle(ref) if kind == "hinge" else ref))
        self.bodies.append(Body(name, parent, T_parent_body, tuple(joints)))
        self._children(el, index, np.eye(4), cls)

    def _geom(self, el: ET.Element, body: int, T_body_frame: np.ndarray, cls: str) -> None:
        a = self._attrs(el, cls)
        name = a.get("name", f"geom{len(self.geoms)}")
        tag = f"geom {name!r}"
        kind = a.get("type", "sphere")
        if kind in _REFUSED_GEOMS:
            raise TaskFormatError(f"{self.where}: {tag} is a {kind}; the robot's model reader draws box, sphere, "
                                  "capsule, cylinder, ellipsoid and mesh geoms")
        if kind not in _SIZES and kind != "mesh":
            raise TaskFormatError(f"{self.where}: {tag} has unknown type {kind!r}")
        rgba = self._rgba(a, tag)
        if body < 0:
            raise TaskFormatError(f"{self.where}: {tag} is in <worldbody> itself; put it in the appliance's body")
        if rgba[3] == 0.0:
            return  # not drawn
        T = T_body_frame @ self._frame(a, "geom")
        if kind == "mesh":
            mesh = self._mesh(a.get("mesh", ""), tag)
            self.geoms.append(Geom(name, body, "mesh", (0.0,), T, rgba, mesh))
            return
        size = self._vec(a, "size", len(a.get("size", "").split()) or 1, None, "geom") if "size" in a else None
        if "fromto" in a:
            ft = self._vec(a, "fromto", 6, None, "geom")
            d = ft[:3] - ft[3:]  # MuJoCo turns z towards "from" (it matters for a box's roll)
            half = float(np.linalg.norm(d)) / 2
            if half < 1e-12:
                raise TaskFormatError(f"{self.where}: {tag} has a zero-length fromto")
            T = T_body_frame.copy()
            T[:3, 3] = T_body_frame[:3, :3] @ ((ft[:3] + ft[3:]) / 2) + T_body_frame[:3, 3]
            T[:3, :3] = T_body_frame[:3, :3] @ _rotation_between(np.array([0.0, 0.0, 1.0]), d / (2 * half))
            need = {"capsule": 1, "cylinder": 1, "box": 2, "ellipsoid": 2}.get(kind)
            if need is None:
                raise TaskFormatError(f"{self.where}: {tag}: fromto applies to capsule, cylinder, box and ellipsoid")
            if size is None or len(size) < need:
                raise TaskFormatError(f"{self.where}: {tag} needs {need} size value(s) with fromto")
            params = (float(size[0]), half) if need == 1 else (float(size[0]), float(size[1]), half)
        else:
            n = _SIZES[kind]
            if size is None or len(size) < n:
                raise TaskFormatError(f"{self.where}: {tag} ({kind}) needs size= with {n} value(s)")
            params = tuple(float(s) for s in size[:n])
        if not all(p > 0 for p in params):
            raise TaskFormatError(f"{self.where}: {tag} has a size that is not > 0: {params}")
        self.geoms.append(Geom(name, body, kind, params, T, rgba))

    def _rgba(self, a: dict[str, str], tag: str) -> tuple[float, float, float, float]:
        own = tuple(self._vec(a, "rgba", 4, _DEFAULT_RGBA, tag))
        mat = a.get("material")
        if own != _DEFAULT_RGBA or mat is None:
            return own  # type: ignore[return-value]
        if mat not in self.materials:
            raise TaskFormatError(f"{self.where}: {tag} uses material {mat!r}, which is not declared")
        m = self._attrs(self.materials[mat], "main")
        return tuple(self._vec(m, "rgba", 4, (1.0, 1.0, 1.0, 1.0), f"material {mat!r}"))  # type: ignore[return-value]

    def _mesh(self, name: str, tag: str) -> Mesh:
        if name in self.meshes:
            return self.meshes[name]
        if name not in self.mesh_assets:
            raise TaskFormatError(f"{self.where}: {tag} uses mesh {name!r}, which is not declared in <asset>")
        a = self._attrs(self.mesh_assets[name], "main")
        scale = self._vec(a, "scale", 3, (1.0, 1.0, 1.0), f"mesh {name!r}")
        if "file" in a:
            mesh = read_mesh(self.base_dir / a["file"], scale)
        elif "vertex" in a and "face" in a:
            try:
                v = np.array([float(x) for x in a["vertex"].split()], float).reshape(-1, 3) * scale
                f = np.array([int(x) for x in a["face"].split()], np.int64).reshape(-1, 3)
            except ValueError:
                raise TaskFormatError(f"{self.where}: mesh {name!r}: vertex= needs triples of numbers and face= "
                                      "triples of vertex indices") from None
            if len(f) and (f.min() < 0 or f.max() >= len(v)):
                raise TaskFormatError(f"{self.where}: mesh {name!r}: a face refers to a vertex that is not there")
            mesh = Mesh(v, f, name)
        else:
            raise TaskFormatError(f"{self.where}: mesh {name!r} needs file= or vertex= and face= (a convex hull of "
                                  "vertices alone is not read)")
        self.meshes[name] = mesh
        return mesh


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


__all__ = ["MjcfModel", "Body", "Joint", "Geom", "Site"]

"""``manualbot model``: an appliance model (MJCF) as the robot reads it, and what its camera sees of it."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from manualbot.atomicio import atomic_path
from manualbot.commands.common import add_json, float_range, input_file, output_file, print_json
from manualbot.errors import FileFormatError, InvalidInput
from manualbot.limits import read_bytes
from manualbot.mjcf import MjcfModel
from manualbot.model_render import ModelRenderer
from manualbot.robot.camera import CameraInfo, look_at
from manualbot.task_folder import MAX_MODEL_BYTES

finite = float_range()


def register(subparsers: argparse._SubParsersAction) -> None:
    help_text = "read an appliance's MJCF model as the robot does (no simulator); list it, render its depth"
    p = subparsers.add_parser("model", help=help_text, description=help_text + ". Checks that the robot can read "
                              "what a task folder's appliance.xml declares.")
    p.add_argument("mjcf", type=Path, help="the model (a task folder's appliance .xml; meshes resolve beside it)")
    p.add_argument("--joint", action="append", default=[], metavar="NAME=VALUE",
                   help="pose a joint (rad for hinges, m for slides); repeatable")
    p.add_argument("--depth", type=Path, metavar="OUT.png",
                   help="write the depth a 640x480 Kinect-like camera sees (16-bit PNG, millimetres, 0 = nothing)")
    p.add_argument("--eye", type=finite, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="camera position in the model's frame, m (default: 1.2 m in front of the model, 0.8 m up)")
    p.add_argument("--target", type=finite, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="the point the camera looks at, m (default: the model's centre)")
    add_json(p, "the bodies, joints, geoms and sites (and the depth image's coverage)")
    p.set_defaults(run=_run)


def _joints(items: list[str], model: MjcfModel) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise InvalidInput(f"--joint takes NAME=VALUE, got {item!r}")
        try:
            out[name] = float(value)
        except ValueError:
            raise InvalidInput(f"--joint {name}: {value!r} is not a number") from None
        model.joint(name)  # NotFound names the joints there are
    return out


def _run(args: argparse.Namespace) -> int:
    path = input_file(args.mjcf, "MJCF model")
    try:
        text = read_bytes(path, MAX_MODEL_BYTES, "MJCF model").decode("utf-8")
    except UnicodeDecodeError as err:
        raise FileFormatError(f"{path}: not UTF-8 text: {err}") from None
    model = MjcfModel.read(text, path.parent, str(path))
    qpos = _joints(args.joint, model)
    bodies = model.body_poses(np.eye(4), qpos)
    result: dict[str, object] = {
        "model": str(path),
        "bodies": [{"name": b.name, "parent": model.bodies[b.parent].name if b.parent >= 0 else None,
                    "joints": [model.joints[j].name for j in b.joints]} for b in model.bodies],
        "joints": [{"name": j.name, "body": model.bodies[j.body].name, "type": j.kind, "axis": j.axis.tolist(),
                    "range": list(j.range) if j.range is not None else None} for j in model.joints],
        "geoms": [{"name": g.name, "body": model.bodies[g.body].name, "type": g.kind,
                   "params": list(g.params) if g.mesh is None else None,
                   "triangles": int(len(g.mesh.faces)) if g.mesh is not None else None} for g in model.geoms],
        "sites": [{"name": s.name, "body": model.bodies[s.body].name,
                   "position_m": model.site_pose(s.name, bodies)[:3, 3].tolist()} for s in model.sites],
    }
    if args.depth is not None:
        out = output_file(args.depth, "depth image")
        corners = np.concatenate([T[:3, 3][None] for T in model.geom_poses(bodies)]) if model.geoms else np.zeros((1, 3))
        centre = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
        eye = np.asarray(args.eye, float) if args.eye is not None else centre + np.array([-1.2, -0.2, 0.8])
        target = np.asarray(args.target, float) if args.target is not None else centre
        if np.linalg.norm(target - eye) < 1e-6:
            raise InvalidInput("--eye and --target must differ")
        camera = CameraInfo("kinect", 640, 480, 525.0, 525.0, 319.5, 239.5, look_at(eye, target))
        depth, seen = ModelRenderer(model).render(bodies, camera)
        mm = np.round(depth * 1000.0).clip(0, 65535).astype(np.uint16)
        with atomic_path(out, ".png") as tmp:
            if not cv2.imwrite(str(tmp), mm):
                raise FileFormatError(f"{out}: could not write the PNG")
        result["depth"] = {"path": str(out), "pixels_on_model": int((seen >= 0).sum()),
                           "geoms_seen": sorted({model.geoms[i].name for i in np.unique(seen[seen >= 0])}),
                           "eye_m": eye.tolist(), "target_m": target.tolist()}
    if args.json:
        print_json(result)
        return 0
    print(f"{path}: {len(model.bodies)} bodies, {len(model.joints)} joints, {len(model.geoms)} drawn geoms, "
          f"{len(model.sites)} sites")
    for j in model.joints:
        rng = "unlimited" if j.range is None else f"{j.range[0]:.4g}..{j.range[1]:.4g}"
        print(f"  joint {j.name:24} {j.kind:6} on {model.bodies[j.body].name} ({rng})")
    for s in model.sites:
        print(f"  site  {s.name:24} at {np.round(model.site_pose(s.name, bodies)[:3, 3], 4).tolist()} m")
    if args.depth is not None:
        d = result["depth"]
        assert isinstance(d, dict)
        print(f"depth: {d['path']} ({d['pixels_on_model']} pixels on the model; geoms seen: {', '.join(d['geoms_seen'])})")
    return 0

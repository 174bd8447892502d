"""The robot's model render (ray casting the appliance's solids in Rust, ``_core.SolidSet``) side
by side with MuJoCo's renderer (the simulator's, which the robot side used before), in one run.

    python benches/bench_model_render.py [--quick]

For each shipped appliance, from a Kinect-like camera 1.3 m away, both render the model's
depth at the pixels the robot compares (every second pixel of 640x480): ours casts exactly those
320x240 rays; MuJoCo renders a 320x240 image (the cheapest MuJoCo image of those pixels), also
with the segmentation pass the robot needs to split moving parts from the fixed body. Prints the
median time per render and the ratio ours / MuJoCo (< 1: ours faster) per appliance, then one
JSON line. MuJoCo runs on the GL back end of ``MUJOCO_GL`` (``egl`` here: Mesa's software
renderer on a machine without a GPU).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))

import manualbot.gl  # noqa: E402,F401  (GL back end before mujoco loads)
import mujoco  # noqa: E402

from manualbot.appliance_model import merge_appliance  # noqa: E402
from manualbot.execute.world_model import ApplianceModel  # noqa: E402
from manualbot.kinematics import matrix_to_quaternion  # noqa: E402
from manualbot.robot.camera import CameraInfo  # noqa: E402
from manualbot.sim.scene import look_at  # noqa: E402
from manualbot.task_folder import load_task  # noqa: E402

TASKS = ("dispensing-water", "boiling-water", "brewing-coffee", "warming-a-bottle")


def _median_ms(fn, n: int) -> float:
    fn()  # warm up
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args()
    reps = 5 if args.quick else 30
    rows = []
    seen: set[str] = set()
    for task in TASKS:
        spec = load_task(task)
        for name, app in spec.appliances.items():
            if name in seen:
                continue
            seen.add(name)
            x, y = app.placement.xy
            cam = CameraInfo("kinect", 640, 480, 525.0, 525.0, 319.5, 239.5, look_at((0.0, -0.2, 1.25), (x, y, 0.1)))
            ours = ApplianceModel(app, {p: s for p, s in spec.parts.items() if s.appliance == name}, cam)
            pose = (x, y, app.placement.yaw)
            root = ET.Element("mujoco")
            ET.SubElement(root, "compiler", angle="radian", autolimits="true")
            ET.SubElement(root, "asset")
            wb = ET.SubElement(root, "worldbody")
            merge_appliance(root, app, pose)
            q = matrix_to_quaternion(cam.T_world_camera[:3, :3] @ np.diag([1.0, -1.0, -1.0]))
            ET.SubElement(wb, "camera", name="c", fovy=f"{cam.fovy_deg:.9g}", pos=" ".join(map(str, cam.T_world_camera[:3, 3])),
                          quat=" ".join(map(str, q)))
            model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
            data = mujoco.MjData(model)
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            renderer = mujoco.Renderer(model, ours.h, ours.w)

            def mujoco_render() -> None:
                renderer.enable_depth_rendering()
                renderer.update_scene(data, "c")
                renderer.render()
                renderer.disable_depth_rendering()
                renderer.enable_segmentation_rendering()
                renderer.update_scene(data, "c")
                renderer.render()
                renderer.disable_segmentation_rendering()

            t_ours = _median_ms(lambda: ours.render_depth(pose, {}, fixed_only=True), reps)
            t_mj = _median_ms(mujoco_render, reps)
            renderer.close()
            rows.append({"appliance": name, "solids": len(ours.mjcf.geoms), "ours_ms": round(t_ours, 3),
                         "mujoco_ms": round(t_mj, 3), "ratio": round(t_ours / t_mj, 3)})
    print(f"{'appliance':18} {'solids':>6} {'ours ms':>9} {'MuJoCo ms':>10} {'ratio':>6}")
    for r in rows:
        print(f"{r['appliance']:18} {r['solids']:6d} {r['ours_ms']:9.2f} {r['mujoco_ms']:10.2f} {r['ratio']:6.2f}")
    print(json.dumps({"bench": "model_render", "rows": rows,
                      "geomean_ratio": round(math.exp(statistics.mean(math.log(r["ratio"]) for r in rows)), 3)}))


if __name__ == "__main__":
    main()

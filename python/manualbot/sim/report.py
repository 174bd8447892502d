"""The run report folder written by ``manualbot.sim.trials.run_task(..., out=DIR)``.

Files:

- ``plan.json``: the manual's task plan, the skill plan (with inserted skills) and the grounded
  steps the executor ran;
- ``library.json``: the DMP library learned from the demonstration (or why there is none);
- ``hand_trajectory.csv``: the tracked demonstration (thesis Table 3.1 columns) when tracked;
- ``trajectory.csv`` / ``trajectory.json``: the commanded joint trajectory of the whole run
  (time, 7 joint angles, gripper), the hand-over format for an external controller;
- ``joints_measured.csv``: commanded vs measured joint angles and the TCP position over time;
- ``fig_demo_segmentation.png`` (thesis Fig. 3.8/3.9 analogue): finger distance and mean squared
  velocity of the demonstration with the segment boundaries;
- ``fig_dmp_paths.png`` (Fig. 3.11/3.12 analogue): demonstrated hand path vs the TCP paths the
  executor generated towards the perceived goals;
- ``fig_perception.png`` (Fig. 3.18/3.19 analogue): the robot's Kinect frame, depth, and the
  recognised object;
- ``fig_joints.png``: joint angles commanded vs measured and the TCP path;
- ``strip.png`` (Fig. 3.20 analogue): the run as an image strip, one frame per plan skill;
- ``run.mp4``: the whole run from the overview camera (6 frames per simulated second, 320x240: each frame costs a render);
- ``summary.json`` (written by ``run_task``): success, checks, errors, per-stage timings.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from manualbot.atomicio import write_text
from manualbot.execute.learning import Knowledge
from manualbot.execute.perceive import Detection
from manualbot.plots.figure import new_figure, save_figure
from manualbot.robot.camera import CameraInfo
from manualbot.robot.trajectory import JointTrajectory
from manualbot.segmentation import Segmentation

if TYPE_CHECKING:  # trials writes the report: importing it here would be circular
    from manualbot.sim.trials import RunResult


def write_report(out: Path, knowledge: Knowledge, result: RunResult, art: dict[str, Any]) -> None:
    """Write every report file that the run's artefacts allow (see module doc)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _plan(out, knowledge)
    _library(out, knowledge)
    if knowledge.hand is not None:
        knowledge.hand.to_csv(out / "hand_trajectory.csv")
    trajs: list[JointTrajectory] = art.get("trajectories") or []
    if trajs:
        full = JointTrajectory.concatenate(trajs, label=f"{result.task} seed {result.seed}")
        full.to_csv(out / "trajectory.csv")
        full.to_json(out / "trajectory.json")
    log = art.get("log")
    if log is not None and len(log["t"]):
        _joint_log_csv(out / "joints_measured.csv", log, art.get("joint_names", ()))
        _fig_joints(out / "fig_joints.png", log, result)
    if knowledge.segmentation is not None:
        _fig_segmentation(out / "fig_demo_segmentation.png", knowledge.segmentation)
    if art.get("cartesian"):
        _fig_paths(out / "fig_dmp_paths.png", knowledge, art["cartesian"])
    if art.get("perception_frame") is not None and art.get("detection") is not None:
        rgb, depth, cam = art["perception_frame"]
        _fig_perception(out / "fig_perception.png", rgb, depth, 1.0, art["detection"], cam)
    if art.get("snapshots"):
        _strip(out / "strip.png", art["snapshots"])


def _plan(out: Path, k: Knowledge) -> None:
    d: dict[str, Any] = {"task": k.task.name, "task_folder": str(k.task.folder), "manual": k.manual}
    if k.task_plan is not None:
        d["task_plan"] = k.task_plan.to_dict()
    if k.skill_plan is not None:
        d["skill_plan"] = k.skill_plan.to_dict()
    d["executed_steps"] = [{"skill": s.name, "target": s.target, "destination": s.destination, "inserted": s.inserted,
                            "action": s.action} for s in k.steps]
    write_text(out / "plan.json", json.dumps(d, indent=2, default=str))


def _library(out: Path, k: Knowledge) -> None:
    lib = k.library
    path = out / "library.json"
    if lib is None:
        why = next((s.message for s in k.stages if s.name == "learning"), "no demonstration was learned")
        write_text(path, json.dumps({"available": False, "reason": why or "no demonstration was learned"}, indent=2))
        return
    lib.save(path)


def _joint_log_csv(path: Path, log: dict[str, np.ndarray], names: tuple[str, ...]) -> None:
    n = log["q"].shape[1]
    names = tuple(names) or tuple(f"q{i + 1}" for i in range(n))
    header = ["t_s", *[f"{j}_rad" for j in names], *[f"{j}_cmd_rad" for j in names], "tcp_x_m", "tcp_y_m", "tcp_z_m", "gripper_m"]
    data = np.column_stack([log["t"], log["q"], log["q_des"], log["tcp"], log["gripper"]])
    np.savetxt(path, data, delimiter=",", header=",".join(header), comments="", fmt="%.6f")


def _fig_joints(path: Path, log: dict[str, np.ndarray], result: RunResult) -> None:
    fig = new_figure((10, 7))
    ax = fig.subplots(2, 1, sharex=True)
    t = log["t"]
    for j in range(log["q"].shape[1]):
        (line,) = ax[0].plot(t, log["q"][:, j], lw=1.2, label=f"joint {j + 1}")
        ax[0].plot(t, log["q_des"][:, j], "--", lw=0.8, color=line.get_color())
    ax[0].set_ylabel("joint angle [rad]")
    ax[0].set_title("joint angles: solid measured, dashed commanded", fontsize=9)
    ax[0].legend(ncol=7, fontsize=7, loc="upper center")
    for k, lab in enumerate("xyz"):
        ax[1].plot(t, log["tcp"][:, k], label=f"TCP {lab}")
    ax[1].plot(t, log["gripper"], label="finger opening")
    top = ax[1].get_xaxis_transform()  # x in data (s), y in axes fractions: labels stay inside
    for s in result.skills:
        if s.skill in ("GraspingObject", "ReleasingObject", "PressingButton"):
            ax[1].axvspan(s.t_start, s.t_end, alpha=0.08, color="k")
            ax[1].text(s.t_start, 0.97, s.skill.replace("Object", "").replace("Button", ""), fontsize=7, va="top",
                       transform=top, clip_on=True)
    ax[1].set_xlabel("time [s]")
    ax[1].set_ylabel("TCP position, finger opening [m]")
    ax[1].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"{result.task}: joint trajectories and TCP ({'success' if result.success else 'failed'})")
    save_figure(fig, path)


def _fig_segmentation(path: Path, seg: Segmentation) -> None:
    fig = new_figure((10, 5))
    ax = fig.subplots(2, 1, sharex=True)
    t = np.asarray(seg.t)
    ax[0].plot(t, np.asarray(seg.finger_distance) * 1000, color="tab:blue")
    ax[0].set_ylabel("finger distance L [mm]")
    ax[1].plot(t, np.asarray(seg.msv), color="tab:red")
    ax[1].set_ylabel("MSV [m²/s²]")
    ax[1].set_xlabel("time [s]")
    top = ax[0].get_xaxis_transform()
    for s in seg.segments:
        for a in ax:
            a.axvline(t[s.start], color="k", lw=0.5, alpha=0.5)
        ax[0].text(t[s.start], 0.95, s.label, fontsize=7, rotation=90, va="top", transform=top, clip_on=True)
    fig.suptitle("demonstration: finger distance and mean squared velocity with segment boundaries")
    save_figure(fig, path)


def _fig_paths(path: Path, k: Knowledge, cartesian: list[tuple[str, np.ndarray]]) -> None:
    fig = new_figure((9, 7))
    ax = fig.add_subplot(111, projection="3d")
    hand = k.hand
    if hand is not None:
        p = np.asarray(hand.position)
        ok = np.all(np.isfinite(p), axis=1)
        ax.plot(p[ok, 0], p[ok, 1], p[ok, 2], color="0.6", lw=1, label="demonstrated hand (B)")
    seen = set()
    for motion, xyz in cartesian:
        kind = "DMP" if motion.startswith("dmp") else ("arc" if motion == "arc" else "min-jerk")
        col = {"DMP": "tab:red", "min-jerk": "tab:blue", "arc": "tab:green"}[kind]
        lab = None if kind in seen else f"robot TCP ({kind})"
        seen.add(kind)
        ax.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], color=col, lw=1.5, label=lab)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]", labelpad=6)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title("demonstration vs generated TCP paths (world frame)")
    ax.set_box_aspect(None, zoom=0.85)  # room for the z label inside the canvas
    save_figure(fig, path)


def _fig_perception(path: Path, rgb: np.ndarray, depth: np.ndarray, scale: float, det: Detection, cam: CameraInfo) -> None:
    fig = new_figure((12, 4.6))
    ax = fig.subplots(1, 2)
    ax[0].imshow(rgb)
    idx = np.asarray(det.pixel_indices)
    if idx.size:
        v, u = np.divmod(idx, cam.width)
        ax[0].scatter(u, v, s=0.3, c="lime", alpha=0.4)
    p = np.append(det.position, 1.0)
    pc = np.linalg.inv(cam.T_world_camera) @ p
    uc, vc = cam.fx * pc[0] / pc[2] + cam.cx, cam.fy * pc[1] / pc[2] + cam.cy
    ax[0].plot(uc, vc, "r+", ms=14, mew=2)
    ax[0].set_title(f"recognised object: score {det.score:.2f},\n{det.candidates} alike of {det.clusters} clusters", fontsize=10)
    im = ax[1].imshow(np.asarray(depth, float) * scale, cmap="viridis")
    fig.colorbar(im, ax=ax[1], label="depth [m]")
    ax[1].set_title("Kinect depth (with sensor noise)", fontsize=10)
    for a in ax:
        a.axis("off")
    save_figure(fig, path)


def _strip(path: Path, snaps: list[tuple[str, np.ndarray]]) -> None:
    n = len(snaps)
    cols = min(5, n)
    rows = (n + cols - 1) // cols
    fig = new_figure((3.2 * cols, 2.6 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for a in axes.ravel():
        a.axis("off")
    for a, (label, img) in zip(axes.ravel(), snaps, strict=False):
        a.imshow(img)
        a.set_title(label, fontsize=8)
    save_figure(fig, path, dpi=100)


__all__ = ["write_report"]

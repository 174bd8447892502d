"""Turning a held hinged part (a door, a lid, a facing) about its perceived hinge, followed by
perception while it turns: the one swing every hinged-part skill uses."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from manualbot.errors import ExecutionError
from manualbot.execute import skills as sk
from manualbot.execute.grounding import Grounding
from manualbot.execute.motions import hinge_frame

if TYPE_CHECKING:
    from manualbot.execute.registry import Environment


def turn_to(target: Grounding, env: Environment, goal: float, duration: float = 4.0) -> sk.SkillResult:
    """Swing the held handle of hinged part ``target`` about its perceived hinge to angle ``goal``
    (rad), following the part's angle by perception while it turns (a fresh frame every 20°; the
    swing stops when the part lags the hand)."""
    p = env.part(target)
    if p.hinge is None:
        raise ExecutionError(f"the {target.name} has no hinge to turn about (a {p.kind})")
    hinge = env.scene.part_pose(target.name, site=p.hinge.site)
    axis = hinge[:3, :3] @ np.asarray(p.hinge.axis)
    H = hinge_frame(hinge[:3, 3], axis, env.ctx.robot.tcp_pose()[:3, 3] - hinge[:3, 3])
    start = env.scene.joint(target.name)

    def watch() -> float:
        env.observe([target])
        return env.scene.joint(target.name)

    saved = env.ctx.joint_space_fallback
    env.ctx.joint_space_fallback = False  # the hand must follow the arc, never a joint-space detour
    try:
        return sk.RotatingObject(target.name, H, goal - start, duration=duration, watch=watch, start=start).run(env.ctx)
    finally:
        env.ctx.joint_space_fallback = saved


__all__ = ["turn_to"]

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


SWING_S = 4.0  # s a swing of a door or lid takes


def hinge_of(target: Grounding, env: Environment, tcp: np.ndarray) -> np.ndarray:
    """The perceived hinge frame of hinged part ``target`` (z = its axis, x towards the TCP
    position ``tcp``): what a swing turns about."""
    p = env.part(target)
    if p.hinge is None:
        raise ExecutionError(f"the {target.name} has no hinge to turn about (a {p.kind})")
    hinge = env.scene.part_pose(target.name, site=p.hinge.site)
    axis = hinge[:3, :3] @ np.asarray(p.hinge.axis)
    return hinge_frame(hinge[:3, 3], axis, np.asarray(tcp, float) - hinge[:3, 3])


def swing_path(target: Grounding, env: Environment, T_tcp: np.ndarray, goal: float, duration: float = SWING_S) -> np.ndarray:
    """(N, 4, 4) TCP poses of the swing :func:`turn_to` would make from TCP pose ``T_tcp`` (the
    handle held) to angle ``goal`` (rad), overshoot of the learned timing included: for checking
    a grasp before it is made."""
    H = hinge_of(target, env, T_tcp[:3, 3])
    m = env.ctx.motion.swing(target.name, H, T_tcp, goal - env.scene.joint(target.name), duration, env.ctx.path_dt)
    Ts = np.zeros((len(m.positions), 4, 4))
    Ts[:, :3, :3], Ts[:, :3, 3], Ts[:, 3, 3] = m.rotations, m.positions, 1.0
    return Ts


def turn_to(target: Grounding, env: Environment, goal: float, duration: float = SWING_S) -> sk.SkillResult:
    """Swing the held handle of hinged part ``target`` about its perceived hinge to angle ``goal``
    (rad), following the part's angle by perception while it turns (a fresh frame every 20°; the
    swing stops when the part lags the hand)."""
    H = hinge_of(target, env, env.ctx.robot.tcp_pose()[:3, 3])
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


__all__ = ["turn_to", "swing_path", "hinge_of", "SWING_S"]

"""Looking past the arm: an object the first frame does not show because the arm hides it is
found after the arm moves out of the camera's view (and the arm comes back)."""

from __future__ import annotations

import numpy as np
import pytest

import manualbot.sim  # noqa: F401  (picks the headless GL back end before mujoco loads)

pytest.importorskip("mujoco")
pytest.importorskip("spacy")

from manualbot.execute.clear_view import out_of_view_configuration, pixels_of_arm  # noqa: E402
from manualbot.execute.learning import learn  # noqa: E402
from manualbot.sim.ik import make_ik  # noqa: E402
from manualbot.sim.runtime import SimWorld  # noqa: E402
from manualbot.sim.scene import build_world  # noqa: E402
from manualbot.sim.trials import execute_once, trial_placements  # noqa: E402
from manualbot.task_folder import load_task  # noqa: E402

HIDDEN_SEED = 9001  # dispensing-water's sampler draws the cup partly under the hand at its home pose


def _cup_pixels(world, q=None) -> int:
    """The cup's pixels in the robot's camera (world side: the simulator's segmentation)."""
    import mujoco

    with SimWorld(world) as sim:
        if q is not None:
            sim.data.qpos[[sim.model.joint(j).qposadr[0] for j in world.arm_joints]] = q
        mujoco.mj_forward(sim.model, sim.data)
        r = sim.renderer(world.camera.width, world.camera.height)
        r.enable_segmentation_rendering()
        r.update_scene(sim.data, world.camera.name)
        seg = r.render().copy()
        r.disable_segmentation_rendering()
        body = sim.model.body("cup").id
        cup = np.flatnonzero(sim.model.geom_bodyid == body)
        return int((np.isin(seg[..., 0], cup) & (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM))).sum())


def test_the_arm_at_home_is_in_view_and_the_configuration_found_is_not() -> None:
    spec = load_task("dispensing-water")
    world = build_world(spec, trial_placements(spec, HIDDEN_SEED), with_arm=True, clutter=True, seed=HIDDEN_SEED)
    ik = make_ik(world)
    home = np.asarray(world.arm_home, float)
    assert pixels_of_arm(ik, home, world.camera) > 0
    q = out_of_view_configuration(ik, home, world.camera)
    assert q is not None and pixels_of_arm(ik, q, world.camera) == 0
    assert out_of_view_configuration(ik, q, world.camera) is None  # already out of view: stay
    # what the check says agrees with the simulator's camera: the hand hides a quarter of the cup
    # at home (too little of it is left to recognise), none of it once the arm is out of view
    hidden, clear = _cup_pixels(world), _cup_pixels(world, q)
    assert hidden < 0.8 * clear and clear > 500


def test_a_cup_hidden_by_the_arm_is_found_by_looking_past_it() -> None:
    k = learn("dispensing-water", seed=0, demonstration=False)
    spec = k.task
    res, _ = execute_once(k, trial_placements(spec, HIDDEN_SEED), HIDDEN_SEED)
    assert res.success, res.failure
    looked = [e for e in res.perception if e.get("looked_past_arm")]
    assert [e["object"] for e in looked] == ["cup"]
    moves = [s.target for s in res.skills if s.skill == "MovingToConfiguration"]
    assert moves[:2] == ["the arm out of the camera's view", "back from looking past the arm"]
    assert np.linalg.norm(np.asarray(looked[0]["position"])[:2] - np.asarray(res.placements["cup"][:2])) < 0.01

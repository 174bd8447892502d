"""The Gymnasium face of a task folder passes Gymnasium's own environment checker."""

from __future__ import annotations

import numpy as np
import pytest

import manualbot.sim  # noqa: F401  (picks the headless GL back end before mujoco loads)

gym = pytest.importorskip("gymnasium", reason="gymnasium is not installed (pip install 'manualbot[gym]')")
pytest.importorskip("mujoco")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from manualbot.envs import TaskEnv  # noqa: E402
from manualbot.errors import InvalidParameter  # noqa: E402


def test_task_env_passes_the_gymnasium_checker() -> None:
    env = TaskEnv("dispensing-water", image_size=(48, 64), clutter=False, render_mode="rgb_array")
    try:
        check_env(env, skip_render_check=False)
    finally:
        env.close()


def test_made_through_gymnasium_make() -> None:
    from manualbot.envs import ENV_ID

    env = gym.make(ENV_ID, task="open-microwave-door", image_size=(32, 32), clutter=False, max_steps=2)
    try:
        obs, _ = env.reset(seed=0)
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert truncated and not terminated and "door_opened" in info["checks"]
    finally:
        env.close()


def test_reset_draws_placements_from_the_seed_and_actions_move_the_arm() -> None:
    env = TaskEnv("dispensing-water", image_size=(48, 64), clutter=False)
    try:
        obs, info = env.reset(seed=3)
        again, info2 = env.reset(seed=3)
        other, info3 = env.reset(seed=4)
        assert info["placements"] == info2["placements"] != info3["placements"]
        assert obs["rgb"].shape == (48, 64, 3) and obs["depth"].dtype == np.float32
        target = obs["joints"].copy()
        target[0] += 0.3
        for _ in range(10):
            obs, reward, terminated, truncated, info = env.step(np.append(target, 0.05))
        assert abs(obs["joints"][0] - target[0]) < 0.02
        assert 0.0 <= reward < 1.0 and not terminated and set(info["checks"]) >= {"water_in_cup", "cup_under_spout"}
        with pytest.raises(InvalidParameter, match="8 finite numbers"):
            env.step(np.zeros(3))
    finally:
        env.close()
    with pytest.raises(InvalidParameter, match="image_size"):
        TaskEnv("dispensing-water", image_size=(4, 10000))

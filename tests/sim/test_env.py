"""The tabletop as a Gymnasium environment: the API check, the recorder's physics and check, determinism."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pipeline.config import SimulateConfig
from pipeline.formats.lerobot import ENV_KEY, IMAGE_KEY, STATE_KEY
from pipeline.formats.mcap_episode import read_episode
from pipeline.sim.dataset import episode_filename, plan
from pipeline.sim.env import ENV_ID, TabletopEnv, TaskError
from tests.conftest import small_dataset_config


@pytest.fixture()
def env():
    made = gym.make(f"pipeline.sim.env:{ENV_ID}")
    yield made
    made.close()


def test_gymnasiums_own_checker_passes(env):
    check_env(env.unwrapped)
    assert env.observation_space[IMAGE_KEY].shape == (120, 160, 3) and env.action_space.shape == (5,)


def test_the_recorded_commands_stepped_in_the_recorded_scene_give_the_recorded_motion_and_succeed(small_dataset):
    """With a recorded episode's seed the environment stands the objects where the recording did, and its steps
    are the recorder's: every joint angle and object pose of the recording again, then the check passes."""
    env = TabletopEnv()
    try:
        for index in (0, 3):
            spec = plan("small", small_dataset_config())[index]
            episode = read_episode(small_dataset / episode_filename(index))
            obs, info = env.reset(seed=0, options={"arrangement": spec.arrangement.name, "action": spec.action.name,
                                                   "scene_seed": episode.record.seed})
            assert obs["task"] == spec.description and info["action"] == spec.action.name
            np.testing.assert_allclose(obs[ENV_KEY].reshape(2, 7), episode.object_poses[0], atol=1e-9)
            np.testing.assert_array_equal(obs[IMAGE_KEY], episode.images[0])
            succeeded = None
            for t, command in enumerate(episode.joint_commands):
                obs, reward, terminated, truncated, info = env.step(command)
                if t + 1 < len(episode.joint_positions):
                    np.testing.assert_allclose(obs[STATE_KEY], episode.joint_positions[t + 1], atol=1e-5)
                if terminated:
                    succeeded = t
                    break
            assert succeeded is not None and reward == 1.0 and info["is_success"], (spec.action.name, info)
    finally:
        env.close()


def test_holding_still_fails_and_truncates_at_the_step_limit():
    env = TabletopEnv(max_steps=20)
    obs, _ = env.reset(seed=1, options={"arrangement": "red+blue", "task": "push red slowly"})
    home = obs[STATE_KEY]
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(home)
    assert truncated and not terminated and reward == 0.0 and not info["is_success"]
    assert abs(info["target_displacement"]) < 1e-3
    env.close()


def test_the_same_seed_draws_the_same_scene_and_a_shift_moves_every_object_by_its_amount():
    env, shifted = TabletopEnv(), TabletopEnv(shift_m=0.03, yaw_shift_deg=20)
    a, info = env.reset(seed=5)
    b, _ = env.reset(seed=5)
    c, _ = env.reset(seed=6)
    np.testing.assert_array_equal(a[IMAGE_KEY], b[IMAGE_KEY])
    assert a["task"] == b["task"] and not np.array_equal(a[ENV_KEY], c[ENV_KEY])
    moved, _ = shifted.reset(seed=5)
    offset = moved[ENV_KEY].reshape(2, 7)[:, :2] - a[ENV_KEY].reshape(2, 7)[:, :2]
    np.testing.assert_allclose(np.linalg.norm(offset, axis=1), 0.03, atol=1e-6)
    assert shifted.reset(seed=5)[0]["task"] == info["task"]  # the same task, the scene beyond the jitter
    env.close(), shifted.close()


@pytest.mark.parametrize(("options", "message"), [
    ({"arrangement": "red+red"}, "arrangement 'red+red': two different colour words"),
    ({"arrangement": "red+blue", "task": "push green slowly"}, "'green' is no object in the scene"),
    ({"arrangement": "red+blue", "task": "shove red slowly"}, "'shove' is no verb"),
    ({"arrangement": "red+blue", "task": "push red"}, "expected a verb, an object and a speed"),
    ({"action": "PUSH-UP-FAST"}, "action 'PUSH-UP-FAST': not one of"),
])
def test_a_task_the_scene_cannot_stage_is_one_clear_error(options, message):
    env = TabletopEnv()
    with pytest.raises(TaskError, match=re.escape(message)):
        env.reset(seed=0, options=options)
    env.close()


def test_the_toys_are_staged_by_their_shape_words():
    env = TabletopEnv(named_by="shape")
    _, info = env.reset(seed=0, options={"task": "push automobile fast", "arrangement": "car+cup"})
    assert info["action"] == "PUSH-LEFT-FAST" and env.unwrapped.scene.arrangement.left.shape == "car"
    assert env.reset(seed=1)[1]["arrangement"].split("+")[0] in ("car", "duck", "cup")
    env.close()


def test_objects_named_by_colour_and_shape_are_staged_and_commanded_by_both_words():
    env = TabletopEnv(named_by="both")
    _, info = env.reset(seed=0, options={"task": "move-down scarlet automobile fast", "arrangement": "red cup+red car"})
    right = env.unwrapped.scene.arrangement.right
    assert info["action"] == "PULL-RIGHT-FAST" and info["task"] == "pull red car fast"
    assert (right.colour, right.shape) == ("red", "car")
    with pytest.raises(TaskError, match="'red' is no object in the scene"):
        env.reset(seed=0, options={"task": "push red fast", "arrangement": "red cup+red car"})
    env.close()


def test_synonyms_name_the_same_action():
    env = TabletopEnv(config=SimulateConfig())
    _, info = env.reset(seed=0, options={"arrangement": "red+blue", "task": "move-down azure quickly"})
    assert info["action"] == "PULL-RIGHT-FAST" and info["task"] == "pull blue fast"
    env.close()


def test_the_lerobot_variant_names_the_same_observations_as_lerobots_environments_do():
    """pixels {head}, agent_pos, environment_state: what LeRobot's preprocess_observation maps back to our dataset's
    keys; the task and the rollout length as attributes lerobot-eval reads from each environment."""
    from pipeline.sim.env import LEROBOT_ENV_ID

    plain, made = TabletopEnv(), gym.make(f"pipeline.sim.env:{LEROBOT_ENV_ID}", max_steps=40)
    try:
        check_env(made, skip_render_check=True)
        ours, _ = plain.reset(seed=3)
        theirs, info = made.reset(seed=3, options={"lerobot_new_rollout": True})  # LeRobot's own option: ignored
        assert set(theirs) == {"pixels", "agent_pos", "environment_state"} and set(theirs["pixels"]) == {"head"}
        np.testing.assert_array_equal(theirs["pixels"]["head"], ours[IMAGE_KEY])
        np.testing.assert_array_equal(theirs["agent_pos"], ours[STATE_KEY])
        np.testing.assert_array_equal(theirs["environment_state"], ours[ENV_KEY])
        assert made.get_wrapper_attr("task") == made.get_wrapper_attr("task_description") == ours["task"] == info["task"]
        assert made.get_wrapper_attr("_max_episode_steps") == 40
    finally:
        plain.close(), made.close()

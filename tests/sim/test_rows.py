"""Rows of three and four objects on the table: recorded, checked, converted and staged like the paper's two."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.config import ConfigError, ConvertConfig, SimulateConfig, parse_params, read_yaml
from pipeline.formats.convert import convert_dataset
from pipeline.formats.lerobot import read_episodes
from pipeline.formats.mcap_episode import read_episode
from pipeline.formats.validate import validate_dataset
from pipeline.learn.execute import scene_task
from pipeline.schema import ActionSpec
from pipeline.sim.dataset import arrangements, episode_filename, plan, simulate_dataset
from pipeline.sim.env import TabletopEnv, parse_task
from pipeline.sim.masks import object_masks
from pipeline.sim.recorder import EpisodeRecorder
from tests.conftest import small_dataset_config
from tests.sim.test_randomise import REPO

ROWS = {3: "red+green+blue", 4: "blue+yellow+red+green"}


def _config(count: int, **overrides):
    return small_dataset_config(groups=[["red", "green", "blue", "yellow"]], objects_per_scene=count,
                                arrangements=[ROWS[count]], **overrides)


@pytest.fixture(scope="module", params=[3, 4])
def row(request, tmp_path_factory):
    """Every fast action on one row of ``count`` cubes, recorded and converted."""
    count = request.param
    raw = tmp_path_factory.mktemp("raw") / f"row{count}"
    summary = simulate_dataset(f"row{count}", _config(count), SimulateConfig(), raw, workers=1)
    root = tmp_path_factory.mktemp("lerobot") / f"row{count}"
    convert_dataset(raw, root, ConvertConfig(), workers=1)
    return count, raw, root, summary


def test_every_action_on_every_object_of_the_row_passes_its_check(row):
    count, raw, _, summary = row
    assert summary.recorded == 3 * count and summary.redraws == 0  # push, pull, slide x each position
    sides = [json.loads((raw / "manifest.json").read_text())["episodes"][i]["action"].split("-")[1:-1]
             for i in range(summary.recorded)]
    assert {"-".join(s).lower() for s in sides} == set(_config(count).sides)
    episode = read_episode(raw / episode_filename(0))
    assert episode.object_poses.shape == (episode.num_frames, count, 7)
    ys = episode.object_poses[0, :, 1]
    assert np.all(np.diff(ys) < -0.08)  # left to right, about the row's spacing apart
    assert np.allclose(ys, SimulateConfig().scene.rows[count], atol=0.02)
    assert list(episode.record.objects) == list(_config(count).sides) and episode.record.arrangement == ROWS[count]


def test_the_dataset_holds_every_objects_pose_and_facts_and_validates(row):
    count, raw, root, _ = row
    assert validate_dataset(root, raw) == []
    info = json.loads((root / "meta" / "info.json").read_text())
    names = info["features"]["observation.environment_state"]["names"]
    assert len(names) == 7 * count and names[7] == ("middle" if count == 3 else "centre-left") + "_object.x"
    meta = read_episodes(root)[0]
    assert meta["arrangement"] == ROWS[count] and meta["right_object"] == ROWS[count].split("+")[-1]
    inner = "middle" if count == 3 else "centre-left"
    assert meta[f"{inner}_object"] == ROWS[count].split("+")[1] and meta[f"{inner}_shape"] == "cube"


def test_a_replay_and_the_masks_rebuild_the_row(row):
    count, raw, root, _ = row
    config = _config(count)
    with EpisodeRecorder(SimulateConfig()) as recorder:
        for meta in read_episodes(root)[:count]:
            episode = read_episode(raw / episode_filename(meta["episode_index"]))
            objects, action, seed, joints, randomisation = scene_task(meta, episode.joint_commands)
            assert len(objects) == count
            spec = plan("row", config)[meta["episode_index"]]
            frames, check = recorder.replay(spec.arrangement, ActionSpec(*action), seed, joints, render=True)
            assert check.passed and np.array_equal(frames["images"], episode.images)
            masks, images = object_masks(recorder, episode, [0])
            assert np.array_equal(images, episode.images[:1]) and set(np.unique(masks)) == set(range(count + 1))


def test_the_environment_stages_a_row_and_a_command_for_its_middle(row):
    count, raw, _, _ = row
    episode = read_episode(raw / episode_filename(1))
    env = TabletopEnv(SimulateConfig(), objects_per_scene=count)
    try:
        observation, info = env.reset(seed=0, options={"arrangement": ROWS[count], "action": episode.record.action,
                                                       "scene_seed": episode.record.seed})
        assert np.array_equal(observation["observation.images.head"], episode.images[0])
        assert observation["observation.environment_state"].shape == (7 * count,)
        second = ROWS[count].split("+")[1]
        action = parse_task(f"pull {second} fast", env.scene.arrangement, "colour")
        assert action.side == ("middle" if count == 3 else "centre-left") and action.target(count) == 1
    finally:
        env.close()


def test_the_arrangements_of_a_group_are_its_ordered_rows():
    config = small_dataset_config(groups=[["red", "green", "blue", "yellow"]], objects_per_scene=3, arrangements=None)
    rows = [a.name for a in arrangements(config)]
    assert len(rows) == len(set(rows)) == 24 and rows[0] == "red+green+blue"
    assert config.sides == ["left", "middle", "right"]  # every position unless given
    assert [a.name for a in arrangements(small_dataset_config(arrangements=None))][:3] == [
        "red+blue", "green+red", "blue+green"]  # two: the original corpus's order, as before


@pytest.mark.parametrize(("dataset", "says"), [
    ({"objects_per_scene": 3, "groups": [["red", "green"]]}, ": groups: group 0 needs at least three objects"),
    ({"objects_per_scene": 5}, ".objects_per_scene: input should be less than or equal to 4"),
    ({"sides": ["middle"]}, ": sides: 'middle' is no position of 2 objects"),
    ({"objects_per_scene": 3, "arrangements": ["red+green"]}, ": arrangement 'red\\+green' must be 3 different"),
])
def test_a_row_that_cannot_be_is_one_error_naming_its_key(dataset, says):
    raw = read_yaml(REPO / "params.yaml")
    raw["datasets"]["colours"].update(dataset)
    with pytest.raises(ConfigError, match=f"datasets\\.colours{says}"):
        parse_params(raw)


@pytest.mark.parametrize(("rows", "says"), [
    ({4: [0.165, 0.055, -0.055, -0.165]}, "a row of 3 and a row of 4, no other"),
    ({3: [0.1, 0.1, -0.1], 4: [0.165, 0.055, -0.055, -0.165]}, "row 3: 3 y values from left to right, each less"),
])
def test_the_rows_of_the_scene_are_both_there_and_in_order(rows, says):
    raw = read_yaml(REPO / "params.yaml")
    raw["simulate"]["scene"]["rows"] = rows
    with pytest.raises(ConfigError, match=f"simulate.scene.rows: {says}"):
        parse_params(raw)


def test_the_environment_names_a_row_it_cannot_stage():
    from pipeline.sim.env import TaskError

    for count in ("3", 5):
        with pytest.raises(TaskError, match="objects_per_scene .*: a whole number from 2 to 4"):
            TabletopEnv(SimulateConfig(), objects_per_scene=count)


def test_the_control_command_may_name_every_object_of_the_row(row):
    from types import SimpleNamespace

    from pipeline.learn.execute import other_commands

    count, _, root, _ = row
    metas = read_episodes(root)
    episodes = SimpleNamespace(meta=metas, episode_index=np.array([m["episode_index"] for m in metas]))
    commands = other_commands(episodes)
    assert {c.split()[1] for c in commands} == set(ROWS[count].split("+"))  # inner objects too
    assert all(c != m["description"] for c, m in zip(commands, metas, strict=True))


def test_the_closed_loop_reads_a_randomised_rows_draws_for_every_object():
    from types import SimpleNamespace

    from pipeline.learn.execute import _scene_randomise

    raw = read_yaml(REPO / "params.yaml")
    raw["datasets"]["colours"]["randomise"] = {"object_scale": [0.9, 1.1]}
    recorded = SimpleNamespace(meta=[{"arrangement": "red+green+blue", "object_scale": [0.95, 1.0, 1.05]}])
    assert _scene_randomise(parse_params(raw), "exp1a", recorded).object_scale == [0.9, 1.1]

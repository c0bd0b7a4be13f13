"""Domain randomisation: drawn per episode from its seed, kept in the record and the dataset, replayed exactly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import ConfigError, ConvertConfig, RandomiseConfig, SimulateConfig, parse_params, read_yaml
from pipeline.formats.convert import convert_dataset
from pipeline.formats.lerobot import read_episodes
from pipeline.formats.mcap_episode import read_episode, read_record, write_episode
from pipeline.formats.validate import validate_dataset
from pipeline.sim.dataset import episode_filename, episode_seed, plan, simulate_dataset
from pipeline.sim.env import TabletopEnv
from pipeline.sim.masks import object_masks
from pipeline.sim.randomise import Randomisation, draw
from pipeline.sim.recorder import EpisodeRecorder
from tests.conftest import small_dataset_config

REPO = Path(__file__).resolve().parents[2]

EVERYTHING = RandomiseConfig.standard()
TABLE = (0.62, 0.45, 0.30)


@pytest.fixture(scope="module")
def randomised(tmp_path_factory):
    """Two fast episodes of the small dataset recorded with every part of the scene randomised, and converted."""
    raw = tmp_path_factory.mktemp("raw") / "randomised"
    config = small_dataset_config(randomise=EVERYTHING, verbs=["push"])
    simulate_dataset("randomised", config, SimulateConfig(), raw, workers=1)
    root = tmp_path_factory.mktemp("lerobot") / "randomised"
    convert_dataset(raw, root, ConvertConfig(), workers=1)
    return config, raw, root


def test_without_randomisation_an_episode_is_recorded_as_before_it_existed(tmp_path):
    off = small_dataset_config(randomise=RandomiseConfig())  # every setting left out: nothing randomised
    assert "randomise" not in small_dataset_config().model_dump() and draw(off.randomise, 5, 2, TABLE) is None
    paths = []
    with EpisodeRecorder(SimulateConfig()) as recorder:
        for name, config in (("none", small_dataset_config()), ("off", off)):
            episode, _ = recorder.record(plan(name, config)[0], seed=5)
            assert "randomisation" not in episode.record.to_dict()
            episode.record.dataset = "small"
            paths.append(tmp_path / f"{name}.mcap")
            write_episode(episode, paths[-1])
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert b"randomis" not in paths[0].read_bytes()


def test_each_setting_is_drawn_from_its_own_stream_of_the_episode_seed():
    full = draw(EVERYTHING, 11, 2, TABLE)
    light_only = draw(RandomiseConfig(light_intensity=[0.8, 1.2]), 11, 2, TABLE)
    assert light_only.light_intensity == full.light_intensity and light_only.object_scale is None
    assert draw(EVERYTHING, 11, 2, TABLE) == full  # the same seed draws the same scene
    other = draw(EVERYTHING, 12, 2, TABLE)
    assert all(getattr(other, key) != value for key, value in full.facts().items())
    for key, value in full.facts().items():  # float32 numbers: the dataset's columns hold them exactly
        if key != "table_texture":
            assert np.array_equal(np.float32(value).astype(np.float64), value), key
    assert 0.9 <= min(full.object_scale) and max(full.object_scale) <= 1.1
    assert np.isclose(np.linalg.norm(full.light_direction), 1.0, atol=1e-6)
    assert Randomisation.from_facts(json.loads(json.dumps(full.facts()))) == full


def test_a_randomised_episode_differs_only_in_its_randomised_parts(randomised):
    config, raw, _ = randomised
    with EpisodeRecorder(SimulateConfig()) as recorder:
        seed = episode_seed(config.seed, 0, 0)
        plain, _ = recorder.record(plan("small", small_dataset_config(verbs=["push"]))[0], seed)
    episode = read_episode(raw / episode_filename(0))
    assert episode.record.seed == seed
    # the same pose draws: each object's x and y, and yaw, as without randomisation (its size moves z)
    np.testing.assert_allclose(episode.object_poses[0, :, :2], plain.object_poses[0, :, :2], atol=1e-9)
    assert np.abs(episode.images[0].astype(int) - plain.images[0]).mean() > 5  # light, table, camera: other pixels
    assert set(episode.record.randomisation) == set(Randomisation.__dataclass_fields__)
    assert read_record(raw / episode_filename(0)) == episode.record  # from the MCAP metadata too
    again = simulate_dataset("randomised", config, SimulateConfig(), raw, workers=1)
    assert (again.recorded, again.skipped) == (0, 2)  # a rerun keeps every randomised episode


def test_the_dataset_keeps_every_drawn_value_and_a_replay_from_it_is_the_recording(randomised):
    config, raw, root = randomised
    assert validate_dataset(root, raw) == []
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["features"]["pvae.light_direction"] == {"dtype": "float32", "shape": [3], "names": None}
    assert info["features"]["pvae.object_scale"]["shape"] == [2]
    assert info["features"]["pvae.light_intensity"]["dtype"] == "float32"
    assert info["features"]["pvae.table_texture"]["dtype"] == "int64"
    with EpisodeRecorder(SimulateConfig()) as recorder:
        for meta in read_episodes(root):
            episode = read_episode(raw / episode_filename(meta["episode_index"]))
            assert Randomisation.from_facts(meta).facts() == episode.record.randomisation  # exactly, through float32
            spec = plan("randomised", config)[meta["episode_index"]]
            frames, check = recorder.replay(spec.arrangement, spec.action, meta["seed"], episode.joint_commands,
                                            render=True, randomisation=Randomisation.from_facts(meta))
            assert check.passed
            assert np.array_equal(frames["images"], episode.images)  # the very scene, light and camera
            masks, images = object_masks(recorder, episode, [0, episode.num_frames - 1])
            assert np.array_equal(images, episode.images[[0, -1]]) and masks.any()


def test_the_closed_loop_draws_a_recorded_episodes_randomisation_from_its_seed(randomised):
    config, raw, _ = randomised
    episode = read_episode(raw / episode_filename(1))
    env = TabletopEnv(SimulateConfig(), randomise=config.randomise)
    try:
        observation, _ = env.reset(seed=0, options={"arrangement": "red+blue", "action": episode.record.action,
                                                    "scene_seed": episode.record.seed})
        assert np.array_equal(observation["observation.images.head"], episode.images[0])
    finally:
        env.close()


@pytest.mark.parametrize(("key", "value", "says"), [
    ("light_intensity", [1.2, 0.8], "randomise.light_intensity: must be [low, high] with 0 < low <= high"),
    ("object_scale", [0.2, 1.0], "randomise.object_scale: must lie within [0.5, 2]"),
    ("camera_rotation_deg", 45.0, "randomise.camera_rotation_deg"),
    ("lights", 1.0, "randomise.lights"),
])
def test_a_bad_range_is_one_error_naming_its_key(key, value, says):
    raw = read_yaml(REPO / "params.yaml")
    raw["datasets"]["colours"]["randomise"] = {key: value}
    with pytest.raises(ConfigError, match=f"datasets.colours.{says}".replace("[", r"\[").replace("]", r"\]")):
        parse_params(raw)


def test_a_randomised_light_does_not_stay_on_the_client_for_the_next_scene(randomised):
    config, _, _ = randomised
    plain = plan("small", small_dataset_config(verbs=["push"]))[0]
    with EpisodeRecorder(SimulateConfig()) as fresh:
        before = fresh.first_frame(plain, 5)
    with EpisodeRecorder(SimulateConfig()) as recorder:
        recorder.first_frame(plan("randomised", config)[0], 5)  # light of another direction, colour and strength
        assert np.array_equal(recorder.first_frame(plain, 5), before)


def test_a_randomise_that_varies_nothing_is_none_and_keeps_the_config_hash():
    from pipeline.config import fingerprint

    plain = small_dataset_config()
    for empty in ({}, {"light_colour": 0.0}, {"object_scale": None, "table_texture": False}):
        config = small_dataset_config(randomise=empty)
        assert config.randomise is None and fingerprint(SimulateConfig(), config) == fingerprint(SimulateConfig(), plain)
    light = small_dataset_config(randomise={"light_colour": 0.1})
    assert light.model_dump()["randomise"] == {"light_colour": 0.1}  # the settings left off are not in its hash


def test_the_shared_names_of_the_drawn_facts_are_the_randomisations_fields():
    from pipeline.schema import RANDOMISATION_FACTS

    assert RANDOMISATION_FACTS == tuple(Randomisation.__dataclass_fields__)


@pytest.mark.parametrize("facts", [{"object_scale": [1.0]}, {"light_direction": [0.0, 1.0]}, {"table_texture": "x"},
                                   {"light_intensity": [1.0]}])
def test_a_damaged_recorded_randomisation_is_one_error_naming_the_setting(facts):
    from pipeline.sim.randomise import RandomisationError

    with pytest.raises(RandomisationError, match=f"randomisation.{next(iter(facts))}: "):
        Randomisation.from_facts(facts)


def test_the_environment_takes_the_params_mapping_and_names_a_bad_key():
    env = TabletopEnv(SimulateConfig(), randomise={"light_colour": 0.2}, render_mode=None)
    try:
        assert env.randomise == RandomiseConfig(light_colour=0.2)
    finally:
        env.close()
    with pytest.raises(ConfigError, match="randomise.lights: unknown key"):
        TabletopEnv(SimulateConfig(), randomise={"lights": 1.0})


def test_the_card_names_the_drawn_columns(randomised):
    _, _, root = randomised
    card = (root / "README.md").read_text()
    assert "randomised dataset also what each episode drew" in card and "`pvae.object_scale`" in card


def test_the_closed_loop_refuses_params_that_disagree_with_the_recording():
    from types import SimpleNamespace

    from pipeline.learn.data import DataError
    from pipeline.learn.execute import _scene_randomise

    raw = read_yaml(REPO / "params.yaml")
    params = parse_params(raw)
    recorded = SimpleNamespace(meta=[{"seed": 1, "arrangement": "red+blue", "light_colour": [0.9, 0.9, 0.9]}])
    with pytest.raises(DataError, match="datasets.colours.randomise: not set in the params, but the dataset's "
                                        "episodes were recorded with randomisation"):
        _scene_randomise(params, "exp1a", recorded)
    assert _scene_randomise(params, "exp1a", SimpleNamespace(meta=[{"seed": 1, "arrangement": "red+blue"}])) is None
    raw["datasets"]["colours"]["randomise"] = {"light_colour": 0.1}
    assert _scene_randomise(parse_params(raw), "exp1a", recorded) == RandomiseConfig(light_colour=0.1)

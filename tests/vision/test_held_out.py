"""The CAE's held-out frames: masks rendered from the recorded state, the measures, and the step the rule keeps."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch

from pipeline.config import CAETrainConfig, SimulateConfig
from pipeline.formats.lerobot import read_episodes
from pipeline.formats.mcap_episode import read_episode
from pipeline.sim.masks import LEFT, RIGHT, object_masks
from pipeline.sim.recorder import EpisodeRecorder
from pipeline.vision.held_out import HeldOutError, chosen, held_out_episodes, load_held_out, measure
from pipeline.vision.train import load_cae, train_cae
from tests.conftest import small_dataset_config


@pytest.fixture(scope="module")
def two_repetitions(tmp_path_factory):
    """12 real episodes: the 6 fast actions in two arrangements' worth of repetitions (2)."""
    from pipeline.config import ConvertConfig
    from pipeline.formats.convert import convert_dataset
    from pipeline.sim.dataset import simulate_dataset

    root = tmp_path_factory.mktemp("held-out")
    raw, dataset = root / "raw", root / "lerobot"
    simulate_dataset("small", small_dataset_config(repetitions=2), SimulateConfig(), raw, workers=1)
    convert_dataset(raw, dataset, ConvertConfig(), workers=1)
    return raw, dataset


def test_the_masks_belong_to_the_recorded_frames(small_dataset):
    """The recorded state renders the recorded image again, pixel for pixel, so the masks rendered with it are
    the recorded frame's; each object covers a patch of its own colour."""
    episode = read_episode(sorted(small_dataset.glob("episode_*.mcap"))[0])
    frames = [0, episode.num_frames // 2, episode.num_frames - 1]
    with EpisodeRecorder(SimulateConfig()) as recorder:
        masks, images = object_masks(recorder, episode, frames)
    assert np.array_equal(images, episode.images[frames])
    first = episode.images[0].astype(int)
    for label, colour in ((LEFT, 0), (RIGHT, 2)):  # red stands left, blue right
        patch = first[masks[0] == label]
        assert 50 < len(patch) < 0.1 * masks[0].size
        assert (patch[:, colour] > patch[:, 1]).mean() > 0.9  # its own colour channel leads


def test_the_last_repetitions_are_held_out_and_some_episode_must_be_left():
    episodes = [{"repetition": r} for r in (0, 0, 1, 1, 2, 2)]
    assert held_out_episodes(episodes, 1).tolist() == [False, False, False, False, True, True]
    assert held_out_episodes(episodes, 2).tolist() == [False, False, True, True, True, True]
    assert not held_out_episodes(episodes, 0).any()
    with pytest.raises(HeldOutError, match="no episode would be left to train on"):
        held_out_episodes(episodes, 3)


def test_the_rule_keeps_the_lowest_object_error_and_ties_go_to_fewer_steps():
    rows = [{"step": 10, "object_error": 0.3}, {"step": 20, "object_error": 0.1}, {"step": 30, "object_error": 0.1}]
    assert chosen(rows)["step"] == 20


def test_training_stops_when_the_object_error_has_not_improved_for_the_patience():
    from pipeline.vision.held_out import exhausted

    def rows(*errors):
        return [{"step": 10 * (i + 1), "object_error": e} for i, e in enumerate(errors)]

    assert not exhausted(rows(1.0, 0.9, 0.8), 2, 0.02)
    assert exhausted(rows(1.0, 0.9, 0.89, 0.885), 2, 0.02)  # two in a row under 2 % below 0.9
    assert not exhausted(rows(1.0, 0.9, 0.89, 0.8), 2, 0.02)
    assert not exhausted(rows(1.0, 1.0, 1.0), 0, 0.02)  # patience 0: never stops


def test_a_cae_trains_without_its_held_out_episodes_and_keeps_the_chosen_step(two_repetitions, tmp_path):
    raw, dataset = two_repetitions
    held = load_held_out(dataset, raw, SimulateConfig(), 4, 1)
    repetition = np.array([e["repetition"] for e in read_episodes(dataset)])
    assert held.held_out.tolist() == (repetition == 1).tolist() and len(held.images) == 6 * 4
    assert 0.005 < held.masks.float().mean() < 0.1  # the objects: a few per cent of the image
    config = CAETrainConfig(iterations=30, batch_size=8, frames_per_episode=4, log_every=10, validate_every=10,
                            patience=0)
    weights = tmp_path / "cae.safetensors"
    result = train_cae(dataset, "regular", config, weights, tmp_path / "loss.csv", tmp_path / "recon.png",
                       held_out=held)
    assert result.frames == 6 * 4  # the training episodes' frames alone
    with open(tmp_path / "loss.csv", newline="") as stream:
        rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(stream)]
    assert [r["step"] for r in rows] == [10, 20, 30] and all(r["loss"] > 0 for r in rows)
    best = min(rows, key=lambda r: (r["object_error"], r["step"]))
    sidecar = json.loads(weights.with_suffix(".json").read_text())["training"]
    assert result.step == sidecar["step"] == best["step"] and sidecar["held_out_episodes"] == 6
    kept = measure(load_cae(weights), held)  # the weights kept are those of the step chosen
    assert kept == {k: pytest.approx(best[k], abs=1e-6) for k in kept}
    again = train_cae(dataset, "regular", config, tmp_path / "again.safetensors", tmp_path / "l.csv",
                      tmp_path / "r.png", held_out=held)
    assert again.step == result.step and weights.read_bytes() == (tmp_path / "again.safetensors").read_bytes()


def test_a_folds_cae_never_sees_a_frame_of_the_excluded_episodes(two_repetitions, tmp_path):
    """A fold's CAE (``--fold``): its test patterns' episodes are neither trained on, held out, nor in the probe;
    the CAE trained without them differs from the one trained on every episode."""
    raw, dataset = two_repetitions
    episodes = read_episodes(dataset)
    excluded = {i for i, e in enumerate(episodes) if e["action"] in {episodes[0]["action"], episodes[1]["action"]}}
    assert 0 < len(excluded) < len(episodes)
    held = load_held_out(dataset, raw, SimulateConfig(), 4, 1, excluded)
    assert not held.held_out[sorted(excluded)].any() and held.excluded[sorted(excluded)].all()
    assert held.training.isdisjoint(excluded) and held.training | set(np.flatnonzero(held.held_out)) | excluded \
        == set(range(len(episodes)))
    config = CAETrainConfig(iterations=10, batch_size=8, frames_per_episode=4, log_every=5, validate_every=5)
    fold = train_cae(dataset, "regular", config, tmp_path / "fold.safetensors", tmp_path / "f.csv",
                     tmp_path / "f.png", held_out=held, excluded=excluded)
    assert fold.frames == 4 * len(held.training)
    sidecar = json.loads((tmp_path / "fold.safetensors").with_suffix(".json").read_text())["training"]
    assert sidecar["excluded_episodes"] == len(excluded) and sidecar["held_out_episodes"] == int(held.held_out.sum())
    # without held-out frames the exclusion holds alone
    bare = train_cae(dataset, "regular", config, tmp_path / "bare.safetensors", tmp_path / "b.csv",
                     tmp_path / "b.png", excluded=excluded)
    every = train_cae(dataset, "regular", config, tmp_path / "every.safetensors", tmp_path / "e.csv",
                      tmp_path / "e.png")
    assert bare.frames == 4 * (len(episodes) - len(excluded)) and every.frames == 4 * len(episodes)
    assert (tmp_path / "bare.safetensors").read_bytes() != (tmp_path / "every.safetensors").read_bytes()
    assert "excluded_episodes" not in json.loads((tmp_path / "every.json").read_text())["training"]


def test_a_dataset_without_its_recordings_is_one_clear_error(two_repetitions, tmp_path):
    _, dataset = two_repetitions
    with pytest.raises(HeldOutError, match="missing; the held-out masks are rendered from the recordings"):
        load_held_out(dataset, tmp_path / "no-raw", SimulateConfig(), 4, 1)


def test_measure_leaves_the_model_in_its_mode(two_repetitions):
    raw, dataset = two_repetitions
    from pipeline.vision.cae import CAE, CAEConfig

    held = load_held_out(dataset, raw, SimulateConfig(), 2, 1)
    model = CAE(CAEConfig("channel_separated", 10)).train()
    out = measure(model, held)
    assert model.training and set(out) == {"held_out_loss", "object_error", "probe"}
    assert 0 <= out["probe"] <= 1 and out["object_error"] > 0 and torch.isfinite(torch.tensor(out["held_out_loss"]))


def test_training_stops_early_by_the_rule_and_says_where(two_repetitions, tmp_path):
    raw, dataset = two_repetitions
    held = load_held_out(dataset, raw, SimulateConfig(), 2, 1)
    config = CAETrainConfig(iterations=50, batch_size=8, frames_per_episode=2, log_every=10, validate_every=10,
                            patience=1, min_improvement=0.99)  # nothing improves by 99 %: stop at the second
    weights = tmp_path / "cae.safetensors"
    train_cae(dataset, "regular", config, weights, tmp_path / "loss.csv", tmp_path / "recon.png", held_out=held)
    training = json.loads(weights.with_suffix(".json").read_text())["training"]
    assert training["stopped_at"] == 20 and training["step"] in (10, 20)
    with open(tmp_path / "loss.csv", newline="") as stream:
        assert [int(row["step"]) for row in csv.DictReader(stream)] == [10, 20]

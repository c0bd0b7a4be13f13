"""Closed-loop language→action: a trained run drives the environment from its live observations."""

from __future__ import annotations

import numpy as np

from pipeline.formats.lerobot import ENV_KEY
from pipeline.learn.closed_loop import Driver, drive, pose_features, scene_seed
from pipeline.learn.evaluate import episode_descriptions, speed_lengths
from pipeline.sim.env import TabletopEnv


def _driver(trained, method: str = "pvae", features=pose_features) -> tuple[Driver, object]:
    run = trained.run(method, 0)
    lengths = speed_lengths(trained.episodes.subset(run.split.train))
    return Driver.load(run.weights_path(trained.models), features, lengths), run


def test_the_model_drives_from_each_live_observation_for_the_steps_of_its_own_speed(trained):
    """Every step reads the observation the last target led to; the motion lasts the steps of the speed the
    model decoded; the same seed drives the same motion, and what the model sees changes what it does."""
    seen = []

    def watching(observation):
        seen.append(observation[ENV_KEY].copy())
        return pose_features(observation)

    driver, run = _driver(trained, features=watching)
    test = trained.episodes.subset(run.split.test)
    text = episode_descriptions(test)[0]
    env = TabletopEnv()
    try:
        options = {"arrangement": test.meta[0]["arrangement"], "action": test.meta[0]["action"]}
        first = drive(driver, env, text, scene_seed(int(test.episode_index[0])), options)
        sent = len(first.joints)
        words = first.understood.split()
        speed = driver.vocabulary.index(words[2]) if len(words) > 2 and words[2] in driver.vocabulary else -1
        assert first.steps == driver.lengths.get(speed, max(driver.lengths.values()))  # its own speed's steps
        assert sent == first.steps - 1 or first.passed  # one target a step after the start pose, unless it succeeded
        assert len(seen) == sent and not all(np.array_equal(seen[0], s) for s in seen[1:])  # the scene moved
        again = drive(driver, env, text, scene_seed(int(test.episode_index[0])), options)
        np.testing.assert_array_equal(first.joints, again.joints)
        blind = Driver(driver.model, driver.normaliser, driver.vocabulary, driver.lengths,
                       lambda observation: pose_features(observation) * 0 + 1)  # sees nothing of the scene
        other = drive(blind, env, text, scene_seed(int(test.episode_index[0])), options)
        assert not np.allclose(other.joints[:sent], first.joints[:len(other.joints)])
    finally:
        env.close()


def test_fresh_scenes_are_not_the_recorded_ones(trained):
    seeds = {int(m["seed"]) for m in trained.episodes.meta}
    fresh = {scene_seed(int(i)) for i in trained.episodes.episode_index}
    assert len(fresh) == len(trained.episodes) and not fresh & seeds


def test_the_closed_loop_sample_is_the_first_patterns_of_each_action_in_fresh_scenes(trained, tmp_path):
    from pipeline.learn.execute import drive_tasks

    run = trained.run("pvae", 0)
    test = trained.episodes.subset(run.split.test)
    tasks = drive_tasks(test, tmp_path / "m.safetensors", tmp_path / "cae.safetensors", {0: 5}, per_action=1)
    actions = [m["action"] for m in test.meta]
    assert sorted(t.options["action"] for t in tasks) == sorted(set(actions))  # every action once
    texts = dict(zip(test.episode_index.tolist(), episode_descriptions(test), strict=True))
    for task in tasks:
        first = min(int(i) for i, m in zip(test.episode_index, test.meta, strict=True)
                    if m["action"] == task.options["action"])
        assert task.seed == scene_seed(first) and task.text == texts[first]
        assert task.objects[:2] == ("colour", test.meta[0]["left_shape"])  # cubes named by their colour
    assert drive_tasks(test, tmp_path, tmp_path, {0: 5}, per_action=0) == []


def test_every_kind_and_shift_drives_the_same_fresh_scenes_with_its_own_text(trained, tmp_path):
    from pipeline.learn.execute import drive_tasks

    run = trained.run("pvae", 0)
    test = trained.episodes.subset(run.split.test)
    args = (test, tmp_path / "m.safetensors", tmp_path / "cae.safetensors", {0: 5})
    standard = drive_tasks(*args, per_action=1)
    reordered = drive_tasks(*args, per_action=1, kind="changed_word_order")
    shifted = drive_tasks(*args, per_action=1, shift=(0.02, 20.0))
    assert [t.seed for t in reordered] == [t.seed for t in shifted] == [t.seed for t in standard]
    texts = dict(zip(test.episode_index.tolist(), episode_descriptions(test, "changed_word_order"), strict=True))
    assert {t.text for t in reordered} <= set(texts.values())
    assert all(a.text != b.text for a, b in zip(reordered, standard, strict=True))  # the speed word comes first
    assert [t.text for t in shifted] == [t.text for t in standard] and {t.shift for t in shifted} == {(0.02, 20.0)}
    assert {t.shift for t in standard} == {(0.0, 0.0)}


def test_the_control_commands_another_action_of_the_same_scene_and_is_judged_as_the_patterns_own(trained, tmp_path):
    from pipeline.learn.execute import OTHER_COMMAND, drive_tasks, other_commands
    from pipeline.sim.env import parse_task
    from pipeline.sim.objects import ObjectSpec
    from pipeline.sim.scene import Arrangement

    run = trained.run("pvae", 0)
    test = trained.episodes.subset(run.split.test)
    for meta, text in zip(test.meta, other_commands(test), strict=True):
        arrangement = Arrangement(*(ObjectSpec.named(meta[f"{s}_object"], "colour") for s in ("left", "right")))
        other = parse_task(text, arrangement, "colour")
        assert other.speed == meta["speed"] and (other.verb, other.side) != (meta["verb"], meta["side"]), (text, meta)
    assert other_commands(test) == other_commands(test)  # drawn per episode index
    args = (test, tmp_path / "m.safetensors", tmp_path / "cae.safetensors", {0: 5})
    control, standard = drive_tasks(*args, per_action=1, kind=OTHER_COMMAND), drive_tasks(*args, per_action=1)
    assert [(t.seed, t.options) for t in control] == [(t.seed, t.options) for t in standard]  # judged as its own
    assert all(a.text != b.text for a, b in zip(control, standard, strict=True))

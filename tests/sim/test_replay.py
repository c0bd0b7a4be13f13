"""Executing a trajectory open-loop in a recorded episode's scene (language→action, executed)."""

from __future__ import annotations

import numpy as np

from pipeline.config import SimulateConfig
from pipeline.formats.mcap_episode import read_episode
from pipeline.sim.dataset import episode_filename, plan
from pipeline.sim.recorder import EpisodeRecorder
from tests.conftest import small_dataset_config


def _recorded(small_dataset, index: int):
    spec = plan("small", small_dataset_config())[index]
    return spec, read_episode(small_dataset / episode_filename(index))


def test_replaying_the_recorded_motion_rebuilds_the_scene_and_passes_the_check(small_dataset):
    with EpisodeRecorder(SimulateConfig()) as recorder:
        for index in range(6):
            spec, episode = _recorded(small_dataset, index)
            frames, check = recorder.replay(spec.arrangement, spec.action, episode.record.seed,
                                            episode.joint_positions)
            # the objects stand exactly where they stood when the episode was recorded
            np.testing.assert_allclose(frames["object_poses"][0], episode.object_poses[0], atol=1e-6)
            assert check.passed, (spec.action.name, check)
            assert "images" not in frames  # physics only unless asked to render


def test_a_motion_that_misses_fails_the_check_and_render_gives_frames(small_dataset):
    spec, episode = _recorded(small_dataset, 0)
    still = np.repeat(episode.joint_positions[:1], len(episode.joint_positions), 0)  # never leaves home
    with EpisodeRecorder(SimulateConfig()) as recorder:
        frames, check = recorder.replay(spec.arrangement, spec.action, episode.record.seed, still, render=True)
        wrong, other = recorder.replay(spec.arrangement, spec.action, episode.record.seed,
                                       _recorded(small_dataset, 1)[1].joint_positions)  # the other action's motion
    assert not check.passed and abs(check.target_displacement) < 1e-3
    assert frames["images"].shape == (len(still), 120, 160, 3)
    assert not other.passed, (spec.action.name, _recorded(small_dataset, 1)[0].action.name, other)

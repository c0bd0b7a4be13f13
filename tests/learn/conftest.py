"""Fixtures of the learning tests: the small real dataset laid out as ``data/``, and one trained experiment."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from pipeline import paths
from pipeline.config import Params
from pipeline.learn.data import EpisodeSet
from pipeline.learn.runs import Run, load_experiment_data, plan_runs
from pipeline.learn.train import TrainResult, group_runs, train_group
from tests.learn.common import DATASET, EXPERIMENT, FEATURES, make_params, one_thread, write_params, write_pose_features


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Every test here on one torch thread (and the other test packages unaffected)."""
    with one_thread():
        yield


@pytest.fixture(scope="session")
def learn_data(small_lerobot, tmp_path_factory) -> Path:
    """A ``data/`` folder: ``lerobot/small`` (the converted small dataset) and ``features/small/poses.parquet``."""
    data = tmp_path_factory.mktemp("learn") / "data"
    (data / "lerobot").mkdir(parents=True)
    (data / "lerobot" / DATASET).symlink_to(small_lerobot, target_is_directory=True)
    write_pose_features(small_lerobot, paths.features(DATASET, FEATURES, data))
    return data


@dataclass
class Trained:
    """Experiment ``learn`` trained once (PVAE and PRAE, 2 folds: one 4-member ensemble) in ``root``."""

    root: Path  # holds params.yaml, data (a link) and models/, as a project folder does
    params: Params
    episodes: EpisodeSet
    runs: list[Run]
    results: list[TrainResult]

    @property
    def models(self) -> Path:
        return self.root / "models"

    def run(self, method: str, fold: int) -> Run:
        return next(r for r in self.runs if r.method == method and r.fold == fold)


@pytest.fixture(scope="session")
def trained(learn_data, tmp_path_factory) -> Trained:
    root = tmp_path_factory.mktemp("project")
    write_params(root / "params.yaml")
    (root / "data").symlink_to(learn_data, target_is_directory=True)
    params = make_params()
    episodes = load_experiment_data(params, EXPERIMENT, learn_data)
    runs = plan_runs(params, EXPERIMENT, episodes)
    with one_thread():
        results = [train_group(group, episodes, params, root / "models") for group in group_runs(runs, True)]
    return Trained(root, params, episodes, runs, results)


"""A row of three objects through the learning side: trained, evaluated and its motions executed in its scenes."""

from __future__ import annotations

import pytest

from pipeline import paths
from pipeline.config import ConvertConfig, SimulateConfig
from pipeline.formats.convert import convert_dataset
from pipeline.learn.evaluate import evaluate_run
from pipeline.learn.execute import execute_all, execution_plan, summarise_execution
from pipeline.learn.runs import load_experiment_data, plan_runs
from pipeline.learn.train import group_runs, train_group
from pipeline.sim.dataset import simulate_dataset
from tests.conftest import small_dataset_config
from tests.learn.common import EXPERIMENT, FEATURES, make_params, write_pose_features

ROW = "red+green+blue"


@pytest.fixture(scope="module")
def row_project(tmp_path_factory):
    """Push and pull of each of three cubes in a row (6 patterns), converted, with pose features, trained."""
    root = tmp_path_factory.mktemp("row-project")
    config = small_dataset_config(objects_per_scene=3, arrangements=[ROW], verbs=["push", "pull"])
    raw = root / "raw"
    simulate_dataset("small", config, SimulateConfig(), raw, workers=1)
    data = root / "data"
    convert_dataset(raw, data / "lerobot" / "small", ConvertConfig(), workers=1)
    write_pose_features(data / "lerobot" / "small", paths.features("small", FEATURES, data))
    params = make_params({f"experiments.{EXPERIMENT}.methods": ["pvae"]})
    episodes = load_experiment_data(params, EXPERIMENT, data)
    runs = plan_runs(params, EXPERIMENT, episodes)
    for group in group_runs(runs, True):
        train_group(group, episodes, params, root / "models")
    return params, episodes, runs, root / "models"


def test_a_row_of_three_trains_evaluates_and_executes(row_project):
    params, episodes, runs, models = row_project
    assert episodes.vision[FEATURES].shape[-1] == 21  # three objects' poses, 7 numbers each
    assert {m["side"] for m in episodes.meta} == {"left", "middle", "right"}
    for run in runs:
        metrics, _ = evaluate_run(run.weights_path(models), episodes)
        assert 0.0 <= metrics["test"]["action_to_language"]["accuracy"] <= 1.0
        assert metrics["train"]["action_to_language"]["accuracy"] > 0.5  # it learnt the row's descriptions
    plan = execution_plan(params, EXPERIMENT, episodes, models)
    outcomes = execute_all(plan.tasks, params.simulate, workers=1)
    result = summarise_execution(EXPERIMENT, plan, outcomes)
    assert result["recorded"]["success"] == 1.0  # every recorded motion, replayed in its row, passes
    assert 0.0 <= result["methods"]["pvae"]["summary"]["standard"]["success_mean"] <= 1.0

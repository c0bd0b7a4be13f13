"""The learning stages as plain functions of an explicit workspace: two workspaces in one process, side by side,
each writing only below its own roots, each with its own params; typed results."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from safetensors.torch import load_file

from pipeline.learn import stages
from pipeline.outputs import OutputRefused
from pipeline.workspace import Workspace
from tests.learn.common import EXPERIMENT, write_params


def _files(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}


def test_two_workspaces_train_and_evaluate_side_by_side_in_one_process(learn_data, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the default workspace's roots (models/, reports/) would be here
    params = write_params(tmp_path / "params.yaml", {"train.iterations": 12, "train.checkpoint_every": 6})
    first = Workspace(data=learn_data, models=tmp_path / "a" / "models", reports=tmp_path / "a" / "reports",
                      params_file=params)
    second = replace(first, models=tmp_path / "b" / "models", reports=tmp_path / "b" / "reports",
                     profile={"train": {"seed": 5}})  # a study's profile: another seed
    assert first.params().train.seed == 0 and second.params().train.seed == 5

    trained = {ws.models: stages.train(ws, EXPERIMENT) for ws in (first, second)}
    evaluated = {ws.models: stages.evaluate(ws, EXPERIMENT) for ws in (first, second)}

    for ws in (first, second):
        result = trained[ws.models]
        assert isinstance(result, stages.Trained) and len(result.final) == 4  # 2 methods x 2 folds
        assert sum(g.runs for g in result.groups) == 4
        assert isinstance(evaluated[ws.models], stages.Evaluated)
        assert evaluated[ws.models].path == ws.metrics(EXPERIMENT) and ws.metrics(EXPERIMENT).is_file()
        assert set(json.loads(ws.metrics(EXPERIMENT).read_text())["methods"]) == {"pvae", "prae"}
        assert ws.train_curves(EXPERIMENT).is_file() and ws.run_weights(EXPERIMENT, "pvae", 0).is_file()
    assert not (tmp_path / "models").exists() and not (tmp_path / "reports").exists()
    assert _files(tmp_path / "a") == _files(tmp_path / "b")  # the same outputs, each below its own roots
    weights = [load_file(ws.run_weights(EXPERIMENT, "pvae", 0)) for ws in (first, second)]
    assert any(not (weights[0][k] == weights[1][k]).all() for k in weights[0])  # each trained with its own seed


def test_train_refuses_weights_it_did_not_write(learn_data, tmp_path):
    """A model's marker is its .json sidecar: a weights file without one (a user's) is refused, untouched."""
    ws = Workspace(data=learn_data, models=tmp_path / "models", reports=tmp_path / "reports",
                   params_file=write_params(tmp_path / "params.yaml", {"train.iterations": 6}))
    mine = ws.run_weights(EXPERIMENT, "prae", 1)
    mine.parent.mkdir(parents=True)
    mine.write_bytes(b"my own model")
    with pytest.raises(OutputRefused, match="has no fold-1.json beside it, so no stage of ours wrote it"):
        stages.train(ws, EXPERIMENT)
    assert mine.read_bytes() == b"my own model"
    assert sorted(p.name for p in mine.parent.iterdir()) == ["fold-1.safetensors"]

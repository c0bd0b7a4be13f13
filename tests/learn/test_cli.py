"""``pvae train | evaluate | translate`` as a user runs them: a subprocess in a project folder."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from tests.learn.common import EXPERIMENT, write_params


def pvae(cwd: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "COLUMNS": "200", "NO_COLOR": "1"}
    return subprocess.run([sys.executable, "-m", "pipeline.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


def _clean_error(result: subprocess.CompletedProcess) -> None:
    assert result.returncode == 2, result.stderr
    assert "error:" in result.stderr and "Traceback" not in result.stderr


def test_train_rejects_an_unknown_method(trained):
    result = pvae(trained.root, "train", EXPERIMENT, "--method", "nosuch")
    _clean_error(result)
    assert "--method 'nosuch': not a method of experiment learn (its methods: pvae, prae)" in result.stderr


def test_train_names_a_missing_feature_file(trained):
    result = pvae(trained.root, "train", "nofeatures")
    _clean_error(result)
    assert "data/features/small/channel_separated.parquet: feature file not found" in result.stderr


def test_train_writes_weights_and_loss_curves(learn_data, tmp_path):
    write_params(tmp_path / "params.yaml", {"train.log_every": 1})
    (tmp_path / "data").symlink_to(learn_data, target_is_directory=True)
    result = pvae(tmp_path, "train", EXPERIMENT, "--method", "pvae", "--fold", "1", "--iterations", "3")
    assert result.returncode == 0, result.stderr
    assert "pvae/fold-1: total" in result.stderr
    assert (tmp_path / "models" / EXPERIMENT / "pvae" / "fold-1.safetensors").is_file()
    assert not (tmp_path / "models" / EXPERIMENT / "pvae" / "fold-0.safetensors").exists()
    with open(tmp_path / "reports" / "train" / f"{EXPERIMENT}.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert set(rows[0]) == {"step", "method", "fold", "total", "language", "action", "binding", "kl"}
    assert [(r["step"], r["method"], r["fold"]) for r in rows] == [(str(s), "pvae", "1") for s in (1, 2, 3)]
    assert all(float(r["total"]) > 0 for r in rows)


def test_translate_lists_the_vocabulary_for_an_unknown_word(trained):
    result = pvae(trained.root, "translate", "push purpel slowly", "--experiment", EXPERIMENT, "--method", "pvae")
    _clean_error(result)
    assert "unknown word 'purpel'" in result.stderr
    vocabulary = result.stderr.split("the vocabulary is:", 1)[1].split(", ")
    assert {"push", "red", "slowly", "scarlet"} <= {w.strip() for w in vocabulary}


def test_translate_turns_a_command_into_joints(trained, tmp_path):
    out = tmp_path / "push.json"
    result = pvae(trained.root, "translate", "push red fast", "--experiment", EXPERIMENT, "--method", "prae",
                  "--fold", "1", "--scene", "red+blue", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "'push red fast' understood as '" in result.stderr
    written = json.loads(out.read_text())
    assert written["text"] == "push red fast" and len(written["joint_names"]) == 5
    joints = np.array(written["joints"])
    assert joints.ndim == 2 and joints.shape[1] == 5 and np.isfinite(joints).all()


def test_evaluate_writes_the_metrics_of_every_run(trained):
    result = pvae(trained.root, "evaluate", EXPERIMENT)
    assert result.returncode == 0, result.stderr
    path = trained.root / "reports" / "metrics" / f"{EXPERIMENT}.json"
    assert f"wrote {Path('reports') / 'metrics' / f'{EXPERIMENT}.json'}" in result.stderr
    metrics = json.loads(path.read_text())
    assert metrics["experiment"] == EXPERIMENT and metrics["dataset"] == "small" and metrics["split"] == "folds"
    assert set(metrics["methods"]) == {"pvae", "prae"}
    for method, entry in metrics["methods"].items():
        assert set(entry["folds"]) == {"fold-0", "fold-1"}
        for fold in entry["folds"].values():
            for side in ("train", "test"):
                for direction in ("action_to_language", "language_to_language"):
                    numbers = fold[side][direction]
                    assert numbers["true"] + numbers["false"] == 3 and 0 <= numbers["accuracy"] <= 1
                    assert numbers["accuracy"] == numbers["true"] / 3
                for direction in ("language_to_action", "action_to_action"):
                    assert fold[side][direction]["nrmse"] >= 0 and len(fold[side][direction]["nrmse_per_joint"]) == 5
            assert fold["train"]["action_to_language"]["accuracy"] == 1.0, method
        summary = entry["summary"]
        assert summary["train"]["action_to_language"] == {"accuracy_mean": 1.0, "accuracy_std": 0.0, "true": 6,
                                                          "false": 0}
        assert summary["test"]["action_to_language"]["true"] + summary["test"]["action_to_language"]["false"] == 6
    latents = np.load(trained.root / "reports" / "latents" / EXPERIMENT / "pvae-fold-0.npz")
    assert latents["language"].shape == (3, 16)

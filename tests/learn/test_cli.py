"""``pvae train | evaluate | translate`` as a user runs them: a subprocess in a project folder."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import load_params
from pipeline.learn.runs import training_settings
from tests.learn.common import EXPERIMENT, write_params

NONE_WRONG = {"verb": 0, "object": 0, "speed": 0, "eos": 0}


def pvae(cwd: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "COLUMNS": "200", "NO_COLOR": "1"}
    return subprocess.run([sys.executable, "-m", "pipeline", *args], cwd=cwd, env=env, capture_output=True,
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
    # the method's own iterations are overridden too: 3 steps, not 50
    write_params(tmp_path / "params.yaml", {"train.log_every": 1, "methods.pvae.iterations": 50})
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
    assert result.returncode == 1 and "Traceback" not in result.stderr  # a refusal, not a usage error
    assert "refused 'push purpel slowly': the word 'purpel' is not what the model can read" in result.stderr
    vocabulary = result.stderr.split("the vocabulary is:", 1)[1].split("; nothing moved")[0].split(", ")
    assert {"push", "red", "slowly", "scarlet"} <= {w.strip() for w in vocabulary}


@pytest.mark.parametrize("text", ["make me a sandwich", "push banana fast"])
def test_translate_refuses_what_the_model_cannot_have_understood_and_moves_nothing(trained, tmp_path, text):
    out = tmp_path / "motion.json"
    result = pvae(trained.root, "translate", text, "--experiment", EXPERIMENT, "--method", "pvae", "--scene",
                  "red+blue", "--out", str(out), "--execute", "--json")
    assert result.returncode == 1 and not out.exists(), result.stderr
    assert f"refused '{text}': the word " in result.stderr and "nothing moved" in result.stderr
    assert "Traceback" not in result.stderr and "executed" not in result.stderr
    verdict = json.loads(result.stdout.strip().splitlines()[-1])
    assert verdict["accepted"] is False and verdict["refused"].startswith("the word ")
    assert verdict["rule"]["measure"] in ("distance", "drift", "doubt") and verdict["scene"] == "red+blue"


def test_translate_turns_a_command_into_joints(trained, tmp_path):
    out = tmp_path / "push.json"
    result = pvae(trained.root, "translate", "push red fast", "--experiment", EXPERIMENT, "--method", "prae",
                  "--fold", "1", "--scene", "red+blue", "--out", str(out), "--no-refuse")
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
    params = load_params(trained.root / "params.yaml")
    for method, entry in metrics["methods"].items():
        assert entry["trained_with"] == training_settings(params, method)  # read from the models, equal to the params'
        assert set(entry["folds"]) == {"fold-0", "fold-1"}
        for fold in entry["folds"].values():
            for side in ("train", "test"):
                for direction in ("action_to_language", "language_to_language"):
                    numbers = fold[side][direction]
                    assert numbers["true"] + numbers["false"] == 3 and 0 <= numbers["accuracy"] <= 1
                    assert numbers["accuracy"] == numbers["true"] / 3
                for direction in ("language_to_action", "language_to_action_first_frame", "action_to_action"):
                    assert fold[side][direction]["nrmse"] >= 0 and len(fold[side][direction]["nrmse_per_joint"]) == 5
                assert 0 <= fold[side]["language_to_action_first_frame"]["length_correct"] <= 1
            assert fold["train"]["action_to_language"]["accuracy"] == 1.0, method
        summary = entry["summary"]
        assert summary["train"]["action_to_language"] == {"accuracy_mean": 1.0, "accuracy_std": 0.0, "true": 6,
                                                          "false": 0, "wrong_words": NONE_WRONG}
        assert summary["test"]["action_to_language"]["true"] + summary["test"]["action_to_language"]["false"] == 6
    latents = np.load(trained.root / "reports" / "latents" / EXPERIMENT / "pvae-fold-0.npz")
    assert latents["language"].shape == (3, 16)
    headline = json.loads((trained.root / "reports" / "results" / f"{EXPERIMENT}.json").read_text())
    test = metrics["methods"]["pvae"]["summary"]["test"]
    assert headline["pvae"]["action_to_language_accuracy"] == {
        "mean": round(test["action_to_language"]["accuracy_mean"], 6),
        "std": round(test["action_to_language"]["accuracy_std"], 6)}
    assert set(headline["prae"]) == {"action_to_language_accuracy", "language_to_language_accuracy",
                                     "language_to_action_nrmse", "language_to_action_first_frame_nrmse"}


def test_evaluate_refuses_a_method_whose_folds_trained_with_other_settings(trained, tmp_path):
    import shutil

    root = tmp_path / "project"
    shutil.copytree(trained.root, root, symlinks=True)
    sidecar = root / "models" / EXPERIMENT / "prae" / "fold-1.json"
    edited = json.loads(sidecar.read_text())
    edited["model"]["alpha"] += 1.0
    sidecar.write_text(json.dumps(edited))
    result = pvae(root, "evaluate", EXPERIMENT)
    _clean_error(result)
    assert f"{Path('models') / EXPERIMENT / 'prae'}: fold 1 was trained with other settings than the folds before it " \
           f"(model.alpha {edited['model']['alpha']!r} -> {edited['model']['alpha'] - 1.0!r})" in result.stderr


def test_evaluate_scores_the_description_kinds_the_lstm_can_read(trained):
    result = pvae(trained.root, "evaluate", EXPERIMENT)
    assert result.returncode == 0, result.stderr
    metrics = json.loads((trained.root / "reports" / "metrics" / f"{EXPERIMENT}.json").read_text())
    kinds = metrics["methods"]["pvae"]["folds"]["fold-0"]["test"]["description_kinds"]
    assert set(kinds) == {"standard", "changed_word_order"}  # the other kinds have words outside the vocabulary
    standard = kinds["standard"]["language_to_language"]
    assert standard == {k: metrics["methods"]["pvae"]["folds"]["fold-0"]["test"]["language_to_language"][k]
                        for k in ("accuracy", "true", "false")}  # the same sentences as the plain direction
    summary = metrics["methods"]["pvae"]["summary"]["test"]["description_kinds"]["changed_word_order"]
    assert summary["language_to_language"]["true"] + summary["language_to_language"]["false"] == 6


def test_execute_runs_every_test_trajectory_in_its_scene(trained):
    result = pvae(trained.root, "execute", EXPERIMENT, "--workers", "1", timeout=300)
    assert result.returncode == 0, result.stderr
    report = json.loads((trained.root / "reports" / "execution" / f"{EXPERIMENT}.json").read_text())
    assert report["recorded"] == {**report["recorded"], "success": 1.0, "true": 6, "false": 0}
    for method in ("pvae", "prae"):
        summary = report["methods"][method]["summary"]
        assert set(summary) == {"standard", "changed_word_order", "first_frame"}
        for kind in summary.values():
            assert kind["true"] + kind["false"] == 6 and 0 <= kind["success_mean"] <= 1
    assert "recorded motion: 100.0 % of 6 test episodes pass the check" in result.stderr
    headline = json.loads((trained.root / "reports" / "results" / f"{EXPERIMENT}-execution.json").read_text())
    assert headline["recorded_success"] == 1.0
    assert headline["pvae"]["standard"]["mean"] == round(report["methods"]["pvae"]["summary"]["standard"]["success_mean"], 6)


@pytest.mark.slow
def test_execute_on_ray_writes_the_same_results_as_the_local_processes(trained):
    path = trained.root / "reports" / "execution" / f"{EXPERIMENT}.json"
    local = pvae(trained.root, "execute", EXPERIMENT, "--workers", "2", timeout=300)
    assert local.returncode == 0, local.stderr
    expected = path.read_bytes()
    on_ray = pvae(trained.root, "execute", EXPERIMENT, "--workers", "2", "--engine", "ray", timeout=300)
    assert on_ray.returncode == 0, on_ray.stderr
    assert path.read_bytes() == expected


def test_translate_executes_a_command_and_saves_it_beside_the_recording(trained, tmp_path):
    import rerun.chunk as rrc

    out = tmp_path / "executed.rrd"
    result = pvae(trained.root, "translate", "push red fast", "--experiment", EXPERIMENT, "--method", "pvae",
                  "--scene", "red+blue", "--execute", "--save", str(out), "--no-refuse", timeout=300)
    assert result.returncode == 0, result.stderr
    assert "executed in the scene of episode" in result.stderr and ("success" in result.stderr
                                                                    or "failure" in result.stderr)
    reader = rrc.RrdReader(out)
    store = reader.store(store=reader.recordings()[0])
    rows: dict[str, int] = {}
    for chunk in store.stream().to_chunks():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + (0 if chunk.is_static else chunk.num_rows)
    # the executed camera and joints, and the recorded ones beside them, every frame
    for entity in ("/camera/head", "/camera/recorded", "/joints/l_elbow_y", "/joints/l_elbow_y/recorded"):
        assert rows.get(entity, 0) >= 50, (entity, sorted(rows))

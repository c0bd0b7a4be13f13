"""The whole ``dvc repro`` on the tiny profile, in a temporary copy of the repository.

Runs every stage for real (simulation, conversion, both CAEs, PRAE / PVAE / PVAE-BERT training,
evaluation, execution in the simulator, the report) at the smallest size, then checks that every
output DVC records exists and that the report has every table and figure.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SECTIONS = ("## Targets", "## Choices made on validation data", "Table 3", "## The authors' corpus", "Which word is wrong", "Table 4", "Table 5", "executed in the simulator",
            "Figure 4", "Figure 5", "Free-form commands and the right to refuse", "Wall time of each stage", "Datasets", "object probe", "## Params")


def _copy_repository(target: Path) -> None:
    """Tracked and untracked (not ignored) files, without the committed outputs of a previous run."""
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, check=True,
                            capture_output=True, text=True).stdout.splitlines()
    for name in listed:
        # outputs are left out; pvae select's results are committed inputs of the report stage, as in a clone
        outputs = (name.startswith(("reports/", "corpus/reports/")) and not name.startswith("reports/selection/")) \
            or (name.startswith("studies/") and "/reports/" in name)
        if outputs or name.endswith("dvc.lock") or not (REPO / name).is_file():
            continue
        (target / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, target / name)
    subprocess.run(["git", "init", "-q"], cwd=target, check=True)


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True)


@pytest.mark.slow
def test_dvc_repro_on_the_tiny_profile_makes_every_output_and_the_report(tmp_path):
    repo = tmp_path / "repo"
    _copy_repository(repo)
    assert _run(["pvae", "profile", "tiny", "--write", "params.yaml"], repo).returncode == 0
    result = _run(["dvc", "repro"], repo)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]

    lock = yaml.safe_load((repo / "dvc.lock").read_text())
    outputs = [out["path"] for stage in lock["stages"].values() for out in stage.get("outs", [])]
    assert len(lock["stages"]) >= 25 and outputs
    missing = [path for path in outputs if not (repo / path).exists()]
    assert not missing, missing
    status = _run(["dvc", "status", "dvc.yaml"], repo)
    assert "up to date" in status.stdout, status.stdout

    report = (repo / "reports" / "report.md").read_text()
    for section in SECTIONS:
        assert section in report, section
    # one budget: the tiny profile trains every method 4 steps; the report says so
    steps = report.split("Optimiser steps per model", 1)[1].split("\n", 1)[0]
    assert "PVAE + channel-separated CAE 4" in steps and "PRAE + regular CAE 4" in steps, steps
    assert "Not run in this checkout" in report.split("## The authors' corpus", 1)[1]  # no corpus given
    assert "(`train.matmul_precision: float32`)" in steps, steps  # the default
    for image in ("figure4.png", "figure5-pvae-cs.png", "figure5-pvae-bert-cs.png", "loss.png"):
        assert (repo / "reports" / "figures" / image).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", image
    html = (repo / "reports" / "report.html").read_text()
    assert "data:image/png;base64," in html and "<table>" in html and 'src="figures/' not in html

    metrics = json.loads(_run(["dvc", "metrics", "show", "--json"], repo).stdout)
    # the main pipeline's (the studies' pipeline names its stages' timings by fold, e.g. the fold CAEs')
    shown = json.dumps({path: value for path, value in metrics[""]["data"].items()
                        if not path.startswith(("studies/", "corpus/"))})
    for name in ("reports/results/exp2.json", "reports/results/exp1a-execution.json", "reports/timings/train-exp1b.json"):
        assert name in shown, name
    # the headline numbers only: the per-fold detail is an output the report reads, not a DVC metric
    assert "reports/metrics/exp2.json" not in shown and "fold-0" not in shown
    results = json.loads((repo / "reports" / "results" / "exp1b.json").read_text())
    assert set(results["pvae-cs"]) == {"action_to_language_accuracy", "language_to_language_accuracy",
                                       "language_to_action_nrmse", "language_to_action_first_frame_nrmse"}
    # the variants of the study: the replicates with CAEs of their own, the paper's configuration on the main CAEs
    studies = _run(["dvc", "repro", "studies/dvc.yaml"], repo)
    assert studies.returncode == 0, studies.stdout[-4000:] + studies.stderr[-4000:]
    written = yaml.safe_load((repo / "params.yaml").read_text())
    for study in written["replicates"] + written["studies"]:
        for experiment in written["experiments"]:
            assert (repo / "studies" / study / "reports" / "metrics" / f"{experiment}.json").exists(), (study, experiment)
    weights = "exp1b/pvae-cs/fold-0.safetensors"
    assert (repo / "studies" / "seed-1" / "models" / weights).read_bytes() != (repo / "models" / weights).read_bytes()
    features = "features/colours/channel_separated.parquet"
    own = repo / "studies" / "seed-1" / "data" / features
    assert own.read_bytes() != (repo / "data" / features).read_bytes()  # another CAE draw, its own features
    assert not (repo / "studies" / "paper" / "data").exists()  # the configuration reads the main study's
    # the fold_cae ablation: each fold's CAE trained without its test patterns, the model on its own features
    for fold in written["fold_cae"]["folds"]:
        name = f"channel_separated-{written['fold_cae']['experiment']}-fold-{fold}"
        dataset = written["fold_cae"]["dataset"]
        trained = json.loads((repo / "studies" / "fold-cae" / "models" / "cae" / dataset / f"{name}.json").read_text())
        assert trained["training"]["excluded_episodes"] > 0, trained["training"]
        assert (repo / "studies" / "fold-cae" / "data" / "features" / dataset / f"{name}.parquet").exists()
    assert "up to date" in _run(["dvc", "status", "dvc.yaml"], repo).stdout  # the main study is untouched
    assert _run(["dvc", "repro", "-f", "-s", "report"], repo).returncode == 0
    report = (repo / "reports" / "report.md").read_text()
    table3 = report.split("## Table 3", 1)[1].split("\n## ", 1)[0]
    assert "paper configuration (runs)" in table3 and "seed-1" in table3, table3[:600]
    assert "3 CAE draws" in table3, table3[:600]
    row = next(r for r in table3.splitlines() if r.startswith("| PVAE + channel-separated CAE | Experiment 1b") and "| test |" in r)
    assert row.count("(6)") == 1 and row.count("(2)") == 1, row  # ours: 2 folds x 3 seeds; the paper's: 2 folds
    paired = report.split("### Paired comparison", 1)[1].split("\n## ", 1)[0]
    ablation = report.split("### CAEs without test frames", 1)[1].split("\n## ", 1)[0]
    assert "the fold's CAE" in ablation and "| mean |" in ablation, ablation[:800]
    assert "| 6 |" in paired and "Wilcoxon" in paired, paired

    # an edit of the learning rate reruns training and what follows, never the simulation or the CAEs
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["train"]["lr"] = 0.002
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    stale = set(json.loads(_run(["dvc", "status", "--json", "dvc.yaml"], repo).stdout))
    assert {"train@exp1a", "train@exp2"} <= stale, stale
    assert all(name.split("@")[0] in {"train", "evaluate", "execute", "report"} for name in stale), stale

    execution = json.loads((repo / "reports" / "execution" / "exp2.json").read_text())
    kinds = {"standard", "changed_word_order", "full_command", "please_full_command", "full_command_please",
             "changed_order_full_command_please", "polite_request"}
    assert set(execution["methods"]["pvae-bert-cs"]["summary"]) == {
        *kinds, "first_frame", "closed_loop", "closed_loop:other_command",
        *(f"closed_loop:{k}" for k in kinds - {"standard"})}
    for kind in ("closed_loop", "closed_loop:polite_request"):
        driven = execution["methods"]["pvae-bert-cs"]["summary"][kind]
        assert driven["true"] + driven["false"] == 2 * 6  # each fold: one pattern of each of the 6 FAST actions
    shifted = json.loads((repo / "reports" / "execution" / "exp1a.json").read_text())["methods"]["pvae-cs"]["summary"]
    assert {"closed_loop", "closed_loop:changed_word_order", "closed_loop+0.04m40deg"} <= set(shifted), sorted(shifted)
    assert "### Closed loop in shifted scenes" in report and (repo / "reports" / "figures" / "robustness.png").exists()
    assert execution["recorded"]["success"] == 1.0  # the recorded motion, replayed, always does its job

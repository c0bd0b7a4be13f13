"""Profiles (params overrides for smaller runs) and step timings, through the ``pvae`` command."""

from __future__ import annotations

import json
import shlex
import shutil
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.config import ConfigError, load_params
from pipeline.profiles import flags, merged
from pipeline.timing import cpu_kind

REPO = Path(__file__).resolve().parents[1]


def _project(tmp_path: Path, monkeypatch) -> Path:
    shutil.copy(REPO / "params.yaml", tmp_path / "params.yaml")
    shutil.copytree(REPO / "profiles", tmp_path / "profiles")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_merge_replaces_values_and_lists_and_keeps_the_rest():
    base = {"a": {"x": 1, "y": [1, 2]}, "b": 2}
    assert merged(base, {"a": {"y": [3]}}) == {"a": {"x": 1, "y": [3]}, "b": 2}
    assert flags({"a": {"y": [[1, 2], [3]], "z": True}}) == ["-S", "a.y=[[1,2],[3]]", "-S", "a.z=true"]


def test_profile_prints_the_dvc_experiment_and_writes_valid_params(tmp_path, monkeypatch):
    _project(tmp_path, monkeypatch)
    runner = CliRunner()
    shown = runner.invoke(app, ["profile", "quick"])
    assert shown.exit_code == 0 and shown.stdout.startswith("dvc exp run -S ")
    assert "-S train.iterations=100" in shown.stdout
    written = runner.invoke(app, ["profile", "tiny", "--write", "tiny.yaml"])
    assert written.exit_code == 0
    tiny = load_params("tiny.yaml")
    assert tiny.train.iterations == 4 and tiny.datasets["colours"].speeds == ["fast"]
    assert tiny.experiments["exp2"].split == "folds" and tiny.corpus.experiments["original-exp1b"].folds == 2


def test_replicates_set_only_seeds_and_the_other_studies_keep_the_main_cae():
    """A replicate changes every seed of what is learnt and nothing else, so Table 3 can pool it with ours; a
    configuration (the paper's) leaves the CAEs alone, so it is trained on the main study's features, which
    studies/dvc.yaml gives its stages (a study setting cae there would read features no stage wrote)."""
    from pipeline.profiles import load_profile

    params = load_params(REPO / "params.yaml")
    assert params.replicates and params.studies
    for name in params.replicates:
        profile = load_profile(name, REPO / "profiles")
        assert profile == {"cae": {"seed": profile["cae"]["seed"]}, "train": {"seed": profile["train"]["seed"]}}, name
        assert profile["cae"]["seed"] != params.cae.seed and profile["train"]["seed"] != params.train.seed, name
    for name in params.studies:
        assert "cae" not in load_profile(name, REPO / "profiles"), name
    stages = yaml.safe_load((REPO / "studies" / "dvc.yaml").read_text())["stages"]
    assert stages["cae_train"]["matrix"]["study"] == stages["replicate_train"]["matrix"]["study"] == "${replicates}"
    assert "studies/${item.study}/data/features" in stages["replicate_train"]["deps"]
    assert stages["train"]["matrix"]["study"] == "${studies}" and "data/features" in stages["train"]["deps"]


def test_a_bad_profile_is_a_clear_error(tmp_path, monkeypatch):
    _project(tmp_path, monkeypatch)
    (tmp_path / "profiles" / "broken.yaml").write_text("train: {iterations: -1}\n")
    runner = CliRunner()
    missing = runner.invoke(app, ["profile", "nope"])
    assert missing.exit_code == 2 and "profile 'nope': no profiles/nope.yaml (profiles: broken, fold-cae, paper, quick, seed-1, seed-2, tiny)" in missing.output
    broken = runner.invoke(app, ["profile", "broken"])
    assert broken.exit_code == 2 and "train.iterations" in broken.output and "Traceback" not in broken.output


def test_a_profile_may_only_change_keys_the_params_hold(tmp_path, monkeypatch):
    _project(tmp_path, monkeypatch)
    (tmp_path / "profiles" / "extra.yaml").write_text("experiments:\n  exp1a: {fold_seed: 3}\n")
    result = CliRunner().invoke(app, ["profile", "extra"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "experiments.exp1a.fold_seed: params.yaml holds no such key" in result.output


@pytest.mark.parametrize("name", ["quick", "tiny"])
def test_dvc_takes_every_override_of_a_profile_command_as_printed(tmp_path, name):
    """`make quick` runs the printed `dvc exp run -S ...`: DVC's own override parser must accept it."""
    from tests.test_pipeline import _copy_repository, _run

    repo = tmp_path / "repo"
    _copy_repository(repo)
    _run(["git", "add", "-A"], repo)
    _run(["git", "-c", "user.name=test", "-c", "user.email=test@localhost", "commit", "-qm", "base"], repo)
    command = shlex.split(_run(["pvae", "profile", name], repo).stdout)  # as the shell reads it
    assert command[:3] == ["dvc", "exp", "run"], command
    dry = _run([*command, "--dry"], repo)
    assert "Could not override" not in dry.stderr + dry.stdout, dry.stderr
    assert "Running stage 'simulate@" in dry.stdout, dry.stdout[-2000:] + dry.stderr[-2000:]
    assert "corpus/dvc.yaml" not in dry.stdout and "studies/dvc.yaml" not in dry.stdout  # the main pipeline only


def test_timing_is_written_for_a_step_that_succeeds_only(tmp_path, monkeypatch):
    _project(tmp_path, monkeypatch)
    runner = CliRunner()
    assert runner.invoke(app, ["--timing", "failed", "profile", "nope"]).exit_code == 2
    assert not (tmp_path / "reports" / "timings" / "failed.json").exists()
    assert runner.invoke(app, ["--timing", "worked", "profile", "quick"]).exit_code == 0
    record = json.loads((tmp_path / "reports" / "timings" / "worked.json").read_text())
    assert record["step"] == "worked" and record["seconds"] >= 0 and record["cores"] >= 1
    assert record["cpu"] and record["cpu_kind"] == cpu_kind()


def test_the_cpu_kind_names_what_the_kernels_choose_by(tmp_path):
    for index, (kind, level, size) in enumerate([("Data", 1, "32K"), ("Instruction", 1, "32K"), ("Unified", 2, "512K"),
                                                 ("Unified", 3, "32768K")]):
        folder = tmp_path / f"index{index}"
        folder.mkdir()
        for name, value in (("type", kind), ("level", level), ("size", size)):
            (folder / name).write_text(f"{value}\n")
    (tmp_path / "index4").mkdir()  # unreadable: skipped, not an error
    kind = cpu_kind(tmp_path)
    assert kind.endswith("L1 32K, L2 512K, L3 32768K"), kind  # the instruction cache is not a float kernel's choice
    if Path("/proc/cpuinfo").exists() and "cpu family" in Path("/proc/cpuinfo").read_text():
        assert kind.startswith("cpu family "), kind


def test_report_names_the_missing_output_and_the_stage_to_run(tmp_path, monkeypatch):
    _project(tmp_path, monkeypatch)
    result = CliRunner().invoke(app, ["report"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "reports/metrics/exp1a.json: missing; run `pvae evaluate exp1a`" in result.output
    assert yaml.safe_load((tmp_path / "params.yaml").read_text())  # nothing was rewritten


def test_a_study_runs_with_its_profile_and_writes_below_its_own_folder(tmp_path, monkeypatch):
    """`pvae --study NAME`: every params file is read with profiles/NAME.yaml applied, models/ and reports/ move
    to studies/NAME/, data/ stays; an unknown study is one line. The study lives in a Workspace, not in a global:
    the default workspace of the same process is untouched."""
    from pipeline.workspace import Workspace

    root = _project(tmp_path, monkeypatch)
    timed = CliRunner().invoke(app, ["--study", "seed-2", "--timing", "probe", "profile", "paper", "--flags"])
    assert timed.exit_code == 0, timed.output
    assert (root / "studies" / "seed-2" / "reports" / "timings" / "probe.json").exists()
    study = Workspace.for_study("seed-2")
    assert study.params().train.seed == 2  # the study's profile, on every load
    assert study.params({"train.seed": 7}).train.seed == 7  # a candidate's override on top
    assert study.metrics("exp1b") == Path("studies/seed-2/reports/metrics/exp1b.json")
    assert study.run_weights("exp1b", "pvae-cs", 0) == Path("studies/seed-2/models/exp1b/pvae-cs/fold-0.safetensors")
    # a replicate's CAEs are its own (its profile sets cae.seed): so are their features; a configuration's are not
    assert study.params().cae.seed == 2 and study.cae_weights("colours", "regular") == \
        Path("studies/seed-2/models/cae/colours/regular.safetensors")
    assert study.features("colours", "regular") == Path("studies/seed-2/data/features/colours/regular.parquet")
    assert study.dataset("colours") == Path("data/lerobot/colours")
    assert Workspace.for_study("paper").features("colours", "regular") == Path("data/features/colours/regular.parquet")
    assert Workspace.for_study("fold-cae").features("shapes", "x") == Path("studies/fold-cae/data/features/shapes/x.parquet")
    assert Workspace(data=Path("elsewhere")).features("colours", "regular") == \
        Path("elsewhere/features/colours/regular.parquet")  # a workspace's own data/ holds its features
    (root / "profiles" / "seed-2.yaml").write_text("train: {seed: 2}\n")  # a replicate that keeps the main CAEs
    with pytest.raises(ConfigError, match=r"profiles/seed-2.yaml: a replicate must set cae.seed"):
        Workspace.for_study("seed-2")
    assert load_params(root / "params.yaml").train.seed == Workspace().params().train.seed != 2
    assert Workspace().metrics("exp1b") == Path("reports/metrics/exp1b.json")

    unknown = CliRunner().invoke(app, ["--study", "nope", "profile", "paper"])
    assert unknown.exit_code == 2 and "profile 'nope': no profiles/nope.yaml" in unknown.output
    assert "Traceback" not in unknown.output

import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.config import ConfigError, load_params, parse_params

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

REPO = Path(__file__).resolve().parents[1]


def test_repository_params_are_valid():
    params = load_params(REPO / "params.yaml")
    assert set(params.datasets) >= {"colours", "shapes"}
    assert params.datasets["colours"].object_words == ["red", "green", "blue", "yellow", "cyan", "violet"]
    assert params.simulate.trajectory.steps("slow") == 100 and params.simulate.trajectory.steps("fast") == 50


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"simulate": {"camera": {"widht": 160}}}, r"simulate\.camera\.widht: unknown key"),
        ({"simulat": {}}, r"simulat: unknown key"),
        ({"datasets": {"x": {"groups": [["red", "purpel"]]}}}, r"datasets\.x\.groups: unknown colour 'purpel'"),
        ({"datasets": {"x": {"named_by": "shape", "groups": [["car", "boat"]]}}}, r"unknown shape 'boat'"),
        ({"datasets": {"x": {"groups": [["red", "blue"]], "repetitions": -1}}}, r"datasets\.x\.repetitions: .*greater than or equal to 1"),
        ({"simulate": {"camera": {"width": "wide"}}}, r"simulate\.camera\.width: .*integer"),
        ({"simulate": {"physics": {"fps": 7}}}, r"simulate\.physics: .*multiple of fps"),
        ({"datasets": {"x": {"groups": [["red"]]}}}, r"datasets\.x\.groups: .*at least two objects"),
        ({"datasets": {"x": {"groups": [["red", "blue"]], "arrangements": ["red+red"]}}}, r"arrangement 'red\+red'"),
        ({"datasets": {"x": {}}}, r"datasets\.x\.groups: required key is missing"),
        ({"replicates": ["seed-1"], "studies": ["seed-1"]}, r"studies: 'seed-1' is also in replicates"),
    ],
)
def test_bad_params_name_the_key(raw, message):
    with pytest.raises(ConfigError, match=message):
        parse_params(raw)


def test_overrides_are_validated_like_the_file(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("datasets:\n  d:\n    groups: [[red, blue]]\n")
    assert load_params(path, {"datasets.d.repetitions": 2}).datasets["d"].repetitions == 2
    with pytest.raises(ConfigError, match="repetitions"):
        load_params(path, {"datasets.d.repetitions": 0})


@pytest.mark.parametrize(("overrides", "message"), [
    ({"fold_cae.folds": [0, 4]}, r"fold_cae\.folds: \[0, 4\] must list every fold of experiment exp1c, \[0, 1, 2, 3\]"),
    ({"fold_cae.folds": [0, 1]}, r"fold_cae\.folds: \[0, 1\] must list every fold"),
    ({"fold_cae.dataset": "colours"}, r"fold_cae\.dataset: 'colours', but experiment exp1c is on 'shapes'"),
    ({"execute.robustness.experiments": ["exp9"]}, r"execute\.robustness\.experiments: unknown experiment 'exp9'"),
    ({"execute.robustness.shifts": [{"position_m": 0.5, "yaw_deg": 0}]}, r"position_m"),
    ({"execute.closed_loop_kinds": "some"}, r"closed_loop_kinds"),
])
def test_cross_references_and_ranges_in_the_params_are_checked(overrides, message):
    with pytest.raises(ConfigError, match=message):
        load_params(REPO / "params.yaml", overrides)


def test_invalid_yaml_names_the_file(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("simulate: [unclosed\n")
    with pytest.raises(ConfigError, match="params.yaml: not valid YAML"):
        load_params(path)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "nosuch"], "datasets.nosuch: no such dataset"),
        (["simulate", "colours", "--repetitions", "-3"], "datasets.colours.repetitions"),
        (["simulate", "mine", "--objects", "red,purpel"], "unknown colour 'purpel'"),
    ],
)
def test_cli_reports_bad_input_without_a_traceback(args, message, tmp_path):
    result = subprocess.run([sys.executable, "-m", "pipeline", *args, "--params", str(REPO / "params.yaml"),
                             "--out", str(tmp_path / "out")], capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert not (tmp_path / "out").exists()


def test_dvc_pipeline_has_every_stage_per_dataset():
    dvc = Path(sys.executable).with_name("dvc")
    result = subprocess.run([str(dvc), "stage", "list"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    stages = {line.split()[0] for line in result.stdout.splitlines() if line.strip()}
    datasets = load_params(REPO / "params.yaml").datasets
    for name in datasets:
        assert {f"simulate@{name}", f"convert@{name}"} <= stages
        assert {f"cae_train@{name}-{kind}" for kind in ("regular", "channel_separated")} <= stages
        assert {f"cae_extract@{name}-{kind}" for kind in ("regular", "channel_separated")} <= stages


@pytest.mark.parametrize(("command", "params", "message"), [
    (["convert", "colours"], "missing.yaml", "--params missing.yaml: no such file"),
    (["simulate", "mine", "--objects", "red,blue"], "missing.yaml", "no stage runs on built-in defaults"),
    (["convert", "colours"], ".", "--params .: is a folder, not a params file"),
])
def test_a_missing_params_file_is_an_error_not_silent_defaults(command, params, message, tmp_path):
    result = subprocess.run([sys.executable, "-m", "pipeline", *command, "--params", params,
                             "--out", str(tmp_path / "out")], capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 2, result.stdout + result.stderr
    assert message in result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert not (tmp_path / "out").exists()


SECTIONS = ("simulate", "convert", "cae", "model", "bert", "train", "execute")


def _differences(code, written, path: str) -> list[str]:
    if isinstance(code, dict):
        keys = set(code) | set(written if isinstance(written, dict) else {})
        return [d for k in sorted(keys) for d in _differences(code.get(k), (written or {}).get(k), f"{path}.{k}")]
    return [] if code == written else [f"{path}: code default {code!r}, params.yaml {written!r}"]


def test_every_code_default_is_the_value_in_params_yaml():
    """A params file that leaves a key out runs the study's value: no second set of defaults in the code."""
    import json

    import yaml

    from pipeline.config import Params
    from pipeline.config.base import EVERY_FIELD

    written = json.loads(json.dumps(yaml.safe_load((REPO / "params.yaml").read_text())))  # keys as JSON's: text
    defaults = Params().model_dump(mode="json", context={EVERY_FIELD: True})
    assert [d for s in SECTIONS for d in _differences(defaults[s], written.get(s), s)] == []

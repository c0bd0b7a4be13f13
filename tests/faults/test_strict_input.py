"""Strict input: what a user could mean two ways is refused with one line naming the key, option or file,
before anything is written or drawn; nothing is guessed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.faults.common import REPO, assert_one_line_error, run_pvae

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

SIMULATE = ["simulate", "small", "--objects", "red,green,blue", "--arrangement", "red+blue", "--repetitions", "1"]


def _params(tmp_path: Path, old: str, new: str) -> Path:
    text = (REPO / "params.yaml").read_text()
    assert old in text
    path = tmp_path / "params.yaml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(("old", "new", "line"), [
    ("    width: 160\n", "    width: 160\n    width: 320\n", "(line {line}, column 5): the key 'width' is given twice"),
    ("    width: 160\n", '    width: "160"\n', "simulate.camera.width: input should be a valid integer (got '160')"),
    ("    shadows: true\n", '    shadows: "no"\n', "simulate.camera.shadows: input should be a valid boolean (got 'no')"),
])
def test_params_that_could_mean_two_things_are_refused_in_one_line(tmp_path, old, new, line):
    params = _params(tmp_path, old, new)
    text = params.read_text()
    line = line.format(line=text[:text.index(new)].count("\n") + 2)  # the line of the second key, where given
    result = run_pvae(*SIMULATE, "--out", str(tmp_path / "raw"), "--params", str(params))
    assert_one_line_error(result, 2, line)
    assert result.stderr.startswith("error: ") and not (tmp_path / "raw").exists()


@pytest.mark.parametrize(("option", "value", "line"), [
    ("--speeds", "", "--speeds: the value is empty"),
    ("--speeds", " , ", "--speeds: the value is empty"),
    ("--verbs", "", "--verbs: the value is empty"),
    ("--workers", "-1", "Invalid value for '--workers'"),
])
def test_empty_or_negative_option_values_are_refused(tmp_path, option, value, line):
    result = run_pvae(*SIMULATE, option, value, "--out", str(tmp_path / "raw"))
    assert_one_line_error(result, 2, line)
    assert result.stderr.startswith("error: ") and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert not (tmp_path / "raw").exists()


def _manifest_count(raw: Path) -> None:
    manifest = json.loads((raw / "manifest.json").read_text())
    manifest["num_episodes"] -= 1
    (raw / "manifest.json").write_text(json.dumps(manifest))


def _manifest_folder(raw: Path) -> None:
    (raw / "manifest.json").unlink()
    (raw / "manifest.json").mkdir()


@pytest.mark.parametrize(("damage", "line"), [
    (_manifest_count, "manifest.json: num_episodes is 5 but 6 episodes are listed"),
    (_manifest_folder, "manifest.json: is a folder, not the manifest of `pvae simulate`"),
])
def test_a_manifest_that_contradicts_itself_is_refused(small_dataset, tmp_path, damage, line):
    raw = tmp_path / "raw"
    shutil.copytree(small_dataset, raw)
    damage(raw)
    result = run_pvae("convert", "small", "--raw", str(raw), "--out", str(tmp_path / "out"), "--params", "params.yaml")
    assert_one_line_error(result, 2, line)
    assert "manifest.json.tmp" not in result.stderr and not (tmp_path / "out").exists()

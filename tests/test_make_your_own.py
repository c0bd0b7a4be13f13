"""docs/simulation.md's "Make your own dataset", run as written in an empty folder outside the repository, and
``pvae init``, which it starts with."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

from pipeline.config import load_params
from pipeline.starter import starter_params

REPO = Path(__file__).resolve().parents[1]
PVAE = Path(sys.executable).with_name("pvae")


def _section_commands() -> str:
    text = (REPO / "docs" / "simulation.md").read_text()
    section = text.split("## Make your own dataset", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```bash\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1
    return blocks[0]


def _run(script: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PATH": f"{PVAE.parent}{os.pathsep}{os.environ['PATH']}", "PYTHONPATH": str(REPO)}
    return subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=cwd, env=env, capture_output=True, text=True)


def test_the_documented_commands_make_a_valid_randomised_dataset(tmp_path):
    done = _run(_section_commands(), tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    project = tmp_path / "tabletop"
    assert (project / "params.yaml").read_text() == (REPO / "params.yaml").read_text()
    assert "valid (24 episodes" in done.stdout + done.stderr
    info = json.loads((project / "data" / "lerobot" / "mine" / "meta" / "info.json").read_text())
    assert info["features"]["pvae.light_direction"]["shape"] == [3]  # randomised, each episode's draws kept
    manifest = json.loads((project / "data" / "raw" / "mine" / "manifest.json").read_text())
    assert manifest["dataset_config"]["groups"] == [["red", "green", "blue", "yellow"]]


def test_the_starter_is_the_studys_params_file_and_loads():
    assert starter_params() == (REPO / "params.yaml").read_text()
    assert load_params(REPO / "pipeline" / "defaults" / "params.yaml") == load_params(REPO / "params.yaml")


def test_init_never_writes_over_a_file(tmp_path):
    (tmp_path / "params.yaml").write_text("mine: true\n")
    done = _run("pvae init .", tmp_path)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "params.yaml: already exists" in done.stderr
    assert (tmp_path / "params.yaml").read_text() == "mine: true\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["params.yaml"]  # no temporary file left


def test_without_a_params_file_a_stage_says_to_run_init(tmp_path):
    done = _run("pvae simulate colours", tmp_path)
    assert done.returncode == 2 and "pvae init" in done.stderr and "Traceback" not in done.stderr

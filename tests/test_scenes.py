"""The scaling experiment (scenes/dvc.yaml): a real DVC pipeline over six datasets that differ in the row's
length and the randomisation alone, and the report's section on what it measured."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from pipeline import paths
from pipeline.config import load_params
from pipeline.report import scenes

REPO = Path(__file__).resolve().parents[1]
DVC = Path(sys.executable).with_name("dvc")
STAGES = ("simulate", "convert", "cae_train", "cae_extract", "train", "evaluate", "understand", "execute")
PVAE = Path(sys.executable).with_name("pvae")


def test_dvc_reads_a_stage_of_every_step_for_every_scene():
    listed = subprocess.run([str(DVC), "stage", "list", "scenes/dvc.yaml"], cwd=REPO, capture_output=True, text=True,
                            check=True).stdout
    names = {line.split()[0].split(":", 1)[1] for line in listed.splitlines() if line.strip()}
    params = load_params(REPO / "scenes" / "params.yaml")
    assert names == {f"{stage}@{name}" for stage in STAGES for name in params.datasets} | {"report"}


def test_the_scenes_differ_in_the_rows_length_and_the_randomisation_alone():
    params = load_params(REPO / "scenes" / "params.yaml")
    assert {(d.objects_per_scene, d.randomise is not None) for d in params.datasets.values()} == {
        (n, r) for n in (2, 3, 4) for r in (False, True)}
    kept = {json.dumps(d.model_dump(mode="json", exclude={"objects_per_scene", "randomise", "seed", "sides"}))
            for d in params.datasets.values()}
    assert len(kept) == 1
    assert all(params.experiments[name].dataset == name for name in params.datasets)
    assert {tuple(e.methods) for e in params.experiments.values()} == {("prae-cs", "pvae-cs")}


def _copy_params(root: Path) -> None:
    (root / "scenes").mkdir()
    shutil.copy(REPO / "scenes" / "params.yaml", root / "scenes" / "params.yaml")


def test_the_section_says_how_to_run_the_pipeline_where_it_has_not_run(tmp_path):
    _copy_params(tmp_path)
    rows = scenes.scene_rows(tmp_path / "scenes")
    assert len(rows) == 6 and "Not run in this checkout: `dvc repro scenes/dvc.yaml`" in scenes.render(rows)
    assert scenes.scene_rows(tmp_path / "elsewhere") == [] and "Not part" in scenes.render([])


def test_the_section_tables_each_row_and_method_from_the_results(tmp_path):
    _copy_params(tmp_path)
    reports = tmp_path / "scenes" / "reports"
    accuracy = {"prae-cs": 0.25, "pvae-cs": 0.875}
    for path, content in (
        (paths.results("four-randomised", reports), {m: {"action_to_language_accuracy": {"mean": a, "std": 0.125},
                                                         "language_to_language_accuracy": {"mean": a, "std": 0.0}}
                                                     for m, a in accuracy.items()}),
        (paths.execution_results("four-randomised", reports), {"recorded_success": 0.99, "pvae-cs": {
            "closed_loop": {"mean": 0.5, "std": 0.25}, "closed_loop:other_command": {"mean": 0.125, "std": 0.0}}}),
    ):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(content))
    text = scenes.render(scenes.scene_rows(tmp_path / "scenes"))
    rows = [line for line in text.splitlines() if line.startswith("| 4 | yes |")]
    assert len(rows) == 2
    assert "| 576 | PVAE + channel-separated CAE | 87.5 ± 12.5 % | 87.5 ± 0.0 % | – | 50.0 ± 25.0 % | 12.5 ± 0.0 % | 99.0 % |" \
        in rows[1]
    assert "25.0 ± 12.5 %" in rows[0] and "Not yet run: two, three, four, two-randomised, three-randomised" in text
    assert "The closed loop clears its floor (beyond both spreads) in 1 of 1 cells." in text  # 25 % above 12.5 %

    done = subprocess.run([str(PVAE), "scenes-report"], cwd=tmp_path / "scenes", capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert text in (reports / "scenes.md").read_text()  # the pipeline's own table is the report's section

"""The study's headline results are written once: `pvae summary` renders them from reports/ and the README
carries exactly that text, so no figure in it is typed by hand."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.config import load_params
from pipeline.report import summary
from pipeline.report.study import ReportError, check_settings, load_study

REPO = Path(__file__).resolve().parents[1]


def _committed_study(root: Path = REPO):
    text = (root / "params.yaml").read_text()
    study = load_study(yaml.safe_load(text), text, root=root, data=False)
    check_settings(study, load_params(root / "params.yaml"), root / "params.yaml", root=root)
    return study


def test_the_readme_carries_the_results_rendered_from_the_committed_reports():
    block = summary.render(_committed_study())
    documents = summary.documents(REPO)
    assert REPO / "README.md" in documents and REPO / "docs" / "models.md" in documents
    for document in documents:
        assert summary.written(document.read_text()) == block, f"{document}: results differ; run `pvae summary`"
    for row in ("PVAE + channel-separated CAE", "PVAE + regular CAE", "PRAE + regular CAE"):
        assert row in block


def test_splice_replaces_only_the_marked_block_and_needs_the_markers():
    text = f"before\n{summary.BEGIN}\nold figures\n{summary.END}\nafter\n"
    spliced = summary.splice(text, "new figures\n\n| a |", "README.md")
    assert spliced == f"before\n{summary.BEGIN}\nnew figures\n\n| a |\n{summary.END}\nafter\n"
    assert summary.written(spliced) == "new figures\n\n| a |"
    assert summary.written("no markers") is None
    with pytest.raises(ReportError, match="README.md: no results markers"):
        summary.splice("no markers", "x", "README.md")


def test_pvae_summary_writes_changed_results_and_check_fails_until_it_has(tmp_path, monkeypatch):
    root = tmp_path / "repo"
    shutil.copytree(REPO / "reports", root / "reports", ignore=shutil.ignore_patterns("*.png", "*.html", "latents"))
    for name in ("studies", "corpus"):
        shutil.copytree(REPO / name, root / name, ignore=shutil.ignore_patterns("models", "data", "*.png", "PVAE-BERT"))
    shutil.copytree(REPO / "profiles", root / "profiles")
    shutil.copy(REPO / "params.yaml", root / "params.yaml")
    (root / "docs").mkdir()
    shutil.copy(REPO / "README.md", root / "README.md")
    monkeypatch.chdir(root)
    runner = CliRunner()
    assert runner.invoke(app, ["summary", "--check"]).exit_code == 0
    path = root / "reports" / "metrics" / "exp1a.json"  # one fold's test accuracy changes
    metrics = json.loads(path.read_text())
    metrics["methods"]["pvae-cs"]["folds"]["fold-0"]["test"]["action_to_language"]["accuracy"] -= 0.25
    path.write_text(json.dumps(metrics))
    stale = runner.invoke(app, ["summary", "--check"])
    assert stale.exit_code == 1 and "README.md: the results differ from reports/" in stale.output
    assert runner.invoke(app, ["summary"]).exit_code == 0
    assert summary.written((root / "README.md").read_text()) == summary.render(_committed_study(root))
    assert runner.invoke(app, ["summary", "--check"]).exit_code == 0

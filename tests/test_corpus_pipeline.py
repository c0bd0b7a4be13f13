"""The authors'-corpus study (corpus/dvc.yaml) on a corpus in their exact layout, in a temporary copy of the
repository: it runs with `dvc repro corpus/dvc.yaml` once the corpus folder is there, writes only under
corpus/, and the report's table puts the paper's numbers beside it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from pipeline.report import tables
from pipeline.report.study import Study, corpus_metrics
from tests.formats.test_corpus import make_corpus
from tests.test_pipeline import _copy_repository, _run


@pytest.mark.slow
def test_the_corpus_pipeline_runs_apart_from_the_main_one(tmp_path):
    repo = tmp_path / "repo"
    _copy_repository(repo)
    assert _run(["pvae", "profile", "tiny", "--write", "params.yaml"], repo).returncode == 0
    params = yaml.safe_load((repo / "params.yaml").read_text())
    clone = repo / "corpus" / params["corpus"]["root"]
    for name, dataset in params["corpus"]["datasets"].items():  # every pattern of the paper's table, one recording
        make_corpus(clone / dataset["folder"], tmp_path / "patterns" / name, recordings=("201207",), n_patterns=144,
                    named_by=dataset["named_by"])

    result = _run(["dvc", "repro", "corpus/dvc.yaml"], repo)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]

    lock = yaml.safe_load((repo / "corpus" / "dvc.lock").read_text())
    assert {s.split("@")[0] for s in lock["stages"]} == {"import", "train", "evaluate"}
    assert not (repo / "data").exists() and not (repo / "models").exists()  # nothing of the main study ran
    for name in params["corpus"]["experiments"]:
        results = json.loads((repo / "corpus" / "reports" / "results" / f"{name}.json").read_text())
        assert set(results) == set(params["corpus"]["experiments"][name]["methods"])
    assert "up to date" in _run(["dvc", "status", "corpus/dvc.yaml"], repo).stdout

    table = tables.corpus_table(Study({}, {}, {}, {}, [], "", "", corpus=corpus_metrics(params, repo)))
    rows = [line for line in table.splitlines()[2:]]
    assert len(rows) == sum(len(e["methods"]) for e in params["corpus"]["experiments"].values())
    exp2_pvae = next(r for r in rows if "paper split" in r and "| PVAE, the authors' features" in r)
    assert "| 100.00 % |" in exp2_pvae  # the paper's Table 4 number for PVAE on that data


def test_the_main_pipeline_has_no_edge_to_the_corpus_or_the_studies():
    """`dvc repro` of the main dvc.yaml must never need the corpus or run a study: no main stage reads their
    outputs."""
    repo = Path(__file__).resolve().parents[1]
    dag = _run(["dvc", "dag", "--md", "report"], repo)  # the report and every stage upstream of it
    assert dag.returncode == 0, dag.stderr
    assert "train@exp1b" in dag.stdout and "corpus/dvc.yaml" not in dag.stdout and "studies/dvc.yaml" not in dag.stdout

"""The free-form benchmark's report tables and the README's sentence, read back from ``pvae understand``'s records."""

from __future__ import annotations

from pipeline.learn.freeform import NEGATIVE_REASONS, POSITIVE_KINDS
from pipeline.report import summary, understanding
from pipeline.report.study import Study


def _fold(right: float, wrong: float, refused: float, measure: str = "doubt") -> dict:
    return {"rule": {"measure": measure, "threshold": 0.1, "validation_balanced_accuracy": 0.9},
            "positives": {k: {"right": right, "refused": wrong, "commands": 36} for k in POSITIVE_KINDS},
            "negatives": {k: {"refused": refused, "commands": 72} for k in NEGATIVE_REASONS},
            "curve": [{"threshold": 0.0, "positives_right": 0.0, "negatives_refused": 1.0},
                      {"threshold": 1.0, "positives_right": right, "negatives_refused": 0.0}]}


def _study() -> Study:
    record = {"experiment": "exp2", "methods": {
        "pvae-bert-cs": {"folds": {"fold-0": _fold(0.5, 0.1, 0.8), "fold-1": _fold(0.7, 0.3, 1.0)}},
        "pvae-cs": {"folds": {"fold-0": _fold(0.1, 0.9, 1.0, "distance")}}}}
    paper = {"experiment": "exp2", "study": "paper",
             "methods": {"pvae-bert-cs": {"folds": {"fold-0": _fold(0.2, 0.0, 0.5)}}}}
    gone = {**paper, "study": "seed-9"}  # trained with other settings: left out
    return Study({}, {}, {}, {}, [], "", "abc", experiments={"exp2": {"methods": ["pvae-cs", "pvae-bert-cs"]}},
                 understanding={"exp2": {**record, "study": None}, "exp2 (paper)": paper, "exp2 (seed-9)": gone},
                 left_out={"seed-9": "trained with other settings"})


def test_the_overview_gives_each_methods_means_over_folds_in_the_params_order():
    lines = understanding.overview_table(_study()).splitlines()
    assert lines[2].split(" | ")[1:] == ["PVAE + channel-separated CAE", "distance (0.900)", "10.0 %", "90.0 %",
                                         "100.0 % |"]
    assert lines[3].split(" | ")[2:] == ["doubt (0.900)", "60.0 %", "20.0 %", "90.0 % |"]
    assert lines[4].split(" | ")[:3] == ["| exp2 (paper)", "PVAE-BERT + channel-separated CAE", "doubt (0.900)"]
    assert len(lines) == 5  # the study left out is not a row


def test_the_kinds_table_has_a_row_per_kind_and_reason():
    lines = understanding.kinds_table(_study()).splitlines()
    assert len(lines) == 2 + len(POSITIVE_KINDS) + len(NEGATIVE_REASONS)
    assert lines[0] == "|  | PVAE + channel-separated CAE | PVAE-BERT + channel-separated CAE | " \
                       "PVAE-BERT + channel-separated CAE (paper) |"
    assert lines[2].startswith("| right: new verb | 10.0 % | 60.0 % | 20.0 %")
    assert any(line.startswith("| right: colour and shape |") for line in lines)
    assert lines[-1].startswith("| refused: nonsense | 100.0 % | 90.0 %")


def test_the_readme_sentence_and_the_curve_come_from_the_same_records():
    study = _study()
    sentence = summary.render(study)
    assert "PVAE-BERT + channel-separated CAE right 60.0 %, wrongly refused 20.0 %, negatives refused 90.0 %" in sentence
    assert "PVAE-BERT + channel-separated CAE (paper) right 20.0 %" in sentence and "(seed-9) right" not in sentence
    curves = understanding.curves(study)["exp2"]
    assert curves["pvae-bert-cs"]["chosen"] == (0.8, 0.5) and len(curves["pvae-cs"]["curve"]) == 2

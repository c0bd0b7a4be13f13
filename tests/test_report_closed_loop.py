"""The closed loop's report tables: success by description kind, and the curve in shifted scenes, read back from
the labels ``pvae execute`` writes."""

from __future__ import annotations

import pytest

from pipeline.learn.execute import closed_loop_label, parse_closed_loop_label
from pipeline.report import closed_loop
from pipeline.report.study import Study


def _cell(mean: float, std: float, true: int, false: int) -> dict:
    return {"success_mean": mean, "success_std": std, "true": true, "false": false}


def _study(summaries: dict[str, dict]) -> Study:
    execution = {"exp1a": {"experiment": "exp1a", "recorded": {"success": 1.0, "true": 4, "false": 0},
                           "methods": {m: {"folds": {}, "summary": s} for m, s in summaries.items()}}}
    return Study({}, execution, {}, {}, [], "simulate: {scene: {position_std: 0.004}}", "abc",
                 experiments={"exp1a": {"methods": list(summaries)}})


@pytest.mark.parametrize("kind, shift", [("standard", (0.0, 0.0)), ("polite_request", (0.0, 0.0)),
                                         ("standard", (0.04, 40.0)), ("changed_word_order", (0.015, 0.0))])
def test_a_closed_loop_label_reads_back_as_its_kind_and_shift(kind, shift):
    assert parse_closed_loop_label(closed_loop_label(kind, shift)) == (kind, shift)


def test_the_other_protocols_labels_are_not_closed_loop_ones():
    assert [parse_closed_loop_label(x) for x in ("standard", "first_frame", "recorded", "closed_loopy")] == [None] * 4


def test_the_kinds_table_has_a_column_per_kind_driven_and_a_dash_where_a_method_reads_none():
    study = _study({
        "pvae-cs": {"closed_loop": _cell(0.5, 0.1, 6, 6), "closed_loop:changed_word_order": _cell(0.25, 0.0, 3, 9),
                    "closed_loop+0.02m20deg": _cell(0.1, 0.0, 1, 11), "standard": _cell(1.0, 0.0, 12, 0)},
        "pvae-bert-cs": {"closed_loop": _cell(0.75, 0.0, 9, 3), "closed_loop:polite_request": _cell(0.5, 0.0, 6, 6),
                         "closed_loop:other_command": _cell(0.1, 0.0, 1, 11)}})  # the control: not a kind
    lines = closed_loop.kinds_table(study).splitlines()
    assert lines[0].count("|") == 6  # experiment, method and the three kinds, in Table 5's order
    assert lines[2].endswith("| 50.0 ± 10.0 % (6 – 6) | 25.0 ± 0.0 % (3 – 9) | – |"), lines[2]
    assert lines[3].endswith("| 75.0 ± 0.0 % (9 – 3) | – | 50.0 ± 0.0 % (6 – 6) |"), lines[3]


def test_the_robustness_curve_starts_at_the_unshifted_scenes_and_runs_in_order_of_shift():
    study = _study({"pvae-cs": {"closed_loop+0.04m40deg": _cell(0.0, 0.0, 0, 12), "closed_loop": _cell(0.5, 0.0, 6, 6),
                                "closed_loop+0.01m10deg": _cell(0.25, 0.0, 3, 9),
                                "closed_loop:changed_word_order": _cell(0.9, 0.0, 11, 1)},
                    "prae-cs": {"closed_loop": _cell(0.5, 0.0, 6, 6)}})  # drove no shifted scene: no curve
    curves = closed_loop.curves(study)
    assert list(curves) == ["exp1a"] and list(curves["exp1a"]) == ["pvae-cs"]
    assert list(curves["exp1a"]["pvae-cs"]) == [(0.0, 0.0), (0.01, 10.0), (0.04, 40.0)]
    table = closed_loop.robustness_table(study).splitlines()
    assert "as trained (no shift) | 1 cm, 10° | 4 cm, 40° |" in table[0], table[0]
    assert table[2].endswith("| 50.0 ± 0.0 % (6 – 6) | 25.0 ± 0.0 % (3 – 9) | 0.0 ± 0.0 % (0 – 12) |"), table[2]
    assert closed_loop.robustness_table(_study({"prae-cs": {"closed_loop": _cell(0.5, 0.0, 6, 6)}})) == ""


def test_the_report_draws_the_curve_and_writes_both_sections(tmp_path):
    from pipeline.report.build import _closed_loop_sections
    from pipeline.report.figures import robustness_curves

    study = _study({"pvae-cs": {"closed_loop": _cell(0.5, 0.0, 6, 6), "closed_loop+0.02m20deg": _cell(0.2, 0.1, 2, 10)}})
    path = robustness_curves(closed_loop.curves(study), tmp_path / "robustness.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert robustness_curves({}, tmp_path / "none.png") is None
    text = "\n".join(_closed_loop_sections(study, {"robustness": "figures/robustness.png"}))
    assert "### Closed loop by kind of description" in text and "### Closed loop in shifted scenes" in text
    assert "4 mm and 4° std" in text and "![robustness](figures/robustness.png)" in text


def test_the_summary_says_how_far_success_falls_at_the_largest_shift():
    from pipeline.report.summary import _shifted

    study = _study({"pvae-cs": {"closed_loop": _cell(0.5, 0.0, 6, 6), "closed_loop+0.01m10deg": _cell(0.25, 0.0, 3, 9),
                                "closed_loop+0.04m40deg": _cell(0.125, 0.0, 1, 7)}})
    assert _shifted(study) == ("In closed loop with every object moved and turned beyond the training jitter (up to "
                               "4 cm, 40°), success as trained → at the largest shift: PVAE + channel-separated CAE "
                               "on exp1a 50.0 → 12.5 %.")
    assert _shifted(_study({"pvae-cs": {"closed_loop": _cell(0.5, 0.0, 6, 6)}})) == ""


def test_the_execution_table_sets_the_control_beside_the_closed_loop():
    from pipeline.report.tables import execution_table

    study = _study({"pvae-cs": {"closed_loop": _cell(0.5, 0.0, 6, 6), "closed_loop:other_command": _cell(0.25, 0.0, 3, 9),
                                "first_frame": _cell(0.0, 0.0, 0, 12), "standard": _cell(1.0, 0.0, 12, 0)}})
    lines = execution_table(study).splitlines()
    assert "another action's command (the floor)" in lines[0]
    assert lines[3].startswith("|  | PVAE + channel-separated CAE | 50.0 ± 0.0 % (6 – 6) | 25.0 ± 0.0 % (3 – 9) | 0.0"), lines[3]
    assert lines[0].count("|") == lines[2].count("|") == lines[3].count("|")  # the recorded row as wide

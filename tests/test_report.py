"""The report's statement of how many steps each method trained (from ``pvae train``'s loss curves) and in which
precision, and whether each validation choice was made on the data it reports."""

from __future__ import annotations

from pipeline.report.build import _measured_on, _steps_line
from pipeline.report.study import Study, training_steps


def _curve(path, rows):
    path.write_text("step,method,fold,total\n" + "".join(f"{s},{m},{f},1.0\n" for s, m, f in rows))
    return path


def test_the_steps_of_each_method_are_read_from_the_loss_curves(tmp_path):
    curve = _curve(tmp_path / "exp1a.csv", [(50, "prae-regular", 0), (500, "prae-regular", 0), (500, "prae-regular", 1),
                                            (250, "pvae-cs", 0), (750, "pvae-cs", 0)])
    assert training_steps(curve) == {"prae-regular": 500, "pvae-cs": 750}
    assert training_steps(tmp_path / "missing.csv") == {}


def test_the_steps_line_names_every_method_and_unequal_counts_across_experiments():
    steps = {"exp1a": {"prae-regular": 500, "pvae-cs": 750}, "exp1b": {"prae-regular": 500, "pvae-cs": 1000}}
    study = Study({}, {}, {}, {}, [], "", "abc", {}, steps, "bfloat16")
    line = _steps_line(study, ("exp1a", "exp1b", "exp1c"))
    assert line == ("Optimiser steps per model (the loss curves' last step): PRAE + regular CAE 500, "
                    "PVAE + channel-separated CAE 750/1,000. Training's matrix products: bfloat16 inputs, float32 "
                    "sums (`train.matmul_precision: bfloat16`).")
    assert _steps_line(Study({}, {}, {}, {}, [], "", "abc", {}, steps), ("exp1a",)).endswith(
        "products: float32 (`train.matmul_precision: float32`).")
    assert _steps_line(Study({}, {}, {}, {}, [], "", "abc"), ("exp1a",)) == ""


def test_a_selection_made_on_other_data_than_the_present_is_flagged():
    study = Study({}, {}, {}, {}, [], "", "abc", present_data={"exp1b": "aaaa", "exp2": "bbbb", "exp1c": "cccc"})
    study.selection = {"exp1b": {"measured_on": {"data": "aaaa", "cpu": "CPU X"}},
                       "exp2": {"measured_on": {"data": "ffff", "cpu": "CPU Y"}}, "exp1c": {}}
    line = _measured_on(study)
    assert "exp1b: the present data (digest `aaaa`), on CPU X" in line
    assert "exp2: **other data than the present** (digest `ffff` on CPU Y; present `bbbb`): rerun `pvae select exp2`" \
        in line
    assert "exp1c: the data it was measured on is not recorded" in line


def test_the_selection_table_says_whether_params_yaml_applies_each_choice():
    from pipeline.learn.select import method_settings
    from pipeline.report.build import present_settings
    from pipeline.report.tables import selection_table
    from tests.learn.common import make_params

    params = make_params()
    now = method_settings(params, "pvae")
    flipped = {**now, "reverse_input": not now["reverse_input"]}
    steps = params.train.iterations
    selection = {"exp": {"chosen": {"pvae": {"candidate": "ours", "steps": steps, "score": 0.5}},
                         "candidates": {"ours": {"overrides": {}, "settings": {"pvae": now}}}},
                 "shorter": {"chosen": {"pvae": {"candidate": "ours", "steps": steps // 2, "score": 0.5}},
                             "candidates": {"ours": {"overrides": {}, "settings": {"pvae": now}}}},
                 "other": {"chosen": {"pvae": {"candidate": "flip", "steps": steps, "score": 0.5}},
                           "candidates": {"flip": {"overrides": {"model.reverse_input": flipped["reverse_input"]},
                                                   "settings": {"pvae": flipped}}}}}
    study = Study({}, {}, {}, {}, [], "", "abc", selection=selection)
    study.present_settings = present_settings(params, selection)
    rows = selection_table(study).splitlines()[2:]
    assert rows[0].endswith("| yes |")
    assert rows[1].endswith(f"| **no**: steps {steps} |")
    assert rows[2].endswith(f"| **no**: reverse_input {now['reverse_input']} |")

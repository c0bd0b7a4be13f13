"""The report's statement of how many steps each method trained (from ``pvae train``'s loss curves) and in which
precision, and whether each validation choice was made on the data it reports."""

from __future__ import annotations

import json
import re

import yaml

from pipeline.report.build import _measured_on, _runs_line, _steps_line
from pipeline.report.study import Study, cae_draws, training_steps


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
                    "sums (`train.matmul_precision: bfloat16`). Numerics: portable, the same bytes on every x86-64 "
                    "machine with AVX2 and FMA whatever its CPU and core count (`numerics: portable`).")
    assert _steps_line(Study({}, {}, {}, {}, [], "", "abc", {}, steps), ("exp1a",)).endswith(
        "products: float32 (`train.matmul_precision: float32`). Numerics: portable, the same bytes on every x86-64 "
        "machine with AVX2 and FMA whatever its CPU and core count (`numerics: portable`).")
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


def test_the_report_holds_every_evaluation_to_the_settings_the_params_give_now(tmp_path):
    """A study (the params with its profile) or corpus experiment whose models trained with other settings is
    left out with the reason; the main study's is refused: no table mixes runs of two settings."""
    import pytest

    from pipeline.config import load_params, parse_params
    from pipeline.learn.runs import training_settings
    from pipeline.profiles import apply_profile
    from pipeline.report.study import ReportError, check_settings
    from tests.learn.common import write_params

    write_params(tmp_path / "params.yaml")
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "seed-1.yaml").write_text("train: {seed: 1}\n")
    (tmp_path / "profiles" / "paper.yaml").write_text("model: {alpha: 3.0}\n")
    params = load_params(tmp_path / "params.yaml")
    now = training_settings(params, "pvae")
    paper = training_settings(parse_params(apply_profile(tmp_path / "params.yaml", "paper", tmp_path / "profiles")),
                              "pvae")
    assert paper["model"]["alpha"] == 3.0
    flipped = {**now, "model": {**now["model"], "reverse_input": not now["model"]["reverse_input"]}}

    def evaluated(settings: dict | None) -> dict:
        return {"methods": {"pvae": {"folds": {}} | ({"trained_with": settings} if settings else {})}}

    study = Study({"learn": evaluated(now)}, {}, {}, {}, [], "", "abc", variants={
        "seed-1": {"learn": evaluated(flipped)}, "paper": {"learn": evaluated(paper)}}, replicates=["seed-1"],
        corpus={"original": evaluated(flipped), "kept": evaluated(now)})
    check_settings(study, params, tmp_path / "params.yaml", tmp_path)
    assert list(study.variants) == ["paper"] and study.replicates == []
    why = (f"pvae was trained with other settings than the params give now (model.reverse_input "
           f"{flipped['model']['reverse_input']!r} -> {now['model']['reverse_input']!r})")
    assert study.left_out == {"seed-1": f"learn: {why}; run `dvc repro studies/dvc.yaml`"}
    assert list(study.corpus) == ["kept"] and study.corpus_left_out == {"original": f"{why}; run `dvc repro corpus/dvc.yaml`"}
    assert _runs_line(study).endswith(f" **Left out: `seed-1`** (learn: {why}; run `dvc repro studies/dvc.yaml`).")
    for stale, problem in ((flipped, why), (None, "pvae records no training settings")):
        study.metrics["learn"] = evaluated(stale)
        with pytest.raises(ReportError, match=r"reports/metrics/learn\.json: " + re.escape(problem)):
            check_settings(study, params, tmp_path / "params.yaml", tmp_path)


def test_a_replicate_trained_on_the_main_cae_is_left_out_and_the_cae_draws_are_counted(tmp_path):
    """A replicate's profile sets its own cae.seed: its models must have been trained on that CAE's features.
    Models evaluated before the CAE seed was recorded were trained on features of CAEs of seed 0, so they are
    left out of a replicate of another CAE seed; the runs Table 3 pools name how many CAE draws they rest on."""
    from pipeline.config import load_params, parse_params
    from pipeline.learn.runs import training_settings
    from pipeline.profiles import apply_profile
    from pipeline.report.study import check_settings, variant_metrics
    from tests.learn.common import write_params

    write_params(tmp_path / "params.yaml", {"cae.seed": 0})
    (tmp_path / "profiles").mkdir()
    for n in (1, 2):
        (tmp_path / "profiles" / f"seed-{n}.yaml").write_text(f"cae: {{seed: {n}}}\ntrain: {{seed: {n}}}\n")
    params = load_params(tmp_path / "params.yaml")
    now = training_settings(params, "pvae")
    before = {k: v for k, v in now.items() if k != "cae_seed"}  # recorded before the CAE seed was
    own = training_settings(parse_params(apply_profile(tmp_path / "params.yaml", "seed-2", tmp_path / "profiles")),
                            "pvae")
    assert own["cae_seed"] == 2
    metrics = {"seed-1": before, "seed-2": own}
    for name, settings in metrics.items():
        folder = tmp_path / "studies" / name / "reports" / "metrics"
        folder.mkdir(parents=True)
        (folder / "learn.json").write_text(json.dumps({"methods": {"pvae": {"folds": {}, "trained_with": settings}}}))
    raw = {"experiments": {"learn": {}}, "replicates": ["seed-1", "seed-2"], "cae": {"seed": 0}}
    variants, replicates, cae_seeds = variant_metrics(raw, tmp_path)
    assert replicates == ["seed-1", "seed-2"] and cae_seeds == {None: 0, "seed-1": 1, "seed-2": 2}
    study = Study({"learn": {"methods": {"pvae": {"folds": {}, "trained_with": before}}}}, {}, {}, {}, [], "", "abc",
                  variants=variants, replicates=replicates, cae_seeds=cae_seeds)
    assert cae_draws(study) == 3
    check_settings(study, params, tmp_path / "params.yaml", tmp_path)  # the main study's: cae_seed 0 unrecorded
    assert study.replicates == ["seed-2"] and "cae_seed 0 -> 1" in study.left_out["seed-1"]
    assert cae_draws(study) == 2 and "2 CAE draws" in _runs_line(study)


def test_the_report_reads_each_experiments_record_and_its_named_ones(tmp_path):
    import json

    from pipeline.report.study import selection_records

    folder = tmp_path / "selection"
    folder.mkdir()
    for stem, experiment in (("exp1b", "exp1b"), ("exp1b-reading-order", "exp1b"), ("exp1b-x", "exp1b-x"),
                             ("exp2-more", "exp2")):
        (folder / f"{stem}.json").write_text(json.dumps({"experiment": experiment, "measured_on": {
            "data": "aaaa", "cpu": "CPU X"}}))
    records = selection_records({"exp1b": {}, "exp2": {}}, tmp_path)
    assert list(records) == ["exp1b", "exp1b-reading-order", "exp2-more"]  # exp1b-x is another experiment's
    study = Study({}, {}, {}, {}, [], "", "abc", selection=records, present_data={"exp1b": "aaaa", "exp2": "bbbb"})
    line = _measured_on(study)
    assert "exp1b-reading-order: the present data (digest `aaaa`), on CPU X" in line
    assert "exp2-more: **other data than the present** (digest `aaaa` on CPU X; present `bbbb`): rerun " \
           "`pvae select exp2 --record more`" in line


def test_a_question_asked_on_several_experiments_gets_one_row_per_setting_and_the_pooled_choice():
    from pipeline.learn.select import method_settings
    from pipeline.report.build import present_settings
    from pipeline.report.tables import pooled_selection_table
    from tests.learn.common import make_params

    params = make_params()
    now = method_settings(params, "pvae")
    flipped = {**now, "reverse_input": not now["reverse_input"]}
    steps = params.train.iterations

    def record(experiment: str, scores: tuple[float, float]) -> dict:
        return {"experiment": experiment, "chosen": {"pvae": {"candidate": "ours", "steps": steps, "score": 0.5}},
                "candidates": {"ours": {"settings": {"pvae": now}, "methods": {"pvae": {str(steps): {"score": scores[0]}}}},
                               "flip": {"settings": {"pvae": flipped},
                                        "methods": {"pvae": {str(steps): {"score": scores[1]}}}}}}

    selection = {"exp1b": record("exp1b", (0.1, 0.2)), "exp1b-order": record("exp1b", (0.60, 0.90)),
                 "exp1c-order": record("exp1c", (0.80, 0.30)), "exp2-alone": record("exp2", (0.5, 0.5))}
    study = Study({}, {}, {}, {}, [], "", "abc", selection=selection)
    study.present_settings = present_settings(params, selection)
    rows = pooled_selection_table(study).splitlines()[2:]
    assert len(rows) == 2  # one question ("order"), one method, two settings; "alone" is on one experiment
    ours, flip = rows
    assert ours.startswith(f"| order | pvae | reverse_input {now['reverse_input']} | {steps:,} | exp1b 60.0, exp1c 80.0 "
                           "| **70.0 %** | yes |")
    assert flip.startswith(f"| order | pvae | reverse_input {flipped['reverse_input']} |") and "| 60.0 % |" in flip
    selection["exp1c-order"]["candidates"]["ours"]["methods"]["pvae"][str(steps)]["score"] = 0.1
    rows = pooled_selection_table(study).splitlines()[2:]
    assert rows[1].endswith(f"| **60.0 %** | **no**: reverse_input {now['reverse_input']} |")


def _fold_metrics(method: str, a2l: list[float], l2l: list[float], trained_with: dict | None = None) -> dict:
    folds = {f"fold-{k}": {"test": {"action_to_language": {"accuracy": a}, "language_to_language": {"accuracy": b}}}
             for k, (a, b) in enumerate(zip(a2l, l2l, strict=True))}
    return {"methods": {method: {"folds": folds} | ({"trained_with": trained_with} if trained_with else {})}}


def _probe(object_error: float, probe: float) -> dict:
    return {"training": {"held_out": {"object_error": object_error, "probe": probe}}}


def test_the_fold_cae_ablation_sets_each_folds_own_cae_beside_the_shared_one():
    """Per fold: the shared CAE's run, the fold's own CAE's run and the difference, each fold's own CAE measures;
    the mean row pools them beside the shared CAE's measures, and the summary says it in one sentence."""
    from pipeline.report.study import FoldCAE
    from pipeline.report.summary import _fold_cae
    from pipeline.report.tables import fold_cae_table

    ablation = FoldCAE("exp1c", "shapes", "channel_separated", "pvae-cs-fold", "pvae-cs",
                       _fold_metrics("pvae-cs-fold", [0.9, 0.8], [0.5, 0.25]), {0: _probe(0.011, 0.9), 1: _probe(0.012, 0.8)})
    study = Study({"exp1c": _fold_metrics("pvae-cs", [0.95, 0.8], [0.75, 0.5])}, {},
                  {("shapes", "channel_separated"): _probe(0.0099, 0.95), ("shapes", "regular"): _probe(0.5, 0.1)},
                  {}, [], "", "abc", fold_cae=ablation)
    rows = fold_cae_table(study).splitlines()[2:]
    assert rows[0] == "| 0 | 95.00 % | 90.00 % | -5.00 | 75.00 % | 50.00 % | 0.011 | 0.900 |"
    assert rows[1] == "| 1 | 80.00 % | 80.00 % | +0.00 | 50.00 % | 25.00 % | 0.012 | 0.800 |"
    assert rows[2] == "| mean | 87.50 % | 85.00 % | -2.50 | 62.50 % | 37.50 % | 0.0099 (shared) | 0.950 (shared) |"
    sentence = _fold_cae(study)
    assert "85.00 % test action→language on exp1c against 87.50 %" in sentence and "0–1–1" in sentence
    assert fold_cae_table(Study({}, {}, {}, {}, [], "", "abc")) == ""


def test_the_fold_cae_ablation_is_read_from_its_study_and_left_out_when_trained_otherwise(tmp_path):
    from pipeline.config import load_params, parse_params
    from pipeline.learn.runs import training_settings
    from pipeline.profiles import apply_profile
    from pipeline.report.study import check_settings, fold_cae_ablation
    from tests.learn.common import raw_params, write_params

    methods = {**raw_params()["methods"], "pvae-fold": {"model": "pvae", "features": "poses", "cae": "per_fold"}}
    write_params(tmp_path / "params.yaml", {"methods": methods, "fold_cae": {"experiment": "learn", "dataset": "small",
                                                                              "folds": [0, 1]}})
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "fold-cae.yaml").write_text("experiments: {learn: {methods: [pvae-fold]}}\n")
    params = load_params(tmp_path / "params.yaml")
    raw = yaml.safe_load((tmp_path / "params.yaml").read_text())
    assert fold_cae_ablation(raw, tmp_path) == (None, None)  # not run
    profiled = parse_params(apply_profile(tmp_path / "params.yaml", "fold-cae", tmp_path / "profiles"))
    settings = training_settings(profiled, "pvae-fold")
    assert settings["cae"] == "per_fold" and "cae" not in training_settings(params, "pvae")
    folder = tmp_path / "studies" / "fold-cae" / "reports"
    (folder / "metrics").mkdir(parents=True)
    (folder / "metrics" / "learn.json").write_text(json.dumps(_fold_metrics("pvae-fold", [1, 1], [1, 1], settings)))
    probe = folder / "cae" / "small" / "poses-learn-fold-1"
    probe.mkdir(parents=True)
    (probe / "probe.json").write_text(json.dumps(_probe(0.02, 0.7)))
    ablation, why = fold_cae_ablation(raw, tmp_path)
    assert why is None and (ablation.method, ablation.against, list(ablation.probes)) == ("pvae-fold", "pvae", [1])
    study = Study({"learn": _fold_metrics("pvae", [1, 1], [1, 1], training_settings(params, "pvae"))}, {}, {}, {}, [],
                  "", "abc", fold_cae=ablation)
    check_settings(study, params, tmp_path / "params.yaml", tmp_path)
    assert study.fold_cae is ablation and not study.left_out
    shared = {**settings, "cae": "shared"}  # trained on the shared CAE's features: not the ablation
    study.fold_cae.metrics = _fold_metrics("pvae-fold", [1, 1], [1, 1], shared)
    check_settings(study, params, tmp_path / "params.yaml", tmp_path)
    assert study.fold_cae is None and "cae 'shared' -> 'per_fold'" in study.left_out["fold-cae"]

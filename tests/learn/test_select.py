"""Choices made on validation data (pipeline/learn/select.py): validation patterns are carved from training
patterns only, selection runs never read a test episode, snapshots are the runs of fewer steps, and the rule."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml

from pipeline import paths
from pipeline.config import DatasetConfig, SimulateConfig, parse_params
from pipeline.learn.runs import load_experiment_data
from pipeline.learn.select import (
    choose,
    data_digest,
    snapshot_models,
    train_candidate,
    training_key,
    validation_runs,
    validation_scores,
    with_seed,
)
from pipeline.learn.splits import SplitError, combinations, make_splits, validation_split
from pipeline.timing import cpu_kind
from tests.learn.common import FEATURES, raw_params, write_pose_features
from tests.learn.test_splits import table_episodes

REPO = Path(__file__).resolve().parents[2]
EXPERIMENT = "select"


def _patterns(episodes, rows) -> set[tuple[str, str]]:
    return {(episodes.meta[r]["arrangement"], episodes.meta[r]["action"]) for r in rows}


@pytest.mark.parametrize("split, folds", [("paper", 4), ("folds", 4), ("folds", 3)])
def test_validation_patterns_come_from_training_and_never_from_test(split, folds):
    episodes = table_episodes()
    for fold in make_splits(episodes, split, folds=folds):
        carved = validation_split(episodes, fold, parts=4)
        assert set(carved.train) | set(carved.test) == set(fold.train)  # training, and only training, is split
        assert not set(carved.train) & set(carved.test)
        assert not (set(carved.test) | set(carved.train)) & set(fold.test)
        assert not _patterns(episodes, carved.test) & _patterns(episodes, fold.test)
        assert not _patterns(episodes, carved.test) & _patterns(episodes, carved.train)  # whole patterns
        assert not combinations(episodes, carved.test) & combinations(episodes, carved.train)
        rest = [episodes.meta[r] for r in carved.train]
        for key in ("arrangement", "action"):  # known words and scenes, in unseen combinations
            assert {episodes.meta[r][key] for r in carved.test} <= {m[key] for m in rest}
        share = len(_patterns(episodes, carved.test)) / len(_patterns(episodes, fold.train))
        assert 0.15 < share < 0.35, share  # about 1/4: the Latin square over what training holds


def test_validation_is_stratified_and_differs_between_folds():
    episodes = table_episodes()
    carved = [validation_split(episodes, fold, parts=4) for fold in make_splits(episodes, "folds", folds=4)]
    for split in carved:
        arrangements = Counter(episodes.meta[r]["arrangement"] for r in split.test)
        assert len(arrangements) > 0.8 * len({m["arrangement"] for m in episodes.meta})  # most scenes validated
    assert len({frozenset(episodes.episode_index[s.test]) for s in carved}) == 4


def test_a_split_with_nothing_to_hold_out_is_refused(learn_data):
    from tests.learn.common import EXPERIMENT as ONE_ARRANGEMENT
    from tests.learn.common import make_params

    episodes = load_experiment_data(make_params(), ONE_ARRANGEMENT, learn_data)  # one arrangement: every
    fold = make_splits(episodes, "folds", folds=2)[0]  # training action occurs once
    with pytest.raises(SplitError, match="no training pattern can be held out for validation"):
        validation_split(episodes, fold, parts=2)


def test_the_rule_takes_the_best_score_then_fewer_steps_then_the_earlier_candidate():
    table = {"a": {"m": {"4": {"score": 0.5}, "8": {"score": 0.7}}, "n": {"4": {"score": 0.6}, "8": {"score": 0.6}}},
             "b": {"m": {"4": {"score": 0.7}, "8": {"score": 0.2}}, "n": {"4": {"score": 0.6}, "8": {"score": 0.9}}}}
    assert choose(table, ["a", "b"]) == {"m": {"candidate": "b", "steps": 4, "score": 0.7},
                                         "n": {"candidate": "b", "steps": 8, "score": 0.9}}
    assert choose(table, ["b", "a"])["m"] == {"candidate": "b", "steps": 4, "score": 0.7}
    tied = {"a": {"m": {"4": {"score": 0.5}}}, "b": {"m": {"4": {"score": 0.5}}}}
    assert choose(tied, ["a", "b"])["m"]["candidate"] == "a"


# A small real dataset of three arrangements (18 fast episodes): enough patterns to hold some out.
ARRANGEMENTS = ["red+blue", "green+red", "blue+green"]


def _raw(**select) -> dict:
    raw = raw_params({"train.iterations": 8, "train.schedule_steps": 8})
    raw["experiments"][EXPERIMENT] = {"dataset": "three", "methods": ["pvae", "prae"], "split": "folds", "folds": 2}
    raw["select"] = {"validation_parts": 2, "steps": [4, 8],
                     "candidates": {"ours": {}, "heavier-language": {"model.alpha": 3.0}}, **select}
    return raw


@pytest.fixture(scope="module")
def three(tmp_path_factory) -> Path:
    """A project folder: params.yaml and data/ with the dataset ``three`` and its pose features."""
    from pipeline.config import ConvertConfig
    from pipeline.formats.convert import convert_dataset
    from pipeline.sim.dataset import simulate_dataset

    root = tmp_path_factory.mktemp("three")
    config = DatasetConfig(named_by="colour", groups=[["red", "green", "blue"]], arrangements=ARRANGEMENTS,
                           speeds=["fast"], repetitions=1, seed=11)
    simulate_dataset("three", config, SimulateConfig(), root / "raw", workers=2)
    convert_dataset(root / "raw", paths.dataset("three", root / "data"), ConvertConfig(), workers=1)
    write_pose_features(paths.dataset("three", root / "data"), paths.features("three", FEATURES, root / "data"))
    (root / "params.yaml").write_text(yaml.safe_dump(_raw(), sort_keys=False))
    return root


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("fold-*")) if p.is_file()}


def test_a_snapshot_is_the_run_of_that_many_steps(three, tmp_path):
    params = parse_params(_raw())
    episodes = load_experiment_data(params, EXPERIMENT, three / "data")
    runs = validation_runs(params, EXPERIMENT, episodes)
    train_candidate(runs, episodes, params, snapshot_models(tmp_path / "long", "ours", [4, 8], 0))
    short = parse_params(_raw(steps=[4]))
    train_candidate(validation_runs(short, EXPERIMENT, episodes), episodes, short,
                    snapshot_models(tmp_path / "short", "ours", [4], 0))
    snapshot = _files(tmp_path / "long" / "ours" / "seed-0" / "steps-4")
    alone = _files(tmp_path / "short" / "ours" / "seed-0" / "steps-4")
    assert snapshot and snapshot == alone
    assert _files(tmp_path / "long" / "ours" / "seed-0" / "steps-8") != snapshot


def test_every_annealed_budget_is_a_run_of_its_own_that_ends_annealed(three, tmp_path):
    """``select.schedule: annealed``: the model of each step count is the run whose schedule ends there, not a
    point of the longest run's schedule; the longest is the same run either way."""
    episodes = load_experiment_data(parse_params(_raw()), EXPERIMENT, three / "data")
    annealed = parse_params(_raw(schedule="annealed"))
    train_candidate(validation_runs(annealed, EXPERIMENT, episodes), episodes, annealed,
                    snapshot_models(tmp_path / "annealed", "ours", [4, 8], 0))
    own = _raw(steps=[4])
    own["train"]["schedule_steps"] = 4
    own = parse_params(own)
    train_candidate(validation_runs(own, EXPERIMENT, episodes), episodes, own,
                    snapshot_models(tmp_path / "own", "ours", [4], 0))
    snapshots = parse_params(_raw())
    train_candidate(validation_runs(snapshots, EXPERIMENT, episodes), episodes, snapshots,
                    snapshot_models(tmp_path / "snapshots", "ours", [4, 8], 0))
    four = _files(tmp_path / "annealed" / "ours" / "seed-0" / "steps-4")
    assert four and four == _files(tmp_path / "own" / "ours" / "seed-0" / "steps-4")
    assert four != _files(tmp_path / "snapshots" / "ours" / "seed-0" / "steps-4")
    assert _files(tmp_path / "annealed" / "ours" / "seed-0" / "steps-8") == \
        _files(tmp_path / "snapshots" / "ours" / "seed-0" / "steps-8")
    scores = validation_scores(validation_runs(annealed, EXPERIMENT, episodes), episodes,
                               snapshot_models(tmp_path / "annealed", "ours", [4, 8], 0), 0)
    assert all(set(per_steps) == {"4", "8"} for per_steps in scores.values())


def test_selection_reads_no_test_episode(three, tmp_path):
    """Fold 0's test episodes replaced by NaN features and joints: the selection runs of fold 0 end with the
    same weights and the same validation scores, so nothing of them was read."""
    params = parse_params(_raw())
    episodes = load_experiment_data(params, EXPERIMENT, three / "data")
    test = make_splits(episodes, "folds", folds=2)[0].test
    poisoned = load_experiment_data(params, EXPERIMENT, three / "data")
    poisoned.joints[test] = np.nan
    for values in poisoned.vision.values():
        values[test] = np.nan
    scores = {}
    for name, data in (("clean", episodes), ("poisoned", poisoned)):
        runs = validation_runs(params, EXPERIMENT, data, folds=[0])
        assert not set(test) & {int(i) for r in runs for i in (*r.split.train, *r.split.test)}
        models = snapshot_models(tmp_path / name, "ours", params.select.steps, 0)
        train_candidate(runs, data, params, models)
        scores[name] = validation_scores(runs, data, models, 0)
    assert scores["clean"] == scores["poisoned"]
    assert _files(tmp_path / "clean") == _files(tmp_path / "poisoned")
    assert all(np.isfinite(e["score"]) for method in scores["clean"].values() for e in method.values())


def test_the_test_kinds_of_description_play_no_part_in_the_scores(three, tmp_path, monkeypatch):
    """The Table 5 kinds of description are what the test reads: replaced by noise, the validation scores stay
    as they were, so no choice rests on them. The score reads every alternative of the validation episodes."""
    from pipeline.learn import evaluate, variants

    params = parse_params(_raw())
    episodes = load_experiment_data(params, EXPERIMENT, three / "data")
    runs = validation_runs(params, EXPERIMENT, episodes, folds=[0])
    models = snapshot_models(tmp_path, "ours", params.select.steps, 0)
    train_candidate(runs, episodes, params, models)
    clean = validation_scores(runs, episodes, models, 0)
    noise = {kind: "zq xv {object} wk" for kind in variants.KINDS}
    monkeypatch.setattr(variants, "KINDS", noise)
    monkeypatch.setattr(evaluate, "KINDS", noise)
    assert validation_scores(runs, episodes, models, 0) == clean
    for per_steps in clean.values():
        for entry in per_steps.values():
            fold = entry["folds"][0]
            assert entry["score"] == pytest.approx((fold["action_to_language"]
                                                    + fold["language_to_language_alternatives"]) / 2)


def test_pvae_select_writes_what_it_read_and_what_it_chose(three):
    result = subprocess.run([sys.executable, "-m", "pipeline", "select", EXPERIMENT], cwd=three, capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    report = json.loads(paths.selection(EXPERIMENT, three / "reports").read_text())
    assert set(report["chosen"]) == {"pvae", "prae"} and report["steps"] == [4, 8]
    for method, pick in report["chosen"].items():
        assert pick["candidate"] in ("ours", "heavier-language") and pick["steps"] in (4, 8)
        scores = report["candidates"][pick["candidate"]]["methods"][method][str(pick["steps"])]
        assert pick["score"] == scores["score"] and len(scores["folds"]) == 2
        best = max(e["score"] for c in report["candidates"].values() for e in c["methods"][method].values())
        assert pick["score"] == best
    assert all(v["validation_episodes"] > 0 for v in report["validation"].values())
    episodes = load_experiment_data(parse_params(_raw()), EXPERIMENT, three / "data")
    assert report["measured_on"]["data"] == data_digest(episodes) and report["measured_on"]["cpu"]
    assert report["measured_on"]["cpu_kind"] == cpu_kind()
    again = subprocess.run([sys.executable, "-m", "pipeline", "select", EXPERIMENT, "--candidate", "nope"], cwd=three,
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "--candidate 'nope': not in select.candidates (ours, heavier-language)" in \
        " ".join(again.stderr.split())
    named = subprocess.run([sys.executable, "-m", "pipeline", "select", EXPERIMENT, "--candidate", "ours",
                            "--record", "ours-only"], cwd=three, capture_output=True, text=True, timeout=600)
    assert named.returncode == 0, named.stderr
    beside = json.loads(paths.selection(EXPERIMENT, three / "reports", "ours-only").read_text())
    assert list(beside["candidates"]) == ["ours"]  # a record of its own; the experiment's own record is kept
    assert json.loads(paths.selection(EXPERIMENT, three / "reports").read_text()) == report
    bad = subprocess.run([sys.executable, "-m", "pipeline", "select", EXPERIMENT, "--record", "../x"], cwd=three,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--record '../x': use lower-case letters, digits and '-'" in " ".join(bad.stderr.split())


@pytest.mark.parametrize("setting, value", [("alpha", 3.0), ("reverse_input", True)])
def test_a_model_setting_gives_one_training_key_wherever_it_is_set(setting, value):
    """A method's own alpha / reading order trains as the shared one set to the same value, so a candidate
    that sets the shared one is scored with the models stored for the method's own."""
    raw = _raw()
    shared, own = copy.deepcopy(raw), copy.deepcopy(raw)
    shared["model"][setting] = value
    own["methods"]["prae"][setting] = value
    assert training_key(parse_params(shared), EXPERIMENT, "prae") == training_key(parse_params(own), EXPERIMENT, "prae")
    assert training_key(parse_params(own), EXPERIMENT, "prae") != training_key(parse_params(raw), EXPERIMENT, "prae")
    assert training_key(parse_params(own), EXPERIMENT, "pvae") == training_key(parse_params(raw), EXPERIMENT, "pvae")


def test_selection_refuses_a_schedule_that_depends_on_where_a_run_stops(three):
    from pipeline.config import ConfigError

    params = parse_params({**_raw(), "train": {**_raw()["train"], "schedule_steps": 0}})
    episodes = load_experiment_data(params, EXPERIMENT, three / "data")
    with pytest.raises(ConfigError, match=r"train.schedule_steps \(0\) must cover the largest step count \(8\)"):
        validation_runs(params, EXPERIMENT, episodes)


def test_a_candidate_that_leaves_a_method_unchanged_does_not_train_it_and_an_edited_one_trains_again(three, tmp_path):
    import shutil

    root = tmp_path / "project"
    shutil.copytree(three, root, ignore=shutil.ignore_patterns("models", "reports"))
    raw = _raw(candidates={"ours": {}, "bert-only": {"bert.freeze_layers": 0}, "heavier-language": {"model.alpha": 3.0}})
    (root / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))

    def select() -> dict:
        done = subprocess.run([sys.executable, "-m", "pipeline", "select", EXPERIMENT], cwd=root, capture_output=True,
                              text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        return json.loads(paths.selection(EXPERIMENT, root / "reports").read_text())

    report = select()
    stored = paths.selection_models(EXPERIMENT, root / "models")
    bert_only = report["candidates"]["bert-only"]
    assert bert_only["same_as"] == {"pvae": "ours", "prae": "ours"}  # neither uses BERT
    assert bert_only["methods"] == report["candidates"]["ours"]["methods"]
    assert not _files(stored / "bert-only")
    assert report["candidates"]["heavier-language"]["same_as"] == {}
    before = _files(stored)
    raw["select"]["candidates"]["heavier-language"] = {"model.alpha": 2.0}
    (root / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    select()
    after = _files(stored)
    assert {k: v for k, v in after.items() if k.startswith("ours/")} == \
        {k: v for k, v in before.items() if k.startswith("ours/")}  # kept
    edited = [k for k in after if k.startswith("heavier-language/") and k.endswith(".safetensors")]
    assert edited and all(after[k] != before[k] for k in edited)  # trained again at the new alpha


def test_models_trained_on_other_data_are_trained_again(three, tmp_path):
    """The same settings on rebuilt features (here: every feature nudged) are not the same runs: the stored
    models are replaced, and the data digest tells the two data sets apart."""
    params = parse_params(_raw(steps=[4]))
    episodes = load_experiment_data(params, EXPERIMENT, three / "data")
    runs = validation_runs(params, EXPERIMENT, episodes, folds=[0])
    models = snapshot_models(tmp_path, "ours", params.select.steps, 0)
    train_candidate(runs, episodes, params, models)
    first = _files(tmp_path)
    train_candidate(runs, episodes, params, models)
    assert _files(tmp_path) == first  # the same data: kept
    rebuilt = load_experiment_data(params, EXPERIMENT, three / "data")
    for values in rebuilt.vision.values():
        values += np.float32(1e-3)
    assert data_digest(rebuilt) != data_digest(episodes)
    train_candidate(runs, rebuilt, params, models)
    weights = [k for k in first if k.endswith(".safetensors")]
    assert weights and all(_files(tmp_path)[k] != first[k] for k in weights)


def test_models_stored_under_another_candidate_name_are_copied_not_trained(three, tmp_path, monkeypatch):
    """A candidate renamed (or redefined to what another one trained) finds its runs in the other candidate's
    folder of the same seed by their training keys: copied byte for byte, not trained again."""
    import pipeline.learn.train

    params = parse_params(_raw(steps=[2, 4]))
    episodes = load_experiment_data(params, EXPERIMENT, three / "data")
    runs = validation_runs(params, EXPERIMENT, episodes, folds=[0])
    train_candidate(runs, episodes, params, snapshot_models(tmp_path, "before", params.select.steps, 0))
    stored = _files(tmp_path / "before")

    def no_training(*args, **kwargs):
        raise AssertionError("trained again")

    monkeypatch.setattr(pipeline.learn.train, "train_group", no_training)
    train_candidate(runs, episodes, params, snapshot_models(tmp_path, "renamed", params.select.steps, 0))
    assert _files(tmp_path / "renamed") == stored  # every step count's weights and sidecars
    seeded = with_seed(params, 1)  # another seed: other runs, which no folder holds
    with pytest.raises(AssertionError, match="trained again"):
        train_candidate(validation_runs(seeded, EXPERIMENT, episodes, folds=[0]), episodes, seeded,
                        snapshot_models(tmp_path, "renamed", params.select.steps, 1))


def test_every_seed_is_scored_and_the_score_is_their_mean(three, tmp_path):
    """With ``select.seeds`` each validation run trains once per seed, apart; the record keeps every fold of
    every seed, the score is their mean, and a seed's entries are those it gets when selected alone."""
    import shutil

    root = tmp_path / "project"
    shutil.copytree(three, root, ignore=shutil.ignore_patterns("models", "reports"))
    (root / "params.yaml").write_text(yaml.safe_dump(_raw(seeds=[0, 1]), sort_keys=False))

    def select(*args: str) -> dict:
        done = subprocess.run([sys.executable, "-m", "pipeline", "select", EXPERIMENT, "--candidate", "ours", *args],
                              cwd=root, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        return json.loads(paths.selection(EXPERIMENT, root / "reports").read_text())

    both = select()
    assert both["seeds"] == [0, 1]
    for per_steps in both["candidates"]["ours"]["methods"].values():
        for entry in per_steps.values():
            assert sorted((f["seed"], f["fold"]) for f in entry["folds"]) == [(0, 0), (0, 1), (1, 0), (1, 1)]
            assert entry["score"] == pytest.approx(np.mean([(f["action_to_language"] + f["language_to_language_alternatives"])
                                                            / 2 for f in entry["folds"]]))
    stored = paths.selection_models(EXPERIMENT, root / "models") / "ours"
    seed0, seed1 = _files(stored / "seed-0"), _files(stored / "seed-1")
    assert seed0.keys() == seed1.keys() and all(seed0[k] != seed1[k] for k in seed0 if k.endswith(".safetensors"))
    alone = select("--seed", "0")
    assert alone["seeds"] == [0]
    for method, per_steps in alone["candidates"]["ours"]["methods"].items():
        for steps, entry in per_steps.items():
            assert entry["folds"] == [f for f in both["candidates"]["ours"]["methods"][method][steps]["folds"]
                                      if f["seed"] == 0]
    assert _files(stored / "seed-0") == seed0  # kept, not trained again


def test_select_refuses_a_repeated_seed():
    from pipeline.config import ConfigError

    with pytest.raises(ConfigError, match="select.seeds: .*must be distinct seeds"):
        parse_params(_raw(seeds=[0, 0]))


def _record(candidates: dict[str, dict[str, tuple[dict, dict[int, float]]]]) -> dict:
    """A selection record: {candidate: {method: (settings, {steps: score})}}."""
    return {"candidates": {name: {"settings": {m: s for m, (s, _) in methods.items()},
                                  "methods": {m: {str(k): {"score": v} for k, v in scores.items()}
                                              for m, (_, scores) in methods.items()}}
                           for name, methods in candidates.items()}}


def test_a_question_on_several_experiments_is_answered_by_the_settings_mean_not_by_candidate_names():
    from pipeline.learn.select import choose_over_experiments

    back, fwd, other = {"reverse_input": True}, {"reverse_input": False}, {"reverse_input": None}
    records = {  # "ours" reads backwards on exp1b's record and forwards on exp1c's, as params.yaml then did
        "exp1b": _record({"ours": {"pvae": (back, {500: 0.90, 1000: 0.94}), "only-here": (back, {1000: 0.5})},
                          "forward-input": {"pvae": (fwd, {500: 0.95, 1000: 0.98})}}),
        "exp1c": _record({"ours": {"pvae": (fwd, {500: 0.70, 1000: 0.80})},
                          "backward-input": {"pvae": (back, {500: 0.97, 1000: 0.97}), "x": (other, {1000: 1.0})}})}
    answer = choose_over_experiments(records)
    assert set(answer) == {"pvae"}  # the others were selected on one experiment only
    chosen = answer["pvae"]["options"][answer["pvae"]["chosen"]]
    assert chosen["settings"] == back and chosen["steps"] == 1000  # (0.94 + 0.97) / 2 against (0.98 + 0.80) / 2
    assert chosen["score"] == pytest.approx(0.955) and chosen["per_experiment"] == {"exp1b": 0.94, "exp1c": 0.97}
    records["exp1c"]["candidates"]["backward-input"]["methods"]["pvae"]["1000"]["score"] = 0.50
    answer = choose_over_experiments(records)
    chosen = answer["pvae"]["options"][answer["pvae"]["chosen"]]
    assert chosen["settings"] == back and chosen["steps"] == 500  # 0.935 at 500 beats both at 1,000 (0.72, 0.89)


@pytest.mark.slow
def test_select_on_ray_writes_the_record_and_models_of_selecting_here(three, tmp_path):
    """Each (candidate, seed) one Ray task on a local instance: the same record and the same model bytes."""
    import shutil

    records = {}
    for engine in ("local", "ray"):
        root = tmp_path / engine
        shutil.copytree(three, root, ignore=shutil.ignore_patterns("models", "reports"))
        (root / "params.yaml").write_text(yaml.safe_dump(_raw(seeds=[0, 1]), sort_keys=False))
        done = subprocess.run([sys.executable, "-m", "pipeline", "select", EXPERIMENT, "--engine", engine,
                               "--workers", "2"], cwd=root, capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, done.stderr
        records[engine] = paths.selection(EXPERIMENT, root / "reports").read_text()
    assert records["ray"] == records["local"]
    assert _files(tmp_path / "ray" / "models") == _files(tmp_path / "local" / "models")

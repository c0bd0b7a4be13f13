"""Train / test splits over the paper's full pattern table, and on the small real dataset."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline import language
from pipeline.formats.corpus import load_patterns
from pipeline.learn.data import EpisodeSet, encode
from pipeline.learn.runs import load_experiment_data
from pipeline.learn.splits import SplitError, combinations, fold_splits, make_splits, paper_split, select_objects
from tests.learn.common import EXPERIMENT, make_params

REPETITIONS = 3
PRIMARY = ["red", "green", "blue"]


def table_episodes(repetitions: int = REPETITIONS, pattern_index=None) -> EpisodeSet:
    """Every pattern of the paper's table recorded ``repetitions`` times, in the simulator's episode order
    (repetition by repetition); ``pattern_index(i)`` may relabel which table index pattern ``i`` claims."""
    patterns = load_patterns()
    vocabulary = list(language.PAPER_COLOUR_VOCABULARY)
    meta, texts, indices = [], [], []
    for repetition in range(repetitions):
        for p in patterns:
            action = p.action
            texts.append(language.alternatives(action.verb, p.target, action.speed))
            index = p.index if pattern_index is None else pattern_index(p.index)
            indices.append(index)
            meta.append({"arrangement": f"{p.left}+{p.right}", "action": action.name, "left_object": p.left,
                         "right_object": p.right, "verb": action.verb, "side": action.side, "speed": action.speed,
                         "repetition": repetition, "pattern_index": index})
    n = len(meta)
    return EpisodeSet(
        dataset="paper-table", vocabulary=vocabulary, joint_names=[f"j{k}" for k in range(5)],
        joints=np.zeros((n, 1, 5), np.float32), vision={}, lengths=np.ones(n, np.int64),
        tokens=np.array([[encode(t, vocabulary) for t in alternatives] for alternatives in texts], np.int64),
        texts=texts, episode_index=np.arange(n), pattern_index=np.array(indices), meta=meta,
    )


@pytest.fixture(scope="module")
def table() -> EpisodeSet:
    return table_episodes()


def _patterns(episodes: EpisodeSet, rows: np.ndarray) -> set[int]:
    return {int(i) for i in episodes.pattern_index[rows]}


def _pairs(episodes: EpisodeSet, rows: np.ndarray) -> set[tuple[str, str]]:
    return {(episodes.meta[r]["arrangement"], episodes.meta[r]["action"]) for r in rows}


def _all_splits(episodes: EpisodeSet):
    return [("paper", s) for s in make_splits(episodes, "paper")] + \
           [(f"fold {s.fold}", s) for s in make_splits(episodes, "folds", folds=4)]


def test_the_pattern_table_is_the_papers(table):
    patterns = load_patterns()
    assert len(patterns) == 144 and len(table) == 144 * REPETITIONS
    assert len({(p.left, p.right) for p in patterns}) == 12 and len({p.action.name for p in patterns}) == 12
    assert len({(p.left, p.right, p.action.name) for p in patterns}) == 144  # every pattern once
    assert patterns[0].action.name == "PUSH-LEFT-SLOWLY" and table.texts[0][0] == "push red slowly"


def test_paper_split_holds_out_36_of_144_patterns(table):
    (split,) = paper_split(table)
    expected = {p.index for p in load_patterns() if p.split == "test"}
    assert _patterns(table, split.test) == expected and len(expected) == 36
    assert len(_patterns(table, split.train)) == 108
    assert len(split.test) == 36 * REPETITIONS and len(split.train) == 108 * REPETITIONS


@pytest.mark.parametrize("which", ["paper", "fold 0", "fold 1", "fold 2", "fold 3"])
def test_no_test_combination_is_seen_in_training(table, which):
    split = dict(_all_splits(table))[which]
    train, test = combinations(table, split.train), combinations(table, split.test)
    assert len(test) == 8 * len(_pairs(table, split.test))  # every alternative of every test pattern
    assert not train & test
    assert not _pairs(table, split.train) & _pairs(table, split.test)  # not even another description of it
    # every episode is on exactly one side, and a pattern's recordings never straddle train and test
    assert sorted([*split.train, *split.test]) == list(range(len(table)))
    assert not _patterns(table, split.train) & _patterns(table, split.test)


def test_folds_partition_the_patterns(table):
    splits = fold_splits(table, 4)
    assert [s.fold for s in splits] == [0, 1, 2, 3]
    tested = Counter(i for s in splits for i in _patterns(table, s.test))
    assert set(tested) == set(range(144)) and set(tested.values()) == {1}  # every pattern tested exactly once
    assert all(len(_patterns(table, s.test)) == 36 for s in splits)
    assert sorted(r for s in splits for r in s.test) == list(range(len(table)))


def test_every_fold_tests_every_arrangement_and_every_action(table):
    arrangements = {m["arrangement"] for m in table.meta}
    actions = {m["action"] for m in table.meta}
    for split in fold_splits(table, 4):
        pairs = _pairs(table, split.test)
        per_arrangement = Counter(a for a, _ in pairs)
        per_action = Counter(b for _, b in pairs)
        assert set(per_arrangement) == arrangements and set(per_arrangement.values()) == {3}, split.fold
        assert set(per_action) == actions and set(per_action.values()) == {3}, split.fold


def test_fold_seed_changes_the_assignment_reproducibly(table):
    def tests(seed):
        return [_patterns(table, s.test) for s in fold_splits(table, 4, seed)]
    assert tests(0) == tests(0) and tests(0) != tests(1)


def test_select_objects_keeps_the_primary_colour_patterns(table):
    primary = select_objects(table, PRIMARY)
    assert len(set(primary.pattern_index.tolist())) == 72 and len(primary) == 72 * REPETITIONS
    assert all({m["left_object"], m["right_object"]} <= set(PRIMARY) for m in primary.meta)
    assert select_objects(table, None) is table
    with pytest.raises(SplitError, match=r"objects \['orange'\] do not occur"):
        select_objects(table, ["red", "orange"])
    # the paper split of the primary colours' half of the table: its own test patterns, still no leak
    (split,) = paper_split(primary)
    assert not combinations(primary, split.train) & combinations(primary, split.test)
    for split in fold_splits(primary, 4):
        assert {m["arrangement"] for m in primary.subset(split.test).meta} == \
               {m["arrangement"] for m in primary.meta}


def test_a_dataset_whose_patterns_are_not_the_papers_cannot_use_the_paper_split():
    shifted = table_episodes(1, pattern_index=lambda i: (i + 1) % 144)  # pattern 0 claims index 1, ...
    with pytest.raises(SplitError, match=r"pattern 1 \(PUSH-LEFT-SLOWLY\) is not pattern 1 of the paper's table; "
                                         r"use split: folds"):
        make_splits(shifted, "paper")
    assert len(make_splits(shifted, "folds", folds=4)) == 4  # folds do not need the paper's table


def test_fold_splits_of_the_small_real_dataset(learn_data):
    episodes = load_experiment_data(make_params(), EXPERIMENT, learn_data)
    assert len(episodes) == 6 and {m["arrangement"] for m in episodes.meta} == {"red+blue"}
    splits = make_splits(episodes, "folds", folds=2)
    assert [len(s.train) for s in splits] == [3, 3] and [len(s.test) for s in splits] == [3, 3]
    assert sorted([*splits[0].test, *splits[1].test]) == list(range(6))
    assert not combinations(episodes, splits[0].train) & combinations(episodes, splits[0].test)
    with pytest.raises(SplitError, match="7 folds need at least as many actions"):
        make_splits(episodes, "folds", folds=7)
    # its pattern 0 is PUSH-LEFT-FAST, the paper's pattern 0 PUSH-LEFT-SLOWLY
    with pytest.raises(SplitError, match=r"pattern 0 \(PUSH-LEFT-FAST\) is not pattern 0"):
        make_splits(episodes, "paper")


def test_a_per_fold_method_reads_each_folds_own_features_and_a_fold_cae_excludes_its_test_patterns(learn_data,
                                                                                                     tmp_path):
    """``cae: per_fold``: each run reads the features of its fold's CAE (``<kind>-<experiment>-fold-<k>``), and
    the episodes such a CAE must never see are exactly its fold's test episodes."""
    from pipeline import paths
    from pipeline.config import ConfigError
    from pipeline.learn.data import Normaliser
    from pipeline.learn.runs import plan_runs, test_episodes
    from tests.learn.common import FEATURES, raw_params

    params = make_params({"methods": {**raw_params()["methods"], "pvae-fold": {
        "model": "pvae", "features": FEATURES, "cae": "per_fold"}}, f"experiments.{EXPERIMENT}.methods": ["pvae-fold"]})
    data = tmp_path / "data"
    (data / "lerobot").mkdir(parents=True)
    (data / "lerobot" / "small").symlink_to((learn_data / "lerobot" / "small").resolve(), target_is_directory=True)
    shared = pq.read_table(paths.features("small", FEATURES, learn_data))
    for fold in (0, 1):  # each fold's "CAE": the shared features, scaled apart
        scaled = shared.set_column(shared.schema.get_field_index("features"), "features", pa.array(
            [[v * (fold + 2) for v in row] for row in shared["features"].to_pylist()], shared["features"].type))
        target = paths.features("small", paths.fold_kind(FEATURES, EXPERIMENT, fold), data)
        target.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(scaled.replace_schema_metadata(shared.schema.metadata), target)
    episodes = load_experiment_data(params, EXPERIMENT, data)
    assert set(episodes.vision) == {f"{FEATURES}-{EXPERIMENT}-fold-0", f"{FEATURES}-{EXPERIMENT}-fold-1"}
    runs = plan_runs(params, EXPERIMENT, episodes)
    assert [r.features for r in runs] == [f"{FEATURES}-{EXPERIMENT}-fold-{k}" for k in (0, 1)]
    plain = load_experiment_data(make_params(), EXPERIMENT, learn_data)  # the shared features, by the same episodes
    for run in runs:
        fitted = Normaliser.fit(plain.subset(run.split.train), FEATURES).vision_mean
        assert np.allclose(run.normaliser.vision_mean, fitted * (run.fold + 2), rtol=1e-5, atol=1e-5)
        assert test_episodes(params, EXPERIMENT, run.fold, data) == set(episodes.episode_index[run.split.test].tolist())
    with pytest.raises(ConfigError, match=rf"--fold {EXPERIMENT}:2: experiment {EXPERIMENT} has folds 0..1"):
        test_episodes(params, EXPERIMENT, 2, data)

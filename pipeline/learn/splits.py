"""Train / test splits over patterns (arrangement x action), never over single recordings.

Every recording of a pattern lands on the same side, so no test combination of action,
description and arrangement is ever seen in training.

- ``paper``: the study's own held-out patterns (``corpus_index/actions.txt``, 36 of 144 for the
  6-colour corpus), looked up by pattern index; the dataset's pattern table must match the
  paper's action by action.
- ``folds``: k-fold cross-validation, stratified like a Latin square: with arrangements and actions
  shuffled by ``fold_seed``, pattern (a, b) goes to fold (a + b) mod k, so each fold tests every
  arrangement with about 1/k of the actions and every action in about 1/k of the arrangements.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.formats.corpus import load_patterns
from pipeline.learn.data import EpisodeSet


class SplitError(ValueError):
    """A split that cannot be made, or one that would leak test patterns into training."""


@dataclass(frozen=True)
class Split:
    """Positions (into an EpisodeSet) of the training and test episodes of one fold."""

    fold: int
    train: np.ndarray
    test: np.ndarray


def select_objects(episodes: EpisodeSet, objects: list[str] | None) -> EpisodeSet:
    """Only the episodes whose two objects are both in ``objects`` (None: all)."""
    if not objects:
        return episodes
    present = {m["left_object"] for m in episodes.meta} | {m["right_object"] for m in episodes.meta}
    missing = sorted(set(objects) - present)
    if missing:
        raise SplitError(f"objects {missing} do not occur in dataset '{episodes.dataset}' (it has {sorted(present)})")
    keep = [i for i, m in enumerate(episodes.meta) if {m["left_object"], m["right_object"]} <= set(objects)]
    return episodes.subset(np.array(keep))


def paper_split(episodes: EpisodeSet) -> list[Split]:
    """The study's split, by pattern index."""
    table = load_patterns()
    for i, m in zip(episodes.pattern_index, episodes.meta, strict=True):
        if i >= len(table) or table[i].action.name != m["action"]:
            raise SplitError(f"dataset '{episodes.dataset}': pattern {i} ({m['action']}) is not pattern {i} of the "
                             "paper's table; use split: folds for this dataset")
    test = np.array([table[i].split == "test" for i in episodes.pattern_index])
    return [_checked(Split(0, np.flatnonzero(~test), np.flatnonzero(test)), episodes)]


def fold_splits(episodes: EpisodeSet, folds: int, seed: int = 0) -> list[Split]:
    """``folds`` splits over patterns, stratified by arrangement and action."""
    arrangements = sorted({m["arrangement"] for m in episodes.meta})
    actions = sorted({m["action"] for m in episodes.meta})
    if folds > len(actions):
        raise SplitError(f"{folds} folds need at least as many actions (the dataset has {len(actions)})")
    rng = np.random.default_rng(seed)
    shift_a = dict(zip(arrangements, rng.permutation(len(arrangements)), strict=True))
    shift_b = dict(zip(actions, rng.permutation(len(actions)), strict=True))
    fold_of = np.array([(shift_a[m["arrangement"]] + shift_b[m["action"]]) % folds for m in episodes.meta])
    return [_checked(Split(k, np.flatnonzero(fold_of != k), np.flatnonzero(fold_of == k)), episodes)
            for k in range(folds)]


def make_splits(episodes: EpisodeSet, split: str, folds: int = 4, seed: int = 0) -> list[Split]:
    """The splits of an experiment: ``paper`` (one) or ``folds``."""
    if split == "paper":
        return paper_split(episodes)
    return fold_splits(episodes, folds, seed)


def combinations(episodes: EpisodeSet, rows: np.ndarray) -> set[tuple[str, str, str]]:
    """(action, description alternative, arrangement) of every episode at ``rows``."""
    return {(episodes.meta[r]["action"], text, episodes.meta[r]["arrangement"])
            for r in rows for text in episodes.texts[r]}


def _checked(split: Split, episodes: EpisodeSet) -> Split:
    if not len(split.train) or not len(split.test):
        raise SplitError(f"fold {split.fold} of dataset '{episodes.dataset}' has an empty train or test side")
    leaked = combinations(episodes, split.test) & combinations(episodes, split.train)
    if leaked:
        raise SplitError(f"fold {split.fold}: test combinations also in training, e.g. {sorted(leaked)[0]}")
    return split

"""Train / test splits over patterns (arrangement x action), never over single recordings.

Every recording of a pattern lands on the same side, so no test combination of action,
description and arrangement is ever seen in training.

- ``paper``: the study's own held-out patterns (``corpus_index/actions.txt``, 36 of 144 for the
  6-colour corpus), looked up by pattern index; the dataset's pattern table must match the
  paper's action by action.
- ``folds``: k-fold cross-validation, stratified like a Latin square: with arrangements and actions
  shuffled by ``fold_seed``, pattern (a, b) goes to fold (a + b) mod k, so each fold tests every
  arrangement with about 1/k of the actions and every action in about 1/k of the arrangements.

Choices (steps, loss weights, ...) are made on *validation* patterns (:func:`validation_split`),
carved from a split's training patterns the way the folds are carved from the dataset: the test
patterns of a split are never read to choose anything.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from pipeline.errors import PipelineError
from pipeline.formats.corpus import load_patterns
from pipeline.learn.data import EpisodeSet


class SplitError(PipelineError):
    """A split that cannot be made, or one that would leak test patterns into training."""


@dataclass(frozen=True)
class Split:
    """Positions (into an EpisodeSet) of the training and test episodes of one fold."""

    fold: int
    train: np.ndarray
    test: np.ndarray


def select_objects(episodes: EpisodeSet, objects: list[str] | None) -> EpisodeSet:
    """Only the episodes whose objects are all in ``objects`` (None: all)."""
    if not objects:
        return episodes
    present = {word for m in episodes.meta for word in m["arrangement"].split("+")}
    missing = sorted(set(objects) - present)
    if missing:
        raise SplitError(f"objects {missing} do not occur in dataset '{episodes.dataset}' (it has {sorted(present)})")
    keep = [i for i, m in enumerate(episodes.meta) if set(m["arrangement"].split("+")) <= set(objects)]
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


def validation_split(episodes: EpisodeSet, split: Split, parts: int = 4, seed: int = 0) -> Split:
    """A split of ``split``'s *training* episodes into training and validation: about 1/``parts`` of its
    training patterns, stratified as the folds are, less any pattern whose arrangement or action would
    then occur nowhere else in training (validation asks what the test asks: known words and scenes,
    in unseen combinations).

    Positions are into ``episodes``, like ``split``'s; ``test`` of the result holds the validation
    episodes, and no episode of ``split.test`` is on either side."""
    training = episodes.subset(split.train)
    inner = fold_splits(training, parts, seed + 1 + split.fold)[0]  # its own shuffle per fold
    held = {}  # pattern (arrangement, action) -> its rows, in the order the carve met them
    for row in inner.test:
        held.setdefault(_pattern(training, row), []).append(row)
    rest = Counter(key for row in inner.train for key in _pattern(training, row))
    validation = []
    for (arrangement, action), rows in held.items():
        if rest[arrangement] and rest[action]:
            validation.extend(rows)
        else:  # kept in training: its arrangement or action has no other pattern there yet
            rest.update([arrangement, action] * len(rows))
    if not validation:
        raise SplitError(f"fold {split.fold}: no training pattern can be held out for validation without leaving "
                         "an arrangement or an action unseen; record more arrangements")
    chosen = np.isin(np.arange(len(training)), validation)
    return Split(split.fold, split.train[~chosen], split.train[chosen])


def _pattern(episodes: EpisodeSet, row: int) -> tuple[str, str]:
    return episodes.meta[row]["arrangement"], episodes.meta[row]["action"]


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

"""How well do a CAE's features tell which objects stand on the table?

From the features of each episode's first frame, a nearest-centroid classifier (on standardised
features) predicts the left and the right object; accuracy is measured by k-fold
cross-validation over episodes, stratified by label. This is where channel separation should
show its advantage: the objects cover a small part of the image and differ (for the colours
dataset) only in colour.

A probe reads the first frame on its own scale; the models read every frame on one scale. So the
probe also says how strongly the objects show in the model's input: with each feature standardised
over every frame (as the training normaliser does), the share of the variance that the first frames'
spread across episodes amounts to (the arm starts every episode in one pose, so that spread is the
scene), and how much of that spread the arrangement (which object stands where) explains.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.files import atomic_text
from pipeline.formats.features import FeatureTable
from pipeline.formats.lerobot import read_episodes
from pipeline.vision.cae import CaeError


def object_probe(features: FeatureTable, dataset_root: str | Path, folds: int = 5, seed: int = 0) -> dict:
    """Cross-validated accuracy of recovering the left and right object from first-frame features."""
    episodes = read_episodes(dataset_root)
    first = features.frame_index == 0
    x = features.features[first][np.argsort(features.episode_index[first])]
    result = {"kind": features.kind, "dataset": features.dataset, "episodes": int(len(x)), "folds": folds,
              "classifier": "nearest centroid, standardised features"}
    for side in ("left", "right"):
        labels = np.array([e[f"{side}_object"] for e in episodes])
        smallest = min(np.unique(labels, return_counts=True)[1])
        if smallest < 2:
            raise CaeError(f"the object probe needs at least 2 episodes of every {side} object; "
                             f"{features.dataset} has {smallest} of one")
        result["folds"] = folds = min(folds, int(smallest))  # every fold keeps every object in training
        result[f"{side}_accuracy"] = round(_cross_validate(x, labels, folds, seed), 4)
        result[f"{side}_chance"] = round(1 / len(set(labels)), 4)
    result["mean_accuracy"] = round((result["left_accuracy"] + result["right_accuracy"]) / 2, 4)
    arrangements = np.array([e["arrangement"] for e in episodes])
    return result | object_signal(features, arrangements)


def object_signal(features: FeatureTable, arrangements: np.ndarray) -> dict:
    """``first_frame_variance``: the first frames' variance across episodes as a share of every frame's,
    each feature standardised over every frame; ``arrangement_share``: the share of the first frames'
    variance that their arrangement (``arrangements[episode_index]``) explains."""
    x = features.features.astype(np.float64)
    x = (x - x.mean(0)) / np.maximum(x.std(0), 1e-12)  # the model's input scale: unit variance per feature
    first = features.frame_index == 0
    x0, groups = x[first], arrangements[features.episode_index[first]]
    spread = x0 - x0.mean(0)
    between = sum(int((groups == g).sum()) * float((spread[groups == g].mean(0) ** 2).sum())
                  for g in np.unique(groups))
    total = float((spread ** 2).sum())
    return {"first_frame_variance": float(f"{total / x0.size:.4g}"),
            "arrangement_share": round(between / total, 4) if total else 0.0}


def write_probe(result: dict, path: str | Path) -> None:
    """Write the probe result as a JSON metrics file."""
    atomic_text(path, json.dumps(result, indent=2) + "\n")


def _cross_validate(x: np.ndarray, labels: np.ndarray, folds: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    fold_of = np.empty(len(labels), int)
    for label in np.unique(labels):  # stratified: each label spread over all folds
        rows = rng.permutation(np.flatnonzero(labels == label))
        fold_of[rows] = np.arange(len(rows)) % folds
    correct = 0
    for k in range(folds):
        train, test = fold_of != k, fold_of == k
        correct += int((nearest_centroid(x[train], labels[train], x[test]) == labels[test]).sum())
    return correct / len(labels)


def nearest_centroid(x_train: np.ndarray, labels: np.ndarray, x_test: np.ndarray) -> np.ndarray:
    """The label of the nearest class mean for each row of ``x_test``, every feature standardised on ``x_train``."""
    mean, std = x_train.mean(0), x_train.std(0) + 1e-8
    z_train, z_test = (x_train - mean) / std, (x_test - mean) / std
    classes = np.unique(labels)
    centroids = np.stack([z_train[labels == c].mean(0) for c in classes])
    return classes[((z_test[:, None, :] - centroids[None]) ** 2).sum(-1).argmin(1)]

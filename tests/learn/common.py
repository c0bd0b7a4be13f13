"""Params and feature files shared by the learning tests (imported by conftest and the test modules)."""

from __future__ import annotations

import copy
import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch
import yaml

from pipeline.config import Params, parse_params
from pipeline.formats.features import FeatureTable, write_features
from pipeline.formats.lerobot import data_files

DATASET = "small"  # the name the conftest's small dataset is converted under
FEATURES = "poses"  # the feature kind written by :func:`write_pose_features`
EXPERIMENT = "learn"

# A small model that learns the 3 training episodes of a fold in 100 steps (see test_train.py).
RAW: dict = {
    "model": {"hidden": 32, "latent": 16, "reverse_input": False, "encoder_state": "last_output", "alpha": 1.0},
    "bert": {"freeze_layers": 0, "fillers": False},
    "train": {"iterations": 100, "batch_size": 3, "lr": 0.03, "lr_schedule": "constant", "warmup": 5,
              "schedule_steps": 0, "seed": 0, "log_every": 10, "checkpoint_every": 50, "threads": 1, "device": "cpu"},
    "methods": {
        "pvae": {"model": "pvae", "features": FEATURES},
        "prae": {"model": "prae", "features": FEATURES},
        "pvae-bert": {"model": "pvae-bert", "features": FEATURES, "lr": 0.0001},
        "pvae-cs": {"model": "pvae", "features": "channel_separated"},  # no such feature file is written
    },
    # the pose features come from no CAE, so no closed loop (tests/learn/test_closed_loop.py drives them directly)
    "execute": {"closed_loop_per_action": 0},
    "experiments": {
        # 6 patterns (one arrangement x 6 fast actions): 2 folds of 3 training and 3 test patterns.
        EXPERIMENT: {"dataset": DATASET, "methods": ["pvae", "prae"], "split": "folds", "folds": 2},
        "bert": {"dataset": DATASET, "methods": ["pvae-bert"], "split": "folds", "folds": 2},
        "nofeatures": {"dataset": DATASET, "methods": ["pvae-cs"], "split": "folds", "folds": 2},
    },
}


def raw_params(overrides: dict[str, object] | None = None) -> dict:
    """A copy of :data:`RAW` with dotted-key ``overrides`` (``train.iterations``: 12)."""
    raw = copy.deepcopy(RAW)
    for key, value in (overrides or {}).items():
        node = raw
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return raw


def make_params(overrides: dict[str, object] | None = None) -> Params:
    return parse_params(raw_params(overrides), source="test params")


def write_params(path: Path, overrides: dict[str, object] | None = None) -> Path:
    path.write_text(yaml.safe_dump(raw_params(overrides), sort_keys=False))
    return path


def write_pose_features(dataset_root: Path, out: Path) -> FeatureTable:
    """A feature file aligned with the dataset: every frame's recorded object poses (both objects'
    position and orientation, ``observation.environment_state``) stand in for CAE features — real
    per-frame scene data that, like the camera, shows which object moved and where."""
    columns = [pq.read_table(f, columns=["episode_index", "frame_index", "observation.environment_state"])
               for f in data_files(dataset_root)]
    state = [c["observation.environment_state"].combine_chunks() for c in columns]
    features = np.concatenate([s.flatten().to_numpy().reshape(len(s), -1) for s in state]).astype(np.float32)
    table = FeatureTable(
        episode_index=np.concatenate([c["episode_index"].to_numpy() for c in columns]),
        frame_index=np.concatenate([c["frame_index"].to_numpy() for c in columns]),
        features=features, dataset=json.loads((dataset_root / "meta" / "pvae.json").read_text())["dataset"], kind=FEATURES,
    )
    write_features(out, table)
    return table


@contextmanager
def one_thread() -> Iterator[None]:
    """Tiny models on 2 shared CI cores: one torch thread is faster than two, and never oversubscribes
    (two threads on a busy core made training 10-50x slower in a measurement)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)

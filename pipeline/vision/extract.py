"""Extract per-frame CAE features of a whole dataset into a feature file aligned with its frames."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from pipeline import kernels
from pipeline.formats.features import FeatureTable, write_features
from pipeline.formats.lerobot import read_pvae_info
from pipeline.threads import set_threads
from pipeline.vision.frames import iter_frames
from pipeline.vision.train import load_cae


def extract_features(dataset_root: str | Path, weights: str | Path, out: str | Path, batch: int = 256,
                     threads: int = 0, progress: Callable[[int], None] | None = None) -> FeatureTable:
    """Encode every frame of ``dataset_root`` with the CAE at ``weights``; writes and returns the table."""
    set_threads(threads)
    kernels.install_products()  # portable numerics: the products in an order fixed by their shapes
    model = load_cae(weights)
    episodes, frames, features = [], [], []
    with torch.no_grad():
        for episode_index, frame_index, images in iter_frames(dataset_root, batch):
            features.append(model.encode(images.float() / 255).numpy())
            episodes.append(episode_index)
            frames.append(frame_index)
            progress and progress(len(frame_index))
    table = FeatureTable(np.concatenate(episodes), np.concatenate(frames), np.concatenate(features).astype(np.float32),
                         dataset=read_pvae_info(dataset_root)["dataset"], kind=model.config.kind)
    write_features(out, table)
    return table

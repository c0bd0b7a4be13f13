"""Frames of a converted dataset as uint8 tensors, for CAE training and feature extraction."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from pipeline.errors import PipelineError
from pipeline.formats.lerobot import IMAGE_KEY, data_files
from pipeline.formats.png import decode_png


class FramesError(PipelineError):
    """A dataset without camera frames, or not a dataset."""


def _files(root: Path) -> list[Path]:
    files = data_files(root)
    if not files:
        raise FramesError(f"{root}: no data files; run `pvae convert` first")
    if IMAGE_KEY not in pq.read_schema(files[0]).names:
        raise FramesError(f"{root}: has no camera frames ({IMAGE_KEY}); an imported corpus brings its own features")
    return files


def iter_frames(root: str | Path, batch: int = 256) -> Iterator[tuple[np.ndarray, np.ndarray, torch.Tensor]]:
    """All frames in dataset order: (episode_index, frame_index, images uint8 (B, 3, 120, 160))."""
    for path in _files(Path(root)):
        with pq.ParquetFile(path) as parquet:
            for table in parquet.iter_batches(batch_size=batch, columns=["episode_index", "frame_index", IMAGE_KEY]):
                images = np.stack([decode_png(cell["bytes"]) for cell in table.column(IMAGE_KEY).to_pylist()])
                yield (table.column("episode_index").to_numpy(), table.column("frame_index").to_numpy(),
                       torch.from_numpy(images).permute(0, 3, 1, 2))


def sample_frames(root: str | Path, per_episode: int, episodes: set[int] | None = None) -> torch.Tensor:
    """``per_episode`` evenly spaced frames of every episode (0: all frames), uint8 (N, 3, 120, 160); with
    ``episodes``, of those episodes only."""
    return sampled_frames(root, per_episode, episodes)[0]


def sampled_frames(root: str | Path, per_episode: int, episodes: set[int] | None = None
                   ) -> tuple[torch.Tensor, np.ndarray, np.ndarray]:
    """:func:`sample_frames` and where each frame comes from: (images, episode_index, frame_index)."""
    picked, where = [], []
    for path in _files(Path(root)):
        table = pq.read_table(path, columns=["episode_index", "frame_index"])
        episode, frame = table["episode_index"].to_numpy(), table["frame_index"].to_numpy()
        keep = np.ones(len(frame), bool) if per_episode == 0 else _evenly_spaced(episode, frame, per_episode)
        if episodes is not None:
            keep &= np.isin(episode, sorted(episodes))
        rows = np.flatnonzero(keep)
        if not len(rows):
            continue
        images = pq.read_table(path, columns=[IMAGE_KEY])[IMAGE_KEY].take(rows).to_pylist()
        picked.append(np.stack([decode_png(cell["bytes"]) for cell in images]))
        where.append((episode[rows], frame[rows]))
    if not picked:
        raise FramesError(f"{root}: none of the episodes asked for")
    images = torch.from_numpy(np.concatenate(picked)).permute(0, 3, 1, 2).contiguous()
    return images, np.concatenate([e for e, _ in where]), np.concatenate([f for _, f in where])


def _evenly_spaced(episode: np.ndarray, frame: np.ndarray, count: int) -> np.ndarray:
    keep = np.zeros(len(frame), bool)
    for e in np.unique(episode):
        rows = np.flatnonzero(episode == e)
        length = frame[rows].max() + 1
        wanted = set(np.linspace(0, length - 1, min(count, length)).round().astype(int).tolist())
        keep[rows] = np.isin(frame[rows], list(wanted))
    return keep

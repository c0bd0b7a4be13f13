"""Per-frame feature files: ``data/features/<dataset>/<kind>.parquet`` aligned one-to-one with a dataset.

Columns ``episode_index``, ``frame_index`` and ``features`` (a fixed-length float32 list), one row
per frame of the dataset, in the dataset's frame order. The file's schema metadata names the
dataset and its frame count, so a feature file is never used with a dataset it does not match.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import PipelineError
from pipeline.files import atomic_path
from pipeline.formats.lerobot import data_files, read_pvae_info

METADATA_KEY = b"pvae_features"


class FeatureFileError(PipelineError):
    """A feature file that is missing, unreadable or does not match its dataset."""


@dataclass
class FeatureTable:
    """Features of every frame of a dataset."""

    episode_index: np.ndarray  # (N,) int64
    frame_index: np.ndarray  # (N,) int64
    features: np.ndarray  # (N, D) float32
    dataset: str
    kind: str


def write_features(path: str | Path, table: FeatureTable) -> None:
    """Write ``table`` atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"dataset": table.dataset, "kind": table.kind, "frames": int(len(table.frame_index)),
            "dim": int(table.features.shape[1])}
    arrow = pa.table({
        "episode_index": pa.array(table.episode_index, pa.int64()),
        "frame_index": pa.array(table.frame_index, pa.int64()),
        "features": pa.FixedSizeListArray.from_arrays(
            pa.array(np.ascontiguousarray(table.features, np.float32).reshape(-1)), table.features.shape[1]),
    }).replace_schema_metadata({METADATA_KEY: json.dumps(meta).encode()})
    with atomic_path(path) as tmp:
        pq.write_table(arrow, tmp, compression="zstd")


def read_features(path: str | Path, dataset_root: str | Path | None = None) -> FeatureTable:
    """Read a feature file; with ``dataset_root``, check it is aligned with that dataset's frames."""
    path = Path(path)
    try:
        arrow = pq.read_table(path)
        meta = json.loads(arrow.schema.metadata[METADATA_KEY])
    except FileNotFoundError:
        raise FeatureFileError(f"{path}: feature file not found") from None
    except (OSError, pa.ArrowException, KeyError, TypeError, json.JSONDecodeError) as err:
        raise FeatureFileError(f"{path}: not a readable feature file ({err})") from None
    dim = arrow["features"].type.list_size
    table = FeatureTable(
        episode_index=arrow["episode_index"].to_numpy(), frame_index=arrow["frame_index"].to_numpy(),
        features=arrow["features"].combine_chunks().flatten().to_numpy().reshape(-1, dim),
        dataset=meta["dataset"], kind=meta["kind"],
    )
    if dataset_root is not None:
        check_alignment(path, table, dataset_root)
    return table


def check_alignment(path: Path, table: FeatureTable, dataset_root: str | Path) -> None:
    """Raise :class:`FeatureFileError` naming the first row where ``table`` and the dataset disagree."""
    dataset = read_pvae_info(dataset_root)["dataset"]
    if table.dataset != dataset:
        raise FeatureFileError(f"{path}: features of dataset {table.dataset!r}, not of {dataset!r}")
    columns = [pq.read_table(f, columns=["episode_index", "frame_index"]) for f in data_files(dataset_root)]
    episode_index = np.concatenate([c["episode_index"].to_numpy() for c in columns])
    frame_index = np.concatenate([c["frame_index"].to_numpy() for c in columns])
    if len(episode_index) != len(table.episode_index):
        raise FeatureFileError(f"{path}: {len(table.episode_index)} rows, but {dataset_root} has {len(episode_index)} frames")
    bad = np.flatnonzero((episode_index != table.episode_index) | (frame_index != table.frame_index))
    if bad.size:
        i = int(bad[0])
        raise FeatureFileError(
            f"{path}: row {i} is episode {table.episode_index[i]} frame {table.frame_index[i]}, "
            f"but frame {i} of {dataset_root} is episode {episode_index[i]} frame {frame_index[i]}"
        )

"""Shards of one conversion, and their merge into the dataset one conversion would have written.

A shard ``K/N`` is the K-th of N contiguous slices of a raw dataset's episodes, converted on its own
(anywhere: a Ray task, a SLURM array job) into a complete LeRobot v3.0 dataset whose episodes,
frames and tasks are numbered from 0, as LeRobot's own shards are; ``meta/pvae.json`` records which
slice it is (``shard``). :func:`merge_shards` then streams the shards' frames, in order, through the
same writer as a one-pass conversion, renumbering episodes, frames and tasks and recomputing only
the statistics of those three columns: the merged folder is byte for byte the dataset
``pvae convert`` writes in one pass, whatever the number of shards. (LeRobot's
``aggregate_datasets`` merges the same shards too; the conformance check compares the two.)
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.config import RUNTIME_FIELDS, ConvertConfig
from pipeline.errors import PipelineError
from pipeline.files import atomic_folder
from pipeline.formats.checksums import WRITTEN_KEYS
from pipeline.formats.lerobot import (
    PVAE_INFO_PATH,
    DatasetReadError,
    DatasetSpec,
    data_files,
    episode_files,
    read_pvae_info,
)
from pipeline.formats.stats import STAT_KEYS, Stats, vector_stats
from pipeline.formats.writer import DatasetOutput, WriteSummary, closed_on_failure

SHARD_KEY = "shard"  # the key of meta/pvae.json that makes a dataset a shard
RENUMBERED = ("episode_index", "index", "task_index")  # the columns a merge rewrites


class ShardError(PipelineError):
    """Shards that do not make one dataset (one missing, of other settings, not a shard); one line."""


@dataclass(frozen=True)
class Shard:
    """The ``index``-th of ``count`` contiguous slices of a dataset's episodes."""

    index: int
    count: int

    @classmethod
    def parse(cls, text: str) -> Shard:
        """``"K/N"`` (K from 0) as a shard; a clear error otherwise."""
        match = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", text)
        if not match or not int(match[1]) < int(match[2]):
            raise ShardError(f"shard {text!r}: expected K/N with 0 <= K < N, e.g. 0/8")
        return cls(int(match[1]), int(match[2]))

    @property
    def name(self) -> str:
        """The shard's folder name, ``shard-KKKKK-of-NNNNN``."""
        return f"shard-{self.index:05d}-of-{self.count:05d}"

    def episodes(self, total: int) -> range:
        """This shard's slice of ``total`` episodes (the slices differ in size by one at most)."""
        if self.count > total:
            raise ShardError(f"shard {self}: {total} episodes make at most {total} shards")
        return range(total * self.index // self.count, total * (self.index + 1) // self.count)

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"


def shards_folder(out: str | Path) -> Path:
    """Where the shards of the dataset ``out`` are written before their merge: ``<out>.shards``."""
    out = Path(out)
    return out.with_name(out.name + ".shards")


def shard_record(shard: Shard, first_episode: int, episodes: int, config: ConvertConfig) -> dict[str, Any]:
    """What ``meta/pvae.json`` says of a shard: its place, and the settings its files were written with."""
    return {"index": shard.index, "count": shard.count, "first_episode": first_episode, "episodes": episodes,
            "convert": config.model_dump(mode="json", exclude=set(RUNTIME_FIELDS))}


@dataclass
class _ShardFolder:
    root: Path
    info: dict[str, Any]
    pvae: dict[str, Any]  # without the shard record and the shard's own checksums (WRITTEN_KEYS)
    record: dict[str, Any]


def read_shard(root: str | Path) -> _ShardFolder:
    """A shard's metadata; :class:`ShardError` naming the folder if it is not a finished shard."""
    root = Path(root)
    try:
        info = json.loads((root / "meta" / "info.json").read_text())
        pvae = read_pvae_info(root)
    except (OSError, json.JSONDecodeError) as err:
        raise ShardError(f"{root}: not a finished shard ({err.strerror if isinstance(err, OSError) else err})") from None
    except DatasetReadError as err:
        raise ShardError(f"{root}: not a finished shard ({err.path.name}: {err.reason})") from None
    if SHARD_KEY not in pvae:
        raise ShardError(f"{root}: a dataset, not a shard ({PVAE_INFO_PATH} has no {SHARD_KEY!r})")
    record = pvae.pop(SHARD_KEY)
    for key in WRITTEN_KEYS:  # of the shard's own files: the merged dataset's are its own
        pvae.pop(key, None)
    return _ShardFolder(root, info, pvae, record)


def check_shards(shards: list[_ShardFolder]) -> list[_ShardFolder]:
    """The shards in order, checked to be every slice of one conversion, with the same settings."""
    if not shards:
        raise ShardError("no shards to merge")
    shards = sorted(shards, key=lambda s: s.record["index"])
    count = shards[0].record["count"]
    indices = [s.record["index"] for s in shards]
    twice = sorted({i for i in indices if indices.count(i) > 1})
    if twice:
        raise ShardError(f"shard {twice[0]}/{count} is given twice ({', '.join(str(s.root) for s in shards if s.record['index'] == twice[0])})")
    missing = sorted(set(range(count)) - set(indices))
    if missing:
        raise ShardError(f"shard {missing[0]}/{count} is missing ({len(missing)} of {count} missing)")
    first = shards[0]
    expected_start = 0
    for shard in shards:
        same = {"meta/pvae.json": (shard.pvae, first.pvae), "its settings": (_settings(shard), _settings(first)),
                "features": (shard.info["features"], first.info["features"]), "fps": (shard.info["fps"], first.info["fps"])}
        for what, (mine, theirs) in same.items():
            if mine != theirs:
                raise ShardError(f"{shard.root}: {what} differ from those of {first.root}: not a shard of the same conversion")
        if shard.record["first_episode"] != expected_start or shard.info["total_episodes"] != shard.record["episodes"]:
            raise ShardError(f"{shard.root}: holds episodes from {shard.record['first_episode']} "
                             f"({shard.info['total_episodes']} of them), expected from {expected_start}")
        expected_start += shard.record["episodes"]
    return shards


def _settings(shard: _ShardFolder) -> tuple:
    return shard.record["count"], shard.record["convert"]


def merge_shards(folders: list[str | Path], out_dir: str | Path,
                 progress: Callable[[int], None] | None = None) -> WriteSummary:
    """Merge the shard folders (all N of one conversion, in any order) into the dataset ``out_dir``."""
    shards = check_shards([read_shard(folder) for folder in folders])
    first = shards[0]
    config = ConvertConfig(**first.record["convert"])
    image = first.info["features"].get("observation.images.head")
    spec = DatasetSpec(name=first.pvae["dataset"], named_by=first.pvae["named_by"], objects=first.pvae["objects"],
                       vocabulary=first.pvae["vocabulary"], fps=first.info["fps"],
                       image_shape=tuple(image["shape"]) if image else None,
                       extra={k: v for k, v in first.pvae.items()
                              if k not in ("dataset", "named_by", "objects", "vocabulary", "data_files", *WRITTEN_KEYS)})
    output: DatasetOutput | None = None
    with atomic_folder(Path(out_dir)) as tmp, closed_on_failure(lambda: output):
        output = DatasetOutput(tmp, first.info["features"], config)
        for shard in shards:
            _append_shard(output, shard, progress)
        output.finish(spec)
    return WriteSummary(output.count, output.frames, output.files, Path(out_dir), 0)


def _append_shard(output: DatasetOutput, shard: _ShardFolder, progress: Callable[[int], None] | None) -> None:
    """Every episode of one shard, renumbered after those already written."""
    episodes = _episode_rows(shard.root)
    tasks = _tasks(shard.root)
    first_episode = shard.record["first_episode"]
    for path in data_files(shard.root):
        for table in _row_groups(path):  # the converter writes one row group per episode
            local = np.unique(table["episode_index"].to_numpy())
            if len(local) != 1:
                raise ShardError(f"{path}: a row group holds episodes {local.tolist()}; not written by `pvae convert`")
            row = episodes[int(local[0])]
            description = tasks[int(table["task_index"][0].as_py())]
            n = table.num_rows
            renumbered = {"episode_index": np.full(n, first_episode + int(local[0]), np.int64),
                          "index": np.arange(output.frames, output.frames + n, dtype=np.int64),
                          "task_index": np.full(n, output.task_index(description), np.int64)}
            arrays = {name: pa.array(renumbered[name]) if name in renumbered else table[name]
                      for name in table.column_names}
            stats = {**_stored_stats(row, output.aggregates),
                     **{key: vector_stats(values) for key, values in renumbered.items()}}
            output.add(first_episode + int(local[0]), description, arrays, stats)
            progress and progress(n)


def _row_groups(path: Path) -> Iterator[pa.Table]:
    """The row groups of a data file, one at a time (memory: one episode)."""
    try:
        file = pq.ParquetFile(path)
        for i in range(file.num_row_groups):
            yield file.read_row_group(i)
    except (OSError, pa.ArrowException) as err:
        raise DatasetReadError(path, f"cannot be read ({err})") from None


def _episode_rows(root: Path) -> dict[int, dict[str, Any]]:
    tables = [pq.read_table(path) for path in episode_files(root)]
    if not tables:
        raise DatasetReadError(root / "meta" / "episodes", "no episode files")
    return {row["episode_index"]: row for row in pa.concat_tables(tables).to_pylist()}


def _tasks(root: Path) -> dict[int, str]:
    import pandas as pd

    frame = pd.read_parquet(root / "meta" / "tasks.parquet")
    return {int(index): str(task) for task, index in zip(frame.index, frame["task_index"], strict=True)}


def _stored_stats(row: dict[str, Any], features: dict) -> dict[str, Stats]:
    """An episode's statistics as its shard stored them (float64 and int64 lists: exact)."""
    return {key: {stat: np.asarray(row[f"stats/{key}/{stat}"]) for stat in STAT_KEYS}
            for key in features if key not in RENUMBERED}

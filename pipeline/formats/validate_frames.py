"""``pvae validate``'s walk over a dataset's frames: every data file's schema and rows, their images, indices,
tasks and outcome columns, and the per-episode statistics recomputed from the frames against ``meta/``.
Data files are read one row group at a time; memory holds one episode."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.formats.lerobot import (
    DONE_KEY,
    EPISODE_PREFIX,
    IMAGE_KEY,
    JSON_COLUMNS,
    REWARD_KEY,
    SUCCESS_KEY,
    data_files,
)
from pipeline.formats.metadata import STATS_PATH
from pipeline.formats.png import decode_png
from pipeline.formats.problems import Problems
from pipeline.formats.stats import STAT_KEYS, ImageHistogram, Stats, StatsAggregate, sample_indices, vector_stats


class _EpisodeFrames:
    """The frames of the episode being read (an episode may span row groups), and its statistics once complete."""

    def __init__(self, info: dict, episode: dict) -> None:
        self.episode = episode
        self.columns: dict[str, list[np.ndarray]] = {}
        self.histogram = ImageHistogram() if info["features"].get(IMAGE_KEY, {}).get("dtype") == "image" else None
        self.sampled = set(sample_indices(episode["length"]))
        self.keys = [k for k, f in info["features"].items() if f["dtype"] not in ("string", "image", "video")]

    def add(self, batch: pa.Table, images: list[np.ndarray], frame_index: np.ndarray) -> None:
        for key in self.keys:
            column = batch[key].combine_chunks()
            n = batch.num_rows
            values = (column.flatten().to_numpy().reshape(n, -1) if pa.types.is_fixed_size_list(column.type)
                      else column.to_numpy(zero_copy_only=False))  # bool columns are bit-packed: copied
            self.columns.setdefault(key, []).append(values)
        if self.histogram is not None:
            for image, f in zip(images, frame_index, strict=True):
                if int(f) in self.sampled:
                    self.histogram.add(image)

    def stats(self) -> dict[str, Stats]:
        out = {key: vector_stats(np.concatenate(parts)) for key, parts in self.columns.items()}
        if self.histogram is not None:
            out[IMAGE_KEY] = self.histogram.stats()
        return out


def check_frames(root: Path, info: dict, expected_schema: pa.Schema, episodes: list[dict], tasks: dict[str, int],
                  problems: Problems) -> dict[int, dict[str, Stats]] | None:
    """Walk every data file row group by row group; returns each episode's statistics recomputed."""
    features = info["features"]
    files = data_files(root)
    if not files:
        problems.append("data/: no data files")
        return None
    shape = tuple(features[IMAGE_KEY]["shape"][:2]) if features.get(IMAGE_KEY, {}).get("dtype") == "image" else None
    by_index = {e["episode_index"]: e for e in episodes}
    walk = _Walk(info, by_index, tasks, shape, problems)
    for path in files:
        name = path.relative_to(root)
        problems.where = name.as_posix()
        try:
            parquet = pq.ParquetFile(path)
        except (OSError, pa.ArrowException) as err:
            problems.append(f"{name}: cannot be read ({err})")
            return None
        if not parquet.schema_arrow.equals(expected_schema):
            problems.append(f"{name}: schema differs from the dataset's frame schema")
            return None
        for group in range(parquet.num_row_groups):
            try:
                batch = parquet.read_row_group(group)
            except (OSError, pa.ArrowException) as err:
                problems.append(f"{name}: row group {group} cannot be read ({err})")
                return None
            walk.batch(name, batch)
            if problems.full:
                return None
    walk.finish()
    if walk.index != info["total_frames"]:
        problems.append(f"data/: {walk.index} frames, info.json says {info['total_frames']}")
    return walk.recomputed


def check_listed_files(root: Path, info: dict, episodes: list[dict], problems: Problems) -> None:
    """Every data file that meta/episodes points to exists (named with the episodes it should hold)."""
    listed: dict[str, list[int]] = {}
    problems.where = "meta/episodes"
    for e in episodes:
        name = info["data_path"].format(chunk_index=e["data/chunk_index"], file_index=e["data/file_index"])
        listed.setdefault(name, []).append(e["episode_index"])
    for name, held in listed.items():
        if not (root / name).is_file():
            problems.append(f"{name}: missing (meta/episodes puts episodes {held[0]}-{held[-1]} in it)")


class _Walk:
    """State of the walk over the frames: the next expected ``index`` and the episode being read."""

    def __init__(self, info: dict, episodes: dict[int, dict], tasks: dict[str, int], shape: tuple[int, int] | None,
                 problems: Problems) -> None:
        self.info, self.episodes, self.tasks, self.shape, self.problems = info, episodes, tasks, shape, problems
        self.facts = [k for k in info["features"] if k.startswith(EPISODE_PREFIX)]
        self.index = 0
        self.current: _EpisodeFrames | None = None
        self.recomputed: dict[int, dict[str, Stats]] = {}

    def batch(self, name: Path, batch: pa.Table) -> None:
        columns = {key: batch[key].to_numpy() for key in ("index", "frame_index", "episode_index", "task_index", "timestamp")}
        n = batch.num_rows
        if not np.array_equal(columns["index"], np.arange(self.index, self.index + n)):
            self.problems.append(f"{name}: index is not continuous after {self.index} (a frame is missing or repeated)")
            if n and columns["index"][0] != self.index:  # frames missing before this batch: report the gap once
                self.index = int(columns["index"][0])
        images = self._images(name, batch, columns["index"])
        in_batch = list(dict.fromkeys(columns["episode_index"].tolist()))
        if len(in_batch) == 1:  # one row group per episode, as the converter writes them
            self._episode_rows(name, in_batch[0], batch, columns, images)
        else:  # a file of LeRobot's own tools may hold several episodes in one row group
            for episode_index in in_batch:
                rows = columns["episode_index"] == episode_index
                self._episode_rows(name, episode_index, batch.filter(pa.array(rows)),
                                   {k: v[rows] for k, v in columns.items()}, [images[i] for i in np.flatnonzero(rows)])
        self.index += n

    def _episode_rows(self, name: Path, episode_index: int, batch: pa.Table, columns: dict[str, np.ndarray],
                      images: list[np.ndarray]) -> None:
        meta = self.episodes.get(episode_index)
        if meta is None:
            self.problems.append(f"{name}: frames of episode {episode_index}, which meta/episodes does not list")
            return
        if self.current is None or self.current.episode is not meta:
            self.finish()
            self.current = _EpisodeFrames(self.info, meta)
        frame_index = columns["frame_index"]
        first = columns["index"][0] - meta["dataset_from_index"]
        if not np.array_equal(frame_index, np.arange(first, first + len(frame_index))):
            self.problems.append(f"{name}: episode {episode_index} frame_index is not continuous")
        if not np.allclose(columns["timestamp"], frame_index / self.info["fps"], atol=1e-5):
            self.problems.append(f"{name}: episode {episode_index} timestamps are not frame_index / fps")
        if self.tasks and np.any(columns["task_index"] != self.tasks.get(meta["description"], -1)):
            self.problems.append(f"{name}: episode {episode_index} task_index is not that of its task "
                                 f"{meta['description']!r} in meta/tasks.parquet")
        for key in self.facts:
            fact = key.removeprefix(EPISODE_PREFIX)
            if _distinct(batch[key]) != [_stored(fact, meta.get(fact))]:
                self.problems.append(f"{name}: episode {episode_index} {key} is not one value throughout")
        if SUCCESS_KEY in self.info["features"]:
            self._outcome(name, episode_index, batch, frame_index, meta["length"])
        self.current.add(batch, images, frame_index)

    def _outcome(self, name: Path, episode_index: int, batch: pa.Table, frame_index: np.ndarray, length: int) -> None:
        """``next.done`` on the episode's last frame only; ``next.reward`` 1.0 exactly where ``next.success``."""
        done = batch[DONE_KEY].to_numpy(zero_copy_only=False)
        if not np.array_equal(done, frame_index == length - 1):
            self.problems.append(f"{name}: episode {episode_index} {DONE_KEY} is not true on its last frame alone")
        success = batch[SUCCESS_KEY].to_numpy(zero_copy_only=False)
        if not np.array_equal(batch[REWARD_KEY].to_numpy(zero_copy_only=False), success.astype(np.float32)):
            self.problems.append(f"{name}: episode {episode_index} {REWARD_KEY} is not 1.0 where {SUCCESS_KEY}, else 0.0")

    def _images(self, name: Path, batch: pa.Table, index: np.ndarray) -> list[np.ndarray | None]:
        if self.shape is None:
            return [None] * batch.num_rows
        out = []
        for i, cell in enumerate(batch[IMAGE_KEY].to_pylist()):
            try:
                image = decode_png(cell["bytes"])
            except Exception as err:  # any decoder failure is a problem to report
                self.problems.append(f"{name}: image of frame {index[i]} does not decode ({err})")
                image = None
            if image is not None and image.shape != (*self.shape, 3):
                self.problems.append(f"{name}: image of frame {index[i]} is {image.shape}, expected {(*self.shape, 3)}")
                image = None
            out.append(image if image is not None else np.zeros((*self.shape, 3), np.uint8))
        return out

    def finish(self) -> None:
        """Close the episode being read."""
        if self.current is not None:
            self.recomputed[self.current.episode["episode_index"]] = self.current.stats()
            self.current = None


def _stored(key: str, value: Any) -> Any:
    """An episode fact as its frame column holds it (a list of JSON_COLUMNS as JSON text)."""
    return json.dumps(value) if key in JSON_COLUMNS else value


def _distinct(column: pa.ChunkedArray) -> list:
    """The distinct values of a column, in order of first appearance (a list of numbers is one value)."""
    if not pa.types.is_fixed_size_list(column.type):
        return column.unique().to_pylist()
    return [list(row) for row in dict.fromkeys(tuple(row) for row in column.to_pylist())]


def check_stats(stats: dict, episodes: list[dict], recomputed: dict[int, dict[str, Stats]],
                 problems: Problems) -> None:
    if len(recomputed) < len(episodes):  # frames of some episodes are missing (reported): nothing to aggregate
        return
    aggregates: dict[str, StatsAggregate] = {}
    for episode in episodes:
        mine = recomputed.get(episode["episode_index"], {})
        for key, values in mine.items():
            aggregates.setdefault(key, StatsAggregate()).add(values)
            for stat in STAT_KEYS:
                stored = episode["stats"][f"stats/{key}/{stat}"]
                if not _close(stored, values[stat]):
                    problems.append(f"meta/episodes: episode {episode['episode_index']} stats/{key}/{stat} "
                                    "does not match its frames")
                    return
    problems.where = STATS_PATH
    for key, aggregate in aggregates.items():
        stored = stats.get(key)
        if stored is None:
            problems.append(f"meta/stats.json: no statistics for {key}")
            continue
        for stat, value in aggregate.stats().items():
            if stat not in stored:
                problems.append(f"meta/stats.json: {key} has no {stat} (LeRobot's QUANTILES normalisation needs q01..q99)")
            elif not _close(stored[stat], value):
                problems.append(f"meta/stats.json: {key} {stat} does not match the data")


def _close(stored: Any, value: np.ndarray) -> bool:
    try:
        stored = np.asarray(stored, np.float64)
    except ValueError:  # nested lists of ragged shapes
        return False
    return stored.size == np.size(value) and np.allclose(stored.ravel(), np.ravel(value), rtol=1e-6, atol=1e-8)

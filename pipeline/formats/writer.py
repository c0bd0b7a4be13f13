"""Write a dataset in the LeRobot v3.0 layout (``pipeline.formats.lerobot``), streamed episode by episode.

Memory is bounded by one episode, never by the dataset; everything is written to a temporary folder that
replaces the old one only once complete, and the bytes depend only on the input. ``meta/pvae.json`` is
written last, sealed with the sha256 of every other file of the dataset and of its own fields
(pipeline/formats/checksums.py), so ``pvae validate`` finds any byte changed since.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.config import ConvertConfig
from pipeline.files import atomic_folder
from pipeline.formats.card import dataset_card
from pipeline.formats.checksums import sealed
from pipeline.formats.lerobot import (
    _FACT_DTYPE,
    ACTION_KEY,
    CARD_PATH,
    CODEBASE_VERSION,
    DATA_PATH,
    DONE_KEY,
    ENV_KEY,
    EPISODE_PREFIX,
    EPISODES_PATH,
    IMAGE_KEY,
    PVAE_INFO_PATH,
    REWARD_KEY,
    ROBOT_TYPE,
    STATE_KEY,
    SUCCESS_KEY,
    DatasetSpec,
    DatasetWriteError,
    EpisodeRows,
    dataset_checksums,
    episode_fact_text,
    fact_kind,
    frame_schema,
)
from pipeline.formats.stats import Stats, StatsAggregate, stats_json, vector_stats
from pipeline.formats.video import VIDEO_FILE_SIZE_MB, VIDEO_PATH, VideoWriter


@dataclass(frozen=True)
class WriteSummary:
    """What was written."""

    episodes: int
    frames: int
    data_files: int
    output: Path
    source_bytes: int
    kept: bool = False  # found finished on disk (a shard of the same settings), not written again


def write_dataset(episodes: Iterable[EpisodeRows], out_dir: str | Path, spec: DatasetSpec, config: ConvertConfig,
                  progress: Callable[[int], None] | None = None) -> WriteSummary:
    """Write ``episodes`` (in episode-index order) as a LeRobot v3.0 dataset folder ``out_dir``."""
    output: DatasetOutput | None = None
    source_bytes = 0
    with atomic_folder(Path(out_dir)) as tmp, closed_on_failure(lambda: output):
        for rows in episodes:
            if output is None:
                output = DatasetOutput(tmp, spec.features(rows.metadata), config)
            description = rows.metadata["description"]
            columns = frame_columns(rows, output.task_index(description), output.frames, spec.fps)
            output.add(rows.episode_index, description, _arrow_columns(columns, rows, output.features),
                       episode_stats(columns, rows, output.features), rows.video)
            source_bytes += rows.source_bytes
            progress and progress(rows.length)
        if output is None:
            raise DatasetWriteError("no episodes to write")
        output.finish(spec)
    return WriteSummary(output.count, output.frames, output.files, Path(out_dir), source_bytes)


class DatasetOutput:
    """The files of a dataset being written into ``root``, one episode at a time, in order: frame rows,
    ``meta/episodes`` rows, the running stats aggregate and the task table; then the metadata."""

    def __init__(self, root: Path, features: dict[str, dict[str, Any]], config: ConvertConfig) -> None:
        (root / "meta").mkdir(exist_ok=True)
        self.root, self.features, self.config = root, features, config
        self.data = _DataWriter(root, DATA_PATH, config, frame_schema(features))
        self.episodes = _EpisodesWriter(root, config)
        camera = features.get(IMAGE_KEY, {})
        self.video = (VideoWriter(root, IMAGE_KEY, camera["info"]["video.fps"], config.chunks_size)
                      if camera.get("dtype") == "video" else None)
        self.aggregates = {key: StatsAggregate() for key in features if features[key]["dtype"] != "string"}
        self.tasks: dict[str, int] = {}
        self.count = 0

    @property
    def frames(self) -> int:
        """Frames written so far: the dataset ``index`` of the next episode's first frame."""
        return self.data.frames

    @property
    def files(self) -> int:
        """Data files written so far."""
        return self.data.files

    def task_index(self, description: str) -> int:
        """The index of a task, new ones numbered in order of first appearance."""
        return self.tasks.setdefault(description, len(self.tasks))

    def add(self, episode_index: int, description: str, arrays: dict[str, pa.Array], stats: dict[str, Stats],
            video: np.ndarray | None = None) -> None:
        """Append the next episode: its frame columns (``index`` from :attr:`frames`), its statistics and, in a
        dataset of videos, its frames (yuv420p)."""
        if episode_index != self.count:
            raise ValueError(f"episode {episode_index} arrived as number {self.count}; episodes must come in order")
        if (self.video is None) != (video is None):
            raise DatasetWriteError(f"episode {episode_index}: frames {'without' if video is None else 'with'} video "
                                    f"for a dataset {'of' if self.video else 'without'} videos")
        start = self.data.frames
        chunk, file = self.data.write(arrays)
        location = self.video.write(video) if self.video else {}
        for key, aggregate in self.aggregates.items():
            aggregate.add(stats[key])
        self.episodes.write(_episode_row(episode_index, description, self.data.frames - start, start, chunk, file,
                                         location, stats))
        self.count += 1

    def finish(self, spec: DatasetSpec) -> None:
        """Close the files and write ``meta/``."""
        self.data.close()
        self.episodes.close()
        self.video and self.video.close()
        stats = {key: aggregate.stats() for key, aggregate in self.aggregates.items()}
        _write_meta(self.root, spec, self.features, self.count, self.tasks, stats, self.data, self.config)

    def discard(self) -> None:
        """Close the open files without finishing them (their folder is about to be removed)."""
        self.data.discard()
        self.episodes.discard()
        self.video and self.video.discard()


@contextmanager
def closed_on_failure(open_output: Callable[[], DatasetOutput | None]) -> Iterator[None]:
    """Close the files that are open when the block fails, before their folder is removed."""
    try:
        yield
    except BaseException:
        output = open_output()
        output and output.discard()
        raise


def frame_columns(rows: EpisodeRows, task_index: int, start: int, fps: int) -> dict[str, np.ndarray]:
    """The numeric frame columns of one episode, exactly as written (the validator recomputes these)."""
    n = rows.length
    frame_index = np.arange(n, dtype=np.int64)
    columns = {STATE_KEY: rows.state, ACTION_KEY: rows.action}
    if rows.environment is not None:
        columns[ENV_KEY] = rows.environment
    if rows.success is not None:  # reward 1 where the check passes, as the environment's step rewards
        columns[REWARD_KEY] = rows.success.astype(np.float32)
        columns[DONE_KEY] = frame_index == n - 1
        columns[SUCCESS_KEY] = rows.success
    for key, value in rows.metadata.items():
        kind = fact_kind(key, value)
        if kind != "string":
            columns[EPISODE_PREFIX + key] = np.tile(np.asarray(value, _FACT_DTYPE[kind]), (n, 1) if kind == "vector" else n)
    columns.update({
        "timestamp": (frame_index / fps).astype(np.float32), "frame_index": frame_index,
        "episode_index": np.full(n, rows.episode_index, np.int64), "index": np.arange(start, start + n, dtype=np.int64),
        "task_index": np.full(n, task_index, np.int64),
    })
    return columns


def episode_stats(columns: dict[str, np.ndarray], rows: EpisodeRows, features: dict[str, dict]) -> dict[str, Stats]:
    """One episode's statistics of every feature LeRobot keeps statistics for (not the strings)."""
    stats = {key: vector_stats(values) for key, values in columns.items()}
    if IMAGE_KEY in features:
        stats[IMAGE_KEY] = rows.image_histogram.stats()
    return {key: stats[key] for key in features if features[key]["dtype"] != "string"}


def _arrow_columns(columns: dict[str, np.ndarray], rows: EpisodeRows, features: dict[str, dict]) -> dict[str, pa.Array]:
    arrays = {key: _fixed_list(v) if v.ndim == 2 else pa.array(v) for key, v in columns.items()}
    for key, value in rows.metadata.items():
        name = EPISODE_PREFIX + key
        if name in features and name not in arrays:
            arrays[name] = pa.array([episode_fact_text(key, value)] * rows.length, pa.string())
    if rows.images is not None:
        arrays[IMAGE_KEY] = pa.StructArray.from_arrays(
            [pa.array(rows.images, pa.binary()), pa.nulls(rows.length, pa.string())], names=["bytes", "path"])
    missing = {key for key, feature in features.items() if feature["dtype"] != "video"} - set(arrays)
    if missing:
        raise DatasetWriteError(f"episode {rows.episode_index} lacks {', '.join(sorted(missing))}, which the first episode has")
    return arrays


class _RollingParquet:
    """Parquet files ``template`` (chunk, file), a new one once the current passes the size limit."""

    def __init__(self, root: Path, template: str, config: ConvertConfig, **options: Any) -> None:
        self.root, self.template, self.config, self.options = root, template, config, options
        self.files = 0
        self._writer: pq.ParquetWriter | None = None
        self._stream = None
        self.location = (0, 0)

    def next_location(self) -> tuple[int, int]:
        """The (chunk, file) index that the next ``write`` goes to."""
        if self._writer is not None and self._stream.tell() >= self.config.data_file_size_mb * 1024 * 1024:
            self.close()
        return self.location if self._writer is not None else divmod(self.files, self.config.chunks_size)

    def write(self, table: pa.Table) -> tuple[int, int]:
        """Append ``table`` as one row group; returns the (chunk, file) index it went to."""
        location = self.next_location()
        if self._writer is None:
            self.location = location
            path = self.root / self.template.format(chunk_index=location[0], file_index=location[1])
            path.parent.mkdir(parents=True, exist_ok=True)
            self._stream = open(path, "wb")
            self._writer = pq.ParquetWriter(self._stream, table.schema, **self.options)
            self.files += 1
        self._writer.write_table(table, row_group_size=table.num_rows)
        return location

    def close(self) -> None:
        """Finish the current file."""
        if self._writer is not None:
            self._writer.close()
            self._stream.close()
            self._writer = self._stream = None

    def discard(self) -> None:
        """Close the open file without writing what is buffered (its folder is about to be removed)."""
        try:
            _RollingParquet.close(self)
        except OSError:  # the failure being handled may be this very disk
            pass


class _DataWriter(_RollingParquet):
    """Appends episodes to ``data/chunk-CCC/file-FFF.parquet``, one row group each."""

    def __init__(self, root: Path, template: str, config: ConvertConfig, schema: pa.Schema) -> None:
        # zstd for the numeric columns; PNG bytes are deflated already, so they are stored as they are.
        compression = {name: "zstd" for name in schema.names if name != IMAGE_KEY}
        if IMAGE_KEY in schema.names:
            compression.update({f"{IMAGE_KEY}.bytes": "none", f"{IMAGE_KEY}.path": "none"})
        super().__init__(root, template, config, compression=compression)
        self.schema = schema
        self.frames = 0

    def write(self, arrays: dict[str, pa.Array]) -> tuple[int, int]:
        """Write one episode's columns; returns the (chunk, file) index it went to."""
        table = pa.Table.from_pydict({name: arrays[name] for name in self.schema.names}, schema=self.schema)
        location = super().write(table)
        self.frames += table.num_rows
        return location


class _EpisodesWriter(_RollingParquet):
    """``meta/episodes`` rows, buffered and written a row group of ``BUFFER`` episodes at a time (as LeRobot does)."""

    BUFFER = 1000

    def __init__(self, root: Path, config: ConvertConfig) -> None:
        super().__init__(root, EPISODES_PATH, config, compression="snappy")  # LeRobot's codec for metadata
        self._rows: list[dict[str, Any]] = []
        self._schema: pa.Schema | None = None

    def write(self, row: dict[str, Any]) -> None:
        """Add one episode's row."""
        self._rows.append(row)
        if len(self._rows) == self.BUFFER:
            self._flush()

    def _flush(self) -> None:
        if not self._rows:
            return
        chunk, file = self.next_location()
        rows = [{**row, "meta/episodes/chunk_index": chunk, "meta/episodes/file_index": file} for row in self._rows]
        table = pa.Table.from_pylist(rows, schema=self._schema)
        self._schema = table.schema
        self._rows = []
        super().write(table)

    def close(self) -> None:
        """Write what is buffered and finish the file."""
        self._flush()
        super().close()


def _fixed_list(values: np.ndarray) -> pa.FixedSizeListArray:
    return pa.FixedSizeListArray.from_arrays(pa.array(np.ascontiguousarray(values, np.float32).reshape(-1)),
                                             values.shape[1])


def _episode_row(episode_index: int, description: str, length: int, start: int, chunk: int, file: int,
                 video: dict[str, Any], stats: dict[str, Stats]) -> dict[str, Any]:
    """LeRobot's columns of ``meta/episodes``, in its order (without the ``meta/episodes/*`` location)."""
    row = {
        "episode_index": episode_index, "tasks": [description], "length": length,
        "data/chunk_index": chunk, "data/file_index": file,
        "dataset_from_index": start, "dataset_to_index": start + length, **video,
    }
    for key, feature_stats in stats.items():
        row.update({f"stats/{key}/{name}": value for name, value in stats_json(feature_stats).items()})
    return row


def _write_meta(root: Path, spec: DatasetSpec, features: dict, episodes: int, tasks: dict[str, int],
                stats: dict[str, Stats], writer: _DataWriter, config: ConvertConfig) -> None:
    import pandas as pd  # LeRobot reads the task text from the pandas index of tasks.parquet

    meta = root / "meta"
    pd.DataFrame({"task_index": list(tasks.values())}, index=pd.Index(list(tasks), name="task")).to_parquet(
        meta / "tasks.parquet")
    _write_json(meta / "stats.json", {key: stats_json(value) for key, value in stats.items()})
    size = config.data_file_size_mb
    info = {  # LeRobot's DatasetInfo, field by field
        "codebase_version": CODEBASE_VERSION,
        "fps": spec.fps,
        "features": features,
        "total_episodes": episodes,
        "total_frames": writer.frames,
        "total_tasks": len(tasks),
        "chunks_size": config.chunks_size,
        "data_files_size_in_mb": int(size) if float(size).is_integer() else size,
        "video_files_size_in_mb": VIDEO_FILE_SIZE_MB,
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH if any(f["dtype"] == "video" for f in features.values()) else None,
        "robot_type": ROBOT_TYPE,
        "splits": {"train": f"0:{episodes}"},
    }
    _write_json(meta / "info.json", info)
    record = {"dataset": spec.name, "named_by": spec.named_by, "objects": spec.objects, "vocabulary": spec.vocabulary,
              "data_files": writer.files, **spec.extra}
    (root / CARD_PATH).write_text(dataset_card(info, record))
    _write_json(root / PVAE_INFO_PATH, sealed(record, dataset_checksums(root)))


def _write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=4) + "\n")

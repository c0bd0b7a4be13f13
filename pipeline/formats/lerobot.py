"""Write (and locate) a Parquet dataset in the LeRobot v3.0 layout, streamed episode by episode.

Layout (``codebase_version: v3.0``)::

    meta/info.json                              features, counts, path templates, our extras ("pvae")
    meta/stats.json                             min / max / mean / std / count per feature
    meta/tasks.parquet                          task_index -> task (the canonical description)
    meta/episodes/chunk-000/file-000.parquet    one row per episode (length, offsets, metadata)
    data/chunk-CCC/file-FFF.parquet             one row per frame; a new file past the size limit

Images are stored inside the frame rows as PNG (the Hugging Face ``Image`` feature), so
``datasets`` opens the files as they are. Memory is bounded by one episode, never by the dataset;
everything is written to a temporary folder that replaces the old one only once complete, and
the bytes depend only on the input.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import struct
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image

from pipeline.config import ConvertConfig
from pipeline.formats.stats import ImageStats, Moments, stats_json
from pipeline.sim.robot import ARM_JOINTS

CODEBASE_VERSION = "v3.0"
ROBOT_TYPE = "nico_like_left_arm_sim"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
IMAGE_KEY = "observation.images.head"
STATE_KEY = "observation.state"
ACTION_KEY = "action"
ENV_KEY = "observation.environment_state"
INDEX_KEYS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
OBJECT_POSE_NAMES = [f"{side}_object.{axis}" for side in ("left", "right")
                     for axis in ("x", "y", "z", "qx", "qy", "qz", "qw")]


@dataclass(frozen=True)
class DatasetSpec:
    """What a dataset holds besides its frames: name, words, rate, and which optional features."""

    name: str
    named_by: str
    objects: list[str]
    vocabulary: list[str]
    fps: int
    image_shape: tuple[int, int, int] | None = (120, 160, 3)  # None: no camera (an imported corpus)
    environment: bool = True  # object poses per frame
    extra: dict[str, Any] = field(default_factory=dict)  # more keys for info.json's "pvae" section

    def features(self) -> dict[str, dict[str, Any]]:
        """``info.json`` features, in column order."""
        scalar = lambda dtype: {"dtype": dtype, "shape": [1], "names": None}  # noqa: E731
        out: dict[str, dict[str, Any]] = {}
        if self.image_shape:
            out[IMAGE_KEY] = {"dtype": "image", "shape": list(self.image_shape), "names": ["height", "width", "channel"]}
        out[STATE_KEY] = {"dtype": "float32", "shape": [len(ARM_JOINTS)], "names": list(ARM_JOINTS)}
        out[ACTION_KEY] = {"dtype": "float32", "shape": [len(ARM_JOINTS)], "names": list(ARM_JOINTS)}
        if self.environment:
            out[ENV_KEY] = {"dtype": "float32", "shape": [len(OBJECT_POSE_NAMES)], "names": OBJECT_POSE_NAMES}
        out["timestamp"] = scalar("float32")
        for key in INDEX_KEYS[1:]:
            out[key] = scalar("int64")
        return out


@dataclass
class EpisodeRows:
    """One episode ready to be written: frame columns (T rows) and per-episode metadata."""

    episode_index: int
    state: np.ndarray  # (T, 5) float32
    action: np.ndarray  # (T, 5) float32
    metadata: dict[str, Any]  # columns of meta/episodes; "description" is the task
    images: list[bytes] | None = None  # PNG per frame
    environment: np.ndarray | None = None  # (T, 14) float32
    image_stats: ImageStats = field(default_factory=ImageStats)
    source_bytes: int = 0

    @property
    def length(self) -> int:
        """Number of frames."""
        return int(self.state.shape[0])


@dataclass(frozen=True)
class WriteSummary:
    """What was written."""

    episodes: int
    frames: int
    data_files: int
    output: Path
    source_bytes: int


def frame_schema(features: dict[str, dict[str, Any]]) -> pa.Schema:
    """The Arrow schema of the frame rows for ``info.json`` features, Hugging Face features in its metadata."""
    from datasets import Features, List, Value
    from datasets import Image as ImageFeature

    hf = {}
    for key, feature in features.items():
        if feature["dtype"] == "image":
            hf[key] = ImageFeature()
        elif feature["shape"] == [1]:
            hf[key] = Value(feature["dtype"])
        else:
            hf[key] = List(Value(feature["dtype"]), length=feature["shape"][0])
    return Features(hf).arrow_schema


def write_dataset(episodes: Iterable[EpisodeRows], out_dir: str | Path, spec: DatasetSpec, config: ConvertConfig,
                  progress: Callable[[int], None] | None = None) -> WriteSummary:
    """Write ``episodes`` (in episode-index order) as a LeRobot v3.0 dataset folder ``out_dir``."""
    out = Path(out_dir)
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "meta").mkdir(parents=True)
    features = spec.features()
    writer = _DataWriter(tmp, config, frame_schema(features))
    stats = {key: Moments() for key in features if key != IMAGE_KEY}
    image_stats = ImageStats()
    rows_meta: list[dict[str, Any]] = []
    tasks: dict[str, int] = {}
    source_bytes = 0
    try:
        for rows in episodes:
            if rows.episode_index != len(rows_meta):
                raise ValueError(f"episode {rows.episode_index} arrived as number {len(rows_meta)}; episodes must come in order")
            task_index = tasks.setdefault(rows.metadata["description"], len(tasks))
            start = writer.frames
            columns = frame_columns(rows, task_index, start, spec.fps)
            chunk, file = writer.write(columns, rows)
            for key, moments in stats.items():
                moments.add(columns[key])
            image_stats.merge(rows.image_stats)
            rows_meta.append(_episode_row(rows, task_index, start, chunk, file))
            source_bytes += rows.source_bytes
            progress and progress(rows.length)
        writer.close()
        if not rows_meta:
            raise ValueError("no episodes to write")
        all_stats = {key: stats_json(m) for key, m in stats.items()}
        if spec.image_shape:
            all_stats = {IMAGE_KEY: stats_json(image_stats, image=True), **all_stats}
        _write_meta(tmp, spec, features, rows_meta, tasks, all_stats, writer, config)
    except BaseException:
        writer.close()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    replace_dir(tmp, out)
    return WriteSummary(len(rows_meta), writer.frames, writer.files, out, source_bytes)


def frame_columns(rows: EpisodeRows, task_index: int, start: int, fps: int) -> dict[str, np.ndarray]:
    """The numeric frame columns of one episode, exactly as written (the validator recomputes these)."""
    n = rows.length
    frame_index = np.arange(n, dtype=np.int64)
    columns = {STATE_KEY: rows.state, ACTION_KEY: rows.action}
    if rows.environment is not None:
        columns[ENV_KEY] = rows.environment
    columns.update({
        "timestamp": (frame_index / fps).astype(np.float32), "frame_index": frame_index,
        "episode_index": np.full(n, rows.episode_index, np.int64), "index": np.arange(start, start + n, dtype=np.int64),
        "task_index": np.full(n, task_index, np.int64),
    })
    return columns


def encode_png(image: np.ndarray, level: int = 1) -> bytes:
    """PNG bytes of an RGB uint8 image (H, W, 3): no row filter, deflated by zlib at ``level`` (0-9).

    Faster than pillow's encoder for the same size on these frames; any PNG reader (pillow,
    Hugging Face ``Image``) decodes it. zlib, not ISA-L: ISA-L's output for the same frame
    changed from run to run (valid, same pixels, other bytes for 73 of 38,700 frames of two
    conversions of the same MCAP files), and the dataset must be byte-identical for the same params.
    """
    height, width, _ = image.shape
    rows = np.empty((height, 1 + 3 * width), np.uint8)
    rows[:, 0] = 0  # filter type None
    rows[:, 1:] = image.reshape(height, -1)
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8-bit RGB, no interlace
    return b"".join((_PNG_SIGNATURE, _png_chunk(b"IHDR", header),
                     _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), level)), _png_chunk(b"IEND", b"")))


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def decode_png(data: bytes) -> np.ndarray:
    """An RGB uint8 array from PNG bytes."""
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def episodes_table_path(root: str | Path) -> Path:
    """Where a dataset's per-episode metadata lives."""
    return Path(root) / EPISODES_PATH.format(chunk_index=0, file_index=0)


def data_files(root: str | Path) -> list[Path]:
    """A dataset's frame files, in order."""
    return sorted((Path(root) / "data").glob("chunk-*/file-*.parquet"))


class _DataWriter:
    """Appends episodes to ``data/chunk-CCC/file-FFF.parquet``, one row group each, rolling over at the size limit."""

    def __init__(self, root: Path, config: ConvertConfig, schema: pa.Schema) -> None:
        self.root, self.config, self.schema = root, config, schema
        # zstd for the numeric columns; PNG bytes are deflated already, so they are stored as they are.
        self._compression = {name: "zstd" for name in schema.names if name != IMAGE_KEY}
        if IMAGE_KEY in schema.names:
            self._compression.update({f"{IMAGE_KEY}.bytes": "none", f"{IMAGE_KEY}.path": "none"})
        self.frames = self.files = 0
        self._writer: pq.ParquetWriter | None = None
        self._stream = None
        self._location = (0, 0)

    def write(self, columns: dict[str, np.ndarray], rows: EpisodeRows) -> tuple[int, int]:
        """Write one episode; returns the (chunk, file) index it went to."""
        if self._writer is not None and self._stream.tell() >= self.config.data_file_size_mb * 1024 * 1024:
            self._close_file()
        if self._writer is None:
            self._open_file()
        arrays = {key: _fixed_list(v) if v.ndim == 2 else pa.array(v) for key, v in columns.items()}
        if rows.images is not None:
            arrays[IMAGE_KEY] = pa.StructArray.from_arrays(
                [pa.array(rows.images, pa.binary()), pa.nulls(rows.length, pa.string())], names=["bytes", "path"])
        table = pa.Table.from_pydict({name: arrays[name] for name in self.schema.names}, schema=self.schema)
        self._writer.write_table(table, row_group_size=rows.length)
        self.frames += rows.length
        return self._location

    def _open_file(self) -> None:
        self._location = divmod(self.files, self.config.chunks_size)
        chunk, index = self._location
        path = self.root / DATA_PATH.format(chunk_index=chunk, file_index=index)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = open(path, "wb")
        self._writer = pq.ParquetWriter(self._stream, self.schema, compression=self._compression)
        self.files += 1

    def _close_file(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._stream.close()
            self._writer = self._stream = None

    def close(self) -> None:
        """Finish the current file."""
        self._close_file()


def _fixed_list(values: np.ndarray) -> pa.FixedSizeListArray:
    return pa.FixedSizeListArray.from_arrays(pa.array(np.ascontiguousarray(values, np.float32).reshape(-1)),
                                             values.shape[1])


def _episode_row(rows: EpisodeRows, task_index: int, start: int, chunk: int, file: int) -> dict[str, Any]:
    return {
        "episode_index": rows.episode_index, "tasks": [rows.metadata["description"]], "length": rows.length,
        "data/chunk_index": chunk, "data/file_index": file,
        "dataset_from_index": start, "dataset_to_index": start + rows.length,
        "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
        "task_index": task_index, **rows.metadata,
    }


def _write_meta(root: Path, spec: DatasetSpec, features: dict, episodes: list[dict[str, Any]], tasks: dict[str, int],
                stats: dict[str, Any], writer: _DataWriter, config: ConvertConfig) -> None:
    meta = root / "meta"
    tasks_table = pa.table({"task_index": pa.array(list(tasks.values()), pa.int64()),
                            "task": pa.array(list(tasks), pa.string())})
    pq.write_table(tasks_table, meta / "tasks.parquet", compression="zstd")
    episodes_table_path(root).parent.mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(episodes), episodes_table_path(root), compression="zstd")
    _write_json(meta / "stats.json", stats)
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": ROBOT_TYPE,
        "total_episodes": len(episodes),
        "total_frames": writer.frames,
        "total_tasks": len(tasks),
        "chunks_size": config.chunks_size,
        "data_files_size_in_mb": config.data_file_size_mb,
        "video_files_size_in_mb": 200,
        "fps": spec.fps,
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": DATA_PATH,
        "video_path": None,
        "features": features,
        "pvae": {"dataset": spec.name, "named_by": spec.named_by, "objects": spec.objects,
                 "vocabulary": spec.vocabulary, "data_files": writer.files, **spec.extra},
    }
    _write_json(meta / "info.json", info)


def _write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2) + "\n")


def replace_dir(tmp: Path, out: Path) -> None:
    """Swap the finished folder ``tmp`` into place; an old ``out`` is removed only afterwards."""
    old = out.with_name(out.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if out.exists():
        os.replace(out, old)
    os.replace(tmp, out)
    shutil.rmtree(old, ignore_errors=True)

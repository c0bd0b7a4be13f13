"""Write (and read) a Parquet dataset in the LeRobot v3.0 layout, streamed episode by episode.

The files, their schemas and their metadata are those LeRobot 0.6.1 writes itself
(``LeRobotDataset.create`` + ``save_episode``) for the same features, so LeRobot reads, edits
(``lerobot-edit-dataset``) and re-publishes the dataset as its own (``docs/dataset.md`` has the
field-by-field comparison)::

    meta/info.json                              features, counts, path templates (LeRobot's DatasetInfo)
    meta/stats.json                             min / max / mean / std / count / q01..q99 per feature
    meta/tasks.parquet                          task (the pandas index) -> task_index
    meta/episodes/chunk-CCC/file-FFF.parquet    one row per episode: length, offsets, stats/<feature>/<stat>
    meta/pvae.json                              ours: dataset name, words, vocabulary, provenance, checksums
    data/chunk-CCC/file-FFF.parquet             one row per frame; a new file past the size limit
    README.md                                   the dataset card, so ``datasets.load_dataset(<folder>)`` reads the frames

Each episode's own facts (arrangement, action, the 8 alternative descriptions, seed, ...) are
per-frame ``pvae.*`` features, constant within the episode: LeRobot's edit tools keep every
declared feature, while they rebuild ``meta/episodes`` with their own columns only.

Images are stored inside the frame rows as PNG (the Hugging Face ``Image`` feature), so
``datasets`` opens the files as they are. Memory is bounded by one episode, never by the dataset;
everything is written to a temporary folder that replaces the old one only once complete, and
the bytes depend only on the input.

``meta/pvae.json`` is written last, sealed with the sha256 of every other file of the dataset and
of its own fields (pipeline/formats/checksums.py), so ``pvae validate`` finds any byte changed since.
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image

from pipeline.config import POSITIONS, ConvertConfig
from pipeline.errors import PipelineError
from pipeline.files import atomic_folder
from pipeline.formats.checksums import checksums_of, sealed
from pipeline.formats.stats import ImageHistogram, Stats, StatsAggregate, stats_json, vector_stats
from pipeline.formats.video import VIDEO_FILE_SIZE_MB, VIDEO_PATH, VideoWriter, video_files, video_info
from pipeline.schema import ARM_JOINTS

CODEBASE_VERSION = "v3.0"
ROBOT_TYPE = "nico_like_left_arm_sim"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
PVAE_INFO_PATH = "meta/pvae.json"
CARD_PATH = "README.md"  # the dataset card (pipeline/formats/card.py)
IMAGE_KEY = "observation.images.head"
STATE_KEY = "observation.state"
ACTION_KEY = "action"
ENV_KEY = "observation.environment_state"
REWARD_KEY, DONE_KEY, SUCCESS_KEY = "next.reward", "next.done", "next.success"  # as LeRobot's simulated datasets
INDEX_KEYS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
EPISODE_PREFIX = "pvae."  # per-frame features that hold an episode's own facts
JSON_COLUMNS = ("alternatives",)  # episode facts that are lists, stored as JSON text
POSE_AXES = ("x", "y", "z", "qx", "qy", "qz", "qw")


def object_pose_names(count: int = 2) -> list[str]:
    """The names of ``observation.environment_state``: each object's pose, left to right (``left_object.x``, ...)."""
    return [f"{side}_object.{axis}" for side in POSITIONS[count] for axis in POSE_AXES]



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
    objects_per_scene: int = 2  # how many poses each frame's environment state holds
    outcome: bool = True  # next.reward / next.done / next.success per frame (the recorder's check)
    video: bool = False  # the camera as AV1 video files (pipeline/formats/video.py), not PNG in the frame rows
    extra: dict[str, Any] = field(default_factory=dict)  # more keys for meta/pvae.json

    def features(self, episode_facts: dict[str, Any]) -> dict[str, dict[str, Any]]:
        """``info.json`` features, in column order, for episodes whose metadata looks like ``episode_facts``."""
        scalar = lambda dtype: {"dtype": dtype, "shape": [1], "names": None}  # noqa: E731
        out: dict[str, dict[str, Any]] = {}
        if self.image_shape:
            out[IMAGE_KEY] = {"dtype": "video" if self.video else "image", "shape": list(self.image_shape),
                              "names": ["height", "width", "channel"]}
            if self.video:
                out[IMAGE_KEY]["info"] = video_info(*self.image_shape[:2], self.fps)
        out[STATE_KEY] = {"dtype": "float32", "shape": [len(ARM_JOINTS)], "names": list(ARM_JOINTS)}
        out[ACTION_KEY] = {"dtype": "float32", "shape": [len(ARM_JOINTS)], "names": list(ARM_JOINTS)}
        if self.environment:
            names = object_pose_names(self.objects_per_scene)
            out[ENV_KEY] = {"dtype": "float32", "shape": [len(names)], "names": names}
        if self.outcome:
            out[REWARD_KEY] = scalar("float32")
            out[DONE_KEY] = scalar("bool")
            out[SUCCESS_KEY] = scalar("bool")
        for key, value in episode_facts.items():
            if key != "description":  # the description is the episode's task
                kind = fact_kind(key, value)
                out[EPISODE_PREFIX + key] = {**scalar(_FACT_DTYPE[kind]), **({"shape": [len(value)]} if kind == "vector" else {})}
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
    metadata: dict[str, Any]  # the episode's facts (ints, strings, the alternatives); "description" is the task
    images: list[bytes] | None = None  # PNG per frame
    video: np.ndarray | None = None  # or the frames as yuv420p (T, H * 3 / 2, W), for a dataset of videos
    environment: np.ndarray | None = None  # (T, 7 N) float32
    success: np.ndarray | None = None  # (T,) bool: the check passes once the frame's command is carried out
    image_histogram: ImageHistogram = field(default_factory=ImageHistogram)  # of the frames LeRobot samples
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
    kept: bool = False  # found finished on disk (a shard of the same settings), not written again


def frame_schema(features: dict[str, dict[str, Any]]) -> pa.Schema:
    """The Arrow schema of the frame rows for ``info.json`` features, Hugging Face features in its metadata."""
    from datasets import Features, List, Value
    from datasets import Image as ImageFeature

    hf = {}
    for key, feature in features.items():
        if feature["dtype"] == "video":  # in files of their own, not in the frame rows
            continue
        if feature["dtype"] == "image":
            hf[key] = ImageFeature()
        elif list(feature["shape"]) == [1]:
            hf[key] = Value(feature["dtype"])
        else:
            hf[key] = List(Value(feature["dtype"]), length=feature["shape"][0])
    return Features(hf).arrow_schema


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


_FACT_DTYPE = {"int": "int64", "float": "float32", "vector": "float32", "string": "string"}


def fact_kind(key: str, value: Any) -> str:
    """How an episode fact is stored: ``int`` (int64), ``float`` (float32), ``vector`` (float32 of its length: a
    list of numbers, e.g. a drawn light colour) or ``string`` (text, and the JSON lists of :data:`JSON_COLUMNS`)."""
    if key in JSON_COLUMNS:
        return "string"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, list | tuple) and value and all(isinstance(v, int | float) and not isinstance(v, bool)
                                                         for v in value):
        return "vector"
    return "string"


def episode_fact_text(key: str, value: Any) -> str:
    """How a non-integer episode fact is stored in its ``pvae.*`` string column."""
    if key in JSON_COLUMNS:
        return json.dumps(list(value))
    if not isinstance(value, str):
        raise DatasetWriteError(f"episode fact {key!r} is a {type(value).__name__}; expected an int, a float, a list of "
                                f"numbers, a string or one of {', '.join(JSON_COLUMNS)}")
    return value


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


def episode_files(root: str | Path) -> list[Path]:
    """A dataset's per-episode metadata files, in order."""
    return sorted((Path(root) / "meta" / "episodes").glob("chunk-*/file-*.parquet"))


def data_files(root: str | Path) -> list[Path]:
    """A dataset's frame files, in order."""
    return sorted((Path(root) / "data").glob("chunk-*/file-*.parquet"))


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
    from pipeline.formats.card import dataset_card  # the card module reads this one's frame schema

    (root / CARD_PATH).write_text(dataset_card(info, record))
    _write_json(root / PVAE_INFO_PATH, sealed(record, dataset_checksums(root)))


def _write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=4) + "\n")


def checksummed_files(root: str | Path) -> list[Path]:
    """The files of a dataset that ``meta/pvae.json`` records the checksums of: every one but itself (the card
    too: ``datasets`` reads its configuration)."""
    root = Path(root)
    meta = [root / CARD_PATH, *(root / "meta" / name for name in ("info.json", "stats.json", "tasks.parquet"))]
    return [*data_files(root), *video_files(root), *episode_files(root), *(p for p in meta if p.is_file())]


def dataset_checksums(root: str | Path) -> dict[str, str]:
    """{relative path: sha256} of the dataset's :func:`checksummed_files`, in path order."""
    return checksums_of(Path(root), checksummed_files(root))


def read_pvae_info(root: str | Path) -> dict[str, Any]:
    """Our own ``meta/pvae.json`` (dataset, vocabulary, provenance) of the dataset at ``root``; a
    :class:`DatasetReadError` naming it if it is missing, not JSON or not a JSON object
    (``pipeline.formats.metadata`` holds its full schema, which ``pvae validate`` checks)."""
    path = Path(root) / PVAE_INFO_PATH
    try:
        record = json.loads(path.read_bytes().decode())
    except FileNotFoundError:
        raise DatasetReadError(path, "missing; a dataset written by `pvae convert` has it") from None
    except OSError as err:
        raise DatasetReadError(path, f"cannot be read ({err.strerror or err})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DatasetReadError(path, f"not valid JSON ({err})") from None
    if not isinstance(record, dict):
        raise DatasetReadError(path, f"not a JSON object (a JSON {type(record).__name__})")
    return record


class DatasetWriteError(PipelineError):
    """Episodes that cannot be written as one dataset (none at all, or of different shapes)."""


class DatasetReadError(PipelineError):
    """A file of the dataset cannot be read; the message names it."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason


def _read_table(path: Path, columns: list[str] | Callable[[list[str]], list[str]]) -> pa.Table:
    """``columns`` of the Parquet file ``path`` (or those a function of its column names picks)."""
    try:
        names = columns if isinstance(columns, list) else columns(pq.read_schema(path).names)
        return pq.read_table(path, columns=names)
    except (OSError, pa.ArrowException) as err:
        raise DatasetReadError(path, f"cannot be read ({err})") from None


def read_episodes(root: str | Path) -> list[dict[str, Any]]:
    """One dict per episode, in episode order: LeRobot's columns (``length``, ``dataset_from_index``, ...),
    ``description`` (its task) and its own facts from the ``pvae.*`` frame columns (``alternatives`` as a list)."""
    root = Path(root)
    columns = ["episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
               "dataset_to_index"]
    if not episode_files(root):
        raise DatasetReadError(root / "meta" / "episodes", "no episode files")
    rows = pa.concat_tables([_read_table(path, columns) for path in episode_files(root)]).to_pylist()
    if any(not isinstance(r["episode_index"], int) or not r["tasks"] or not isinstance(r["tasks"][0], str) for r in rows):
        raise DatasetReadError(root / "meta" / "episodes", "an episode row without its index or its task")
    facts: dict[int, dict[str, Any]] = {}
    for path in data_files(root):
        table = _read_table(path, lambda names: ["episode_index", *(n for n in names if n.startswith(EPISODE_PREFIX))])
        if table["episode_index"].null_count or not pa.types.is_integer(table.schema.field("episode_index").type):
            raise DatasetReadError(path, "episode_index is not an integer in every frame")
        _, first = np.unique(table["episode_index"].to_numpy(), return_index=True)
        for row in table.take(pa.array(first)).to_pylist():
            episode_index = row.pop("episode_index")
            facts[episode_index] = fact = {key.removeprefix(EPISODE_PREFIX): value for key, value in row.items()}
            for key in JSON_COLUMNS:
                if key in fact:
                    try:
                        fact[key] = json.loads(fact[key])
                    except (TypeError, ValueError):
                        raise DatasetReadError(path, f"{EPISODE_PREFIX}{key} is not JSON text") from None
    return [{**row, "description": row["tasks"][0], **facts.get(row["episode_index"], {})}
            for row in sorted(rows, key=lambda r: r["episode_index"])]

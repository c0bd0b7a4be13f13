"""Our datasets in the LeRobot v3.0 Parquet layout: its paths, keys and features, and reading it back
(``pipeline.formats.writer`` writes it, ``pipeline.formats.png`` codes its frames).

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
``datasets`` opens the files as they are, or as AV1 videos beside them (pipeline/formats/video.py).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.config import POSITIONS
from pipeline.errors import PipelineError
from pipeline.formats.checksums import checksums_of
from pipeline.formats.stats import ImageHistogram
from pipeline.formats.video import video_files, video_info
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


def episode_files(root: str | Path) -> list[Path]:
    """A dataset's per-episode metadata files, in order."""
    return sorted((Path(root) / "meta" / "episodes").glob("chunk-*/file-*.parquet"))


def data_files(root: str | Path) -> list[Path]:
    """A dataset's frame files, in order."""
    return sorted((Path(root) / "data").glob("chunk-*/file-*.parquet"))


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

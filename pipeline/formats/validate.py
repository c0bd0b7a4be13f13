"""Check a converted LeRobot dataset, and that it matches the MCAP manifest it was made from.

Checks: the layout, ``info.json`` and our ``meta/pvae.json``; every data file's schema; episode
and frame counts against the manifest; index continuity (``index``, ``frame_index``,
``episode_index``, episode offsets, timestamps); that every image decodes to the declared shape;
what LeRobot needs of a language dataset (the task text as the index of ``meta/tasks.parquet``,
every frame's ``task_index`` naming its episode's task, per-episode ``stats/<feature>/<stat>``
columns with quantiles); the per-episode statistics against statistics recomputed from the frames,
and ``stats.json`` against their aggregate. Data files are read one row group at a time; memory
holds one episode.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import PipelineError
from pipeline.formats.checksums import file_sha256, record_digest
from pipeline.formats.convert import load_manifest
from pipeline.formats.lerobot import (
    CODEBASE_VERSION,
    DONE_KEY,
    EPISODE_PREFIX,
    IMAGE_KEY,
    JSON_COLUMNS,
    PVAE_INFO_PATH,
    REWARD_KEY,
    SUCCESS_KEY,
    DatasetReadError,
    checksummed_files,
    data_files,
    decode_png,
    episode_files,
    frame_schema,
    read_episodes,
)
from pipeline.formats.mcap_episode import EpisodeFileError, verify_episode
from pipeline.formats.metadata import (
    INFO_PATH,
    STATS_PATH,
    ConvertedRecord,
    ImportedRecord,
    Info,
    check,
    read_json,
    read_record,
)
from pipeline.formats.metadata import Stats as StatsSchema
from pipeline.formats.stats import STAT_KEYS, ImageHistogram, Stats, StatsAggregate, sample_indices, vector_stats
from pipeline.formats.video import video_problems

EPISODE_COLUMNS = ("episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
                   "dataset_to_index", "meta/episodes/chunk_index", "meta/episodes/file_index")
INTEGER_COLUMNS = tuple(c for c in EPISODE_COLUMNS if c != "tasks")
CHANGED = "content differs from the checksum recorded when it was written (a byte changed since)"


class _Problems(list):
    """Problems found so far; validation stops early once there are ``limit`` of them. ``where``: the file
    being checked, named if it cannot be checked at all."""

    def __init__(self, limit: int) -> None:
        super().__init__()
        self.limit = limit
        self.where = "meta/episodes"

    def append(self, problem: str) -> None:
        """One line, however many the message of a library it quotes has (pyarrow's thrift errors have three)."""
        super().append(" ".join(problem.split()))

    def extend(self, problems) -> None:
        for problem in problems:
            self.append(problem)

    @property
    def full(self) -> bool:
        return len(self) >= self.limit

    def names(self, name: str) -> bool:
        """Whether a problem already names the file ``name``, or the folder it lies in (``meta/episodes: ...``)."""
        named = {p.split(":", 1)[0].rstrip("/") for p in self}
        return name in named or any(name.startswith(f"{n}/") for n in named)


@dataclass
class _Content:
    """The files whose bytes are not those recorded in meta/pvae.json's checksums."""

    changed: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    unrecorded: list[str] = field(default_factory=list)

    @property
    def data_changed(self) -> bool:
        """A frame file differs from what was written (its statistics are then not to blame)."""
        return any(name.startswith("data/") for name in self.changed)


def validate_dataset(root: str | Path, raw_dir: str | Path | None = None, limit: int = 20) -> list[str]:
    """Problems found in the dataset at ``root`` (an empty list when it is valid), one line each naming the
    file (and the field); never an exception for what the files hold."""
    problems = _Problems(limit)
    with np.errstate(all="ignore"), warnings.catch_warnings():  # a damaged file is a problem line, not a warning
        warnings.simplefilter("ignore", RuntimeWarning)
        _validate(Path(root), raw_dir, problems)
    return list(problems)[:limit]


def _validate(root: Path, raw_dir: str | Path | None, problems: _Problems) -> None:
    raw_record, record, record_problem = read_record(root)
    raw_info, info_problem = read_json(root, INFO_PATH)
    if info_problem is None:
        info_problem = check(INFO_PATH, raw_info, Info)[1]
    raw_stats, stats_problem = read_json(root, STATS_PATH)
    if stats_problem is None:
        stats_problem = check(STATS_PATH, raw_stats, StatsSchema)[1]
    if record_problem:
        problems.append(record_problem)
    content = _Content()
    altered = record is not None and record.record_sha256 != record_digest(raw_record)
    if record is not None and not altered:  # checksums of an altered record are not evidence against the files
        content = _check_content(root, record.checksums)
    for name in content.unrecorded:
        problems.append(f"{name}: not in the checksums of {PVAE_INFO_PATH} (not written with this dataset)")
    problems.extend(p for p in (info_problem, stats_problem) if p)
    if info_problem is None:
        _check_dataset(root, raw_dir, raw_info, None if stats_problem else raw_stats,
                       raw_record if record is not None else None, record, content, problems)
    if altered and not problems.names(PVAE_INFO_PATH):  # a field that no other check names changed
        problems.append(f"{PVAE_INFO_PATH}: changed since it was written (its fields do not match its record_sha256, "
                        "so the checksums it records are not checked either)")
    for name in content.changed:  # a file no check above names: only its checksum knows (a flipped bit)
        if not problems.names(name):
            problems.append(f"{name}: {CHANGED}")
    for name in content.missing:
        if not problems.names(name):  # named already, with what meta/episodes says of it
            problems.append(f"{name}: missing ({PVAE_INFO_PATH} records its checksum)")


def _check_content(root: Path, checksums: dict[str, str]) -> _Content:
    """Every file's sha256 against the one recorded when the dataset was written."""
    out = _Content()
    present = {p.relative_to(root).as_posix() for p in checksummed_files(root)}
    for name, recorded in checksums.items():
        path = root / name
        if not path.is_file():
            out.missing.append(name)
            continue
        try:
            if file_sha256(path) != recorded:
                out.changed.append(name)
        except OSError:  # unreadable: named by the check that reads it
            out.changed.append(name)
    out.unrecorded = sorted(present - set(checksums))
    return out


def _check_dataset(root: Path, raw_dir: str | Path | None, info: dict, stats: dict | None, raw_record: dict | None,
                   record: ConvertedRecord | ImportedRecord | None, content: _Content, problems: _Problems) -> None:
    """Everything past the metadata's schemas: provenance, counts, the frames, the statistics."""
    if info["codebase_version"] != CODEBASE_VERSION:
        problems.append(f"{INFO_PATH}: codebase_version is {info['codebase_version']!r}, expected {CODEBASE_VERSION!r}")
    try:
        expected_schema = frame_schema(info["features"])
    except (TypeError, ValueError, KeyError, pa.ArrowException) as err:
        problems.append(f"{INFO_PATH}: features: make no frame schema ({err})")
        return
    manifest = None
    if isinstance(record, ConvertedRecord):  # an imported corpus has no MCAP manifest
        raw = Path(raw_dir) if raw_dir else _source(root, record.source)
        try:
            manifest = load_manifest(raw)
        except (PipelineError, OSError, ValueError) as err:  # reported, not raised: validation lists what it finds
            problems.append(f"manifest: {err}")
        if manifest is not None:
            _check_provenance(record, manifest, raw / "manifest.json", problems)
        if manifest is not None and raw_dir is not None:
            _check_raw(raw, manifest, problems)
    try:
        episodes = _read_episodes(root, info, problems)
        if episodes is None:
            return
        _check_listed_files(root, info, episodes, problems)
        if info.get("video_path"):
            problems.extend(video_problems(root, info, episodes))
        tasks = _check_tasks(root, episodes, problems)
        _check_counts(info, raw_record or {}, episodes, manifest, problems)
        recomputed = _check_frames(root, info, expected_schema, episodes, tasks, problems)
        # A frame file changed since it was written is the cause: its statistics are not blamed as well.
        if recomputed is not None and stats is not None and not content.data_changed and not problems.full:
            _check_stats(stats, episodes, recomputed, problems)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, pa.ArrowException) as err:
        # a file that reads but holds what no writer of the layout writes (a damaged value, a wrong type)
        problems.append(f"{problems.where}: cannot be checked ({type(err).__name__}: {err})")
    if record is not None and not any(n.startswith("data/") for n in content.missing + content.unrecorded):
        found = len(data_files(root))
        if record.data_files != found:
            problems.append(f"{PVAE_INFO_PATH}: data_files is {record.data_files}, but data/ holds {found} data file(s)")


def _check_provenance(record: ConvertedRecord, manifest: dict, path: Path, problems: _Problems) -> None:
    """meta/pvae.json against the manifest of the MCAP folder it says it was converted from."""
    if record.source_config_hash != manifest["config_hash"]:
        problems.append(f"{PVAE_INFO_PATH}: source_config_hash {record.source_config_hash} is not the config_hash "
                        f"{manifest['config_hash']} of {path}: converted from another recording or other settings")
    if record.manifest_episodes != manifest["num_episodes"]:
        problems.append(f"{PVAE_INFO_PATH}: manifest_episodes is {record.manifest_episodes}, but {path} has "
                        f"num_episodes {manifest['num_episodes']}")
    for key in ("dataset", "named_by", "objects", "vocabulary"):
        if getattr(record, key) != manifest[key]:
            problems.append(f"{PVAE_INFO_PATH}: {key} {_short(getattr(record, key))} is not that of {path} "
                            f"({_short(manifest[key])})")


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _source(root: Path, source: str) -> Path:
    """The MCAP folder recorded in meta/pvae.json: as given, or relative to the project the dataset is in
    (``<project>/data/lerobot/<name>`` and ``<project>/data/raw/<name>``)."""
    path = Path(source)
    if path.is_absolute() or (path / "manifest.json").exists():
        return path
    project = root.resolve().parents[2] if len(root.resolve().parents) > 2 else root.resolve()
    return project / path


def _check_raw(raw: Path, manifest: dict, problems: _Problems) -> None:
    """Every MCAP episode of ``raw`` read with its CRCs checked, and compared with the manifest."""
    listed = {e["file"] for e in manifest["episodes"]}
    for path in sorted(raw.glob("episode_*.mcap")):
        if path.name not in listed:
            problems.append(f"{path}: not listed in the manifest")
    for i, entry in enumerate(manifest["episodes"]):
        if problems.full:
            return
        path = raw / entry["file"]
        try:
            record = verify_episode(path)
        except EpisodeFileError as err:
            problems.append(str(err))
            continue
        if record.config_hash != manifest["config_hash"]:
            problems.append(f"{path}: made with other settings (config hash {record.config_hash}, the manifest's is "
                            f"{manifest['config_hash']})")
        elif (record.episode_index, record.num_frames, record.description) != (i, entry["num_frames"], entry["description"]):
            problems.append(f"{path}: episode {record.episode_index}, {record.num_frames} frames '{record.description}'; "
                            f"the manifest lists episode {i}, {entry['num_frames']} frames '{entry['description']}'")


def _read_episodes(root: Path, info: dict, problems: _Problems) -> list[dict[str, Any]] | None:
    """Episode rows: LeRobot's columns, the stats columns as arrays, and our facts from the frames."""
    files = episode_files(root)
    if not files:
        problems.append("meta/episodes/: no episode files")
        return None
    tables = []
    for path in files:
        try:
            tables.append(pq.read_table(path))
        except (OSError, pa.ArrowException) as err:
            problems.append(f"{path.relative_to(root).as_posix()}: cannot be read ({err})")
            return None
    try:
        table = pa.concat_tables(tables)
    except pa.ArrowException:
        problems.append("meta/episodes: its files have different schemas")
        return None
    missing = [c for c in EPISODE_COLUMNS if c not in table.column_names]
    wanted = [f"stats/{key}/{stat}" for key, feature in info["features"].items() if feature["dtype"] != "string"
              for stat in STAT_KEYS]
    missing += [c for c in wanted if c not in table.column_names]
    if missing:
        problems.append(f"meta/episodes: no column {', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''} "
                        f"({len(missing)} missing; LeRobot needs every feature's per-episode statistics)")
        return None
    wrong = [c for c in INTEGER_COLUMNS if not pa.types.is_integer(table.schema.field(c).type) or table[c].null_count]
    tasks = table.schema.field("tasks").type
    if not (pa.types.is_list(tasks) and _is_text(tasks.value_type)) or table["tasks"].null_count:
        wrong.insert(1, "tasks")
    wrong += [c for c in wanted if not _numeric_lists(table.schema.field(c).type) or table[c].null_count]
    if wrong:
        kind = "task strings" if wrong[0] == "tasks" else "integers" if wrong[0] in INTEGER_COLUMNS else "lists of numbers"
        problems.append(f"meta/episodes: column {wrong[0]} is not one of {kind} for every episode")
        return None
    if any(not t for t in table["tasks"].to_pylist()):
        problems.append("meta/episodes: an episode has no task in column tasks")
        return None
    try:
        episodes = read_episodes(root)
    except DatasetReadError as err:
        problems.append(f"{_relative(root, err.path)}: {err.reason}")
        return None
    videos = [c for c in table.column_names if c.startswith("videos/")]  # a dataset of videos: where each episode is
    stored = {row["episode_index"]: row for row in table.select(["episode_index", *wanted, *videos]).to_pylist()}
    if len(stored) != table.num_rows:
        problems.append("meta/episodes: an episode_index is listed twice")
        return None
    for episode in episodes:
        try:
            row = stored[episode["episode_index"]]
            episode["stats"] = {c: np.asarray(row[c], np.float64) for c in wanted}
            episode.update({c: row[c] for c in videos})
        except ValueError:
            problems.append(f"meta/episodes: episode {episode['episode_index']} has statistics of ragged shapes")
            return None
    return episodes


def _is_text(kind: pa.DataType) -> bool:
    return pa.types.is_string(kind) or pa.types.is_large_string(kind)


def _numeric_lists(kind: pa.DataType) -> bool:
    """A (nested) list type of numbers, as the stats/<feature>/<stat> columns are."""
    while pa.types.is_list(kind) or pa.types.is_fixed_size_list(kind) or pa.types.is_large_list(kind):
        kind = kind.value_type
    return pa.types.is_integer(kind) or pa.types.is_floating(kind)


def _relative(root: Path, path: Path) -> str:
    try:
        return path.relative_to(root).as_posix()
    except ValueError:
        return str(path)


def _check_tasks(root: Path, episodes: list[dict], problems: _Problems) -> dict[str, int]:
    """task -> task_index of meta/tasks.parquet, with the task text as its pandas index as LeRobot reads it."""
    problems.where = "meta/tasks.parquet"
    path = root / "meta" / "tasks.parquet"
    if not path.is_file():
        problems.append("meta/tasks.parquet: missing")
        return {}
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as err:
        problems.append(f"meta/tasks.parquet: cannot be read ({err})")
        return {}
    try:
        pandas = json.loads((table.schema.metadata or {}).get(b"pandas", b"{}"))
    except ValueError:  # JSONDecodeError, UnicodeDecodeError
        pandas = None
    if not isinstance(pandas, dict) or pandas.get("index_columns") != ["task"] or "task" not in table.column_names:
        problems.append("meta/tasks.parquet: the task text is not its pandas index 'task' (LeRobot would read "
                        "integers as the tasks)")
        return {}
    types = {name: table.schema.field(name).type for name in table.column_names}
    if "task_index" not in types or not pa.types.is_integer(types["task_index"]) or not _is_text(types["task"]) \
            or table["task"].null_count or table["task_index"].null_count:
        problems.append("meta/tasks.parquet: not a column task_index of integers beside the task strings")
        return {}
    tasks = dict(zip(table["task"].to_pylist(), table["task_index"].to_pylist(), strict=True))
    if sorted(tasks.values()) != list(range(len(tasks))) or len(tasks) != table.num_rows:
        problems.append("meta/tasks.parquet: task_index is not 0, 1, 2, ... once each")
    unknown = sorted({e["description"] for e in episodes} - set(tasks))
    if unknown:
        problems.append(f"meta/tasks.parquet: lacks the task {unknown[0]!r} of an episode")
    return tasks


def _check_counts(info: dict, pvae: dict, episodes: list[dict], manifest: dict | None, problems: _Problems) -> None:
    lengths = [e["length"] for e in episodes]
    if [e["episode_index"] for e in episodes] != list(range(len(episodes))):
        problems.append("meta/episodes: episode_index is not 0, 1, 2, ...")
    if info["total_episodes"] != len(episodes):
        problems.append(f"meta/info.json: total_episodes {info['total_episodes']} != {len(episodes)} episode rows")
    if info["total_frames"] != sum(lengths):
        problems.append(f"meta/info.json: total_frames {info['total_frames']} != {sum(lengths)} (sum of episode lengths)")
    offsets = np.cumsum([0, *lengths])
    for e, start, stop in zip(episodes, offsets[:-1], offsets[1:], strict=True):
        if (e["dataset_from_index"], e["dataset_to_index"]) != (start, stop):
            problems.append(f"meta/episodes: episode {e['episode_index']} spans "
                            f"{e['dataset_from_index']}:{e['dataset_to_index']}, expected {start}:{stop}")
            break
    if manifest is None:
        return
    # A conversion of the first N episodes (``--limit``) is checked against those N, a shard against its slice.
    first = pvae.get("shard", {}).get("first_episode", 0)
    wanted = manifest["episodes"][first: first + info["total_episodes"]] \
        if info["total_episodes"] < manifest["num_episodes"] and pvae.get("manifest_episodes") == manifest["num_episodes"] \
        else manifest["episodes"]
    if len(wanted) != len(episodes):
        problems.append(f"episodes: {len(episodes)} in the dataset, {len(wanted)} in the manifest")
    manifest_frames = sum(m["num_frames"] for m in wanted)
    if manifest_frames != info["total_frames"]:
        problems.append(f"frames: {info['total_frames']} in the dataset, {manifest_frames} in the manifest")
    for e, m in zip(episodes, wanted, strict=False):
        action = e.get("action", m["action"])  # absent when its data file is (reported as missing)
        if e["length"] != m["num_frames"] or e["description"] != m["description"] or action != m["action"]:
            problems.append(f"episode {e['episode_index']}: {e['length']} frames '{e['description']}' "
                            f"({e.get('action')}), manifest has {m['num_frames']} frames '{m['description']}' ({m['action']})")
            break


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


def _check_frames(root: Path, info: dict, expected_schema: pa.Schema, episodes: list[dict], tasks: dict[str, int],
                  problems: _Problems) -> dict[int, dict[str, Stats]] | None:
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


def _check_listed_files(root: Path, info: dict, episodes: list[dict], problems: _Problems) -> None:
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
                 problems: _Problems) -> None:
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


def _check_stats(stats: dict, episodes: list[dict], recomputed: dict[int, dict[str, Stats]],
                 problems: _Problems) -> None:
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

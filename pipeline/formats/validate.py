"""Check a converted LeRobot dataset, and that it matches the MCAP manifest it was made from.

Checks: the layout, ``info.json`` and our ``meta/pvae.json``; every data file's schema; episode
and frame counts against the manifest; index continuity (``index``, ``frame_index``,
``episode_index``, episode offsets, timestamps); that every image decodes to the declared shape;
what LeRobot needs of a language dataset (the task text as the index of ``meta/tasks.parquet``,
every frame's ``task_index`` naming its episode's task, per-episode ``stats/<feature>/<stat>``
columns with quantiles); the per-episode statistics against statistics recomputed from the frames,
and ``stats.json`` against their aggregate (the frames' walk: ``pipeline.formats.validate_frames``).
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
    PVAE_INFO_PATH,
    DatasetReadError,
    checksummed_files,
    data_files,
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
from pipeline.formats.problems import Problems
from pipeline.formats.stats import STAT_KEYS
from pipeline.formats.validate_frames import check_frames, check_listed_files, check_stats
from pipeline.formats.video import video_problems

EPISODE_COLUMNS = ("episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
                   "dataset_to_index", "meta/episodes/chunk_index", "meta/episodes/file_index")
INTEGER_COLUMNS = tuple(c for c in EPISODE_COLUMNS if c != "tasks")
CHANGED = "content differs from the checksum recorded when it was written (a byte changed since)"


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
    problems = Problems(limit)
    with np.errstate(all="ignore"), warnings.catch_warnings():  # a damaged file is a problem line, not a warning
        warnings.simplefilter("ignore", RuntimeWarning)
        _validate(Path(root), raw_dir, problems)
    return list(problems)[:limit]


def _validate(root: Path, raw_dir: str | Path | None, problems: Problems) -> None:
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
                   record: ConvertedRecord | ImportedRecord | None, content: _Content, problems: Problems) -> None:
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
        check_listed_files(root, info, episodes, problems)
        if info.get("video_path"):
            problems.extend(video_problems(root, info, episodes))
        tasks = _check_tasks(root, episodes, problems)
        _check_counts(info, raw_record or {}, episodes, manifest, problems)
        recomputed = check_frames(root, info, expected_schema, episodes, tasks, problems)
        # A frame file changed since it was written is the cause: its statistics are not blamed as well.
        if recomputed is not None and stats is not None and not content.data_changed and not problems.full:
            check_stats(stats, episodes, recomputed, problems)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, pa.ArrowException) as err:
        # a file that reads but holds what no writer of the layout writes (a damaged value, a wrong type)
        problems.append(f"{problems.where}: cannot be checked ({type(err).__name__}: {err})")
    if record is not None and not any(n.startswith("data/") for n in content.missing + content.unrecorded):
        found = len(data_files(root))
        if record.data_files != found:
            problems.append(f"{PVAE_INFO_PATH}: data_files is {record.data_files}, but data/ holds {found} data file(s)")


def _check_provenance(record: ConvertedRecord, manifest: dict, path: Path, problems: Problems) -> None:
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


def _check_raw(raw: Path, manifest: dict, problems: Problems) -> None:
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


def _read_episodes(root: Path, info: dict, problems: Problems) -> list[dict[str, Any]] | None:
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


def _check_tasks(root: Path, episodes: list[dict], problems: Problems) -> dict[str, int]:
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


def _check_counts(info: dict, pvae: dict, episodes: list[dict], manifest: dict | None, problems: Problems) -> None:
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



"""Check a converted LeRobot dataset against the MCAP manifest it was made from.

Checks: the layout and ``info.json``; every data file's schema; episode and frame counts against
the manifest; index continuity (``index``, ``frame_index``, ``episode_index``, episode offsets,
timestamps); that every image decodes to the declared shape; and ``stats.json`` against
statistics recomputed from the data. Data files are read one row group at a time.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.formats.convert import load_manifest
from pipeline.formats.lerobot import (
    CODEBASE_VERSION,
    IMAGE_KEY,
    data_files,
    decode_png,
    episodes_table_path,
    frame_schema,
)
from pipeline.formats.stats import ImageStats, Moments


class _Problems(list):
    """Problems found so far; validation stops early once there are ``limit`` of them."""

    def __init__(self, limit: int) -> None:
        super().__init__()
        self.limit = limit

    @property
    def full(self) -> bool:
        return len(self) >= self.limit


def validate_dataset(root: str | Path, raw_dir: str | Path | None = None, limit: int = 20) -> list[str]:
    """Problems found in the dataset at ``root`` (an empty list when it is valid)."""
    root = Path(root)
    problems = _Problems(limit)
    info = _read_json(root / "meta" / "info.json", problems)
    stats = _read_json(root / "meta" / "stats.json", problems)
    if info is None or stats is None:
        return problems
    if info.get("codebase_version") != CODEBASE_VERSION:
        problems.append(f"meta/info.json: codebase_version is {info.get('codebase_version')!r}, expected {CODEBASE_VERSION!r}")
    raw = Path(raw_dir) if raw_dir else _source(root, info.get("pvae", {}).get("source", ""))
    manifest = None
    if not info.get("pvae", {}).get("imported_corpus"):  # an imported corpus has no MCAP manifest
        try:
            manifest = load_manifest(raw)
        except Exception as err:  # reported, not raised: validation lists what it finds
            problems.append(f"manifest: {err}")
    episodes = _read_episodes(root, problems)
    if episodes is None:
        return problems
    try:
        _check_counts(info, episodes, manifest, problems)
        recomputed = _check_frames(root, info, episodes, problems)
        if recomputed is not None and not problems.full:
            _check_stats(stats, recomputed, problems)
    except KeyError as err:  # a file that parses but lacks a field the layout requires
        problems.append(f"a required key is missing from the metadata: {err}")
    return list(problems)


def _source(root: Path, source: str) -> Path:
    """The MCAP folder recorded in info.json: as given, or relative to the project the dataset is in
    (``<project>/data/lerobot/<name>`` and ``<project>/data/raw/<name>``)."""
    path = Path(source)
    if path.is_absolute() or (path / "manifest.json").exists():
        return path
    project = root.resolve().parents[2] if len(root.resolve().parents) > 2 else root.resolve()
    return project / path


def _read_json(path: Path, problems: _Problems) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        problems.append(f"{path}: missing")
    except json.JSONDecodeError as err:
        problems.append(f"{path}: not valid JSON ({err})")
    return None


def _read_episodes(root: Path, problems: _Problems) -> list[dict[str, Any]] | None:
    path = episodes_table_path(root)
    try:
        return pq.read_table(path).to_pylist()
    except (OSError, pa.ArrowException) as err:
        problems.append(f"{path}: cannot be read ({err})")
        return None


def _check_counts(info: dict, episodes: list[dict], manifest: dict | None, problems: _Problems) -> None:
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
    # A conversion of the first N episodes (``--limit``) is checked against those N.
    wanted = manifest["episodes"][: info["total_episodes"]] if info["total_episodes"] < manifest["num_episodes"] \
        and info.get("pvae", {}).get("manifest_episodes") == manifest["num_episodes"] else manifest["episodes"]
    if len(wanted) != len(episodes):
        problems.append(f"episodes: {len(episodes)} in the dataset, {len(wanted)} in the manifest")
    manifest_frames = sum(m["num_frames"] for m in wanted)
    if manifest_frames != info["total_frames"]:
        problems.append(f"frames: {info['total_frames']} in the dataset, {manifest_frames} in the manifest")
    for e, m in zip(episodes, wanted, strict=False):
        if e["length"] != m["num_frames"] or e["description"] != m["description"] or e["action"] != m["action"]:
            problems.append(f"episode {e['episode_index']}: {e['length']} frames '{e['description']}' ({e['action']}), "
                            f"manifest has {m['num_frames']} frames '{m['description']}' ({m['action']})")
            break


def _check_frames(root: Path, info: dict, episodes: list[dict], problems: _Problems) -> dict | None:
    """Walk every data file row group by row group; returns recomputed statistics."""
    features = info["features"]
    expected_schema = frame_schema(features)
    files = data_files(root)
    if not files:
        problems.append("data/: no data files")
        return None
    shape = tuple(features[IMAGE_KEY]["shape"][:2]) if IMAGE_KEY in features else None
    fps = info["fps"]
    by_index = {e["episode_index"]: e for e in episodes}
    acc: dict[str, Moments | ImageStats] = {key: Moments() for key in features if key != IMAGE_KEY}
    if shape:
        acc[IMAGE_KEY] = ImageStats()
    every = info.get("pvae", {}).get("image_stats_every", 1)  # the frames the converter's image stats sample
    index = 0
    for path in files:
        name = path.relative_to(root)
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
            index = _check_batch(name, batch, index, by_index, fps, shape, every, acc, problems)
            if problems.full:
                return None
    if index != info["total_frames"]:
        problems.append(f"data/: {index} frames, info.json says {info['total_frames']}")
    return acc


def _check_batch(name, batch: pa.Table, start: int, episodes: dict, fps: int, shape: tuple[int, int] | None,
                 every: int, acc: dict, problems: _Problems) -> int:
    columns = {key: batch[key].to_numpy() for key in ("index", "frame_index", "episode_index", "task_index", "timestamp")}
    n = batch.num_rows
    if not np.array_equal(columns["index"], np.arange(start, start + n)):
        problems.append(f"{name}: index is not continuous after {start} (a frame is missing or repeated)")
    for episode_index in np.unique(columns["episode_index"]):
        meta = episodes.get(int(episode_index))
        rows = columns["episode_index"] == episode_index
        if meta is None:
            problems.append(f"{name}: frames of episode {episode_index}, which meta/episodes does not list")
            continue
        frame_index = columns["frame_index"][rows]
        first = columns["index"][rows][0] - meta["dataset_from_index"]
        if not np.array_equal(frame_index, np.arange(first, first + rows.sum())):
            problems.append(f"{name}: episode {episode_index} frame_index is not continuous")
        if not np.allclose(columns["timestamp"][rows], frame_index / fps, atol=1e-5):
            problems.append(f"{name}: episode {episode_index} timestamps are not frame_index / fps")
        if np.any(columns["task_index"][rows] != meta["task_index"]):
            problems.append(f"{name}: episode {episode_index} task_index differs from meta/episodes")
    for key in (k for k in acc if k != IMAGE_KEY):
        column = batch[key].combine_chunks()
        values = column.flatten().to_numpy().reshape(n, -1) if pa.types.is_fixed_size_list(column.type) else column.to_numpy()
        acc[key].add(values)
    if shape is None:
        return start + n
    for i, cell in enumerate(batch[IMAGE_KEY].to_pylist()):
        try:
            image = decode_png(cell["bytes"])
        except Exception as err:  # any decoder failure is a problem to report
            problems.append(f"{name}: image of frame {start + i} does not decode ({err})")
            continue
        if image.shape != (*shape, 3):
            problems.append(f"{name}: image of frame {start + i} is {image.shape}, expected {(*shape, 3)}")
            continue
        if columns["frame_index"][i] % every == 0:  # the frames the converter's image stats sample
            acc[IMAGE_KEY].add(image)
    return start + n


def _check_stats(stats: dict, recomputed: dict, problems: _Problems) -> None:
    for key, entry in recomputed.items():
        stored = stats.get(key)
        if stored is None:
            problems.append(f"meta/stats.json: no statistics for {key}")
            continue
        for metric, value in entry.summary().items():
            if not np.allclose(np.ravel(stored[metric]), np.ravel(value), rtol=1e-6, atol=1e-8):
                problems.append(f"meta/stats.json: {key} {metric} does not match the data")
        if stored["count"] != [entry.frames]:
            problems.append(f"meta/stats.json: {key} count {stored['count']} != {entry.frames} frames")

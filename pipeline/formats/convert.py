"""The ``convert`` stage: a raw dataset of MCAP episodes -> a LeRobot v3.0 Parquet dataset.

Episodes are read and their frames PNG-encoded in worker processes, a bounded window ahead of
the writer, which appends them in episode order: memory stays bounded by the window, not by the
dataset, and the output does not depend on the number of workers.
"""

from __future__ import annotations

import json
import multiprocessing
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import ConvertConfig
from pipeline.formats.lerobot import DatasetSpec, EpisodeRows, WriteSummary, encode_png, write_dataset
from pipeline.formats.mcap_episode import EpisodeFileError, read_episode
from pipeline.formats.stats import sample_indices
from pipeline.interrupts import ignoring_ctrl_c


class ConversionError(RuntimeError):
    """The input cannot be converted (a missing manifest, an unreadable episode, ...)."""


def convert_dataset(raw_dir: str | Path, out_dir: str | Path, config: ConvertConfig, workers: int = 1,
                    limit: int | None = None, progress: Callable[[int], None] | None = None) -> WriteSummary:
    """Convert the episodes listed in ``raw_dir/manifest.json`` (the first ``limit`` of them) into ``out_dir``."""
    raw = Path(raw_dir)
    manifest = load_manifest(raw)
    listed = manifest["episodes"][:limit] if limit else manifest["episodes"]
    if not listed:
        raise ConversionError(f"{raw / 'manifest.json'}: lists no episodes")
    _check_unlisted(raw, manifest)
    paths = [raw / e["file"] for e in listed]
    try:
        first = read_episode(paths[0]) if paths[0].exists() else None
    except EpisodeFileError as err:
        raise ConversionError(str(err)) from None
    spec = DatasetSpec(
        name=manifest["dataset"], named_by=manifest["named_by"], objects=manifest["objects"],
        vocabulary=manifest["vocabulary"], fps=first.record.fps if first else 20,
        image_shape=tuple(first.images.shape[1:]) if first else (120, 160, 3),
        extra={"source": str(raw), "source_config_hash": manifest["config_hash"],
               "manifest_episodes": manifest["num_episodes"]},
    )
    try:
        return write_dataset(_read_all(paths, config, workers, manifest["config_hash"]), out_dir, spec, config, progress)
    except ValueError as err:
        raise ConversionError(str(err)) from None


def load_manifest(raw: str | Path) -> dict[str, Any]:
    """The simulator's ``manifest.json`` of a raw dataset folder, with a clear error if absent."""
    path = Path(raw) / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConversionError(f"{path}: not found; run `pvae simulate` for this dataset first") from None
    except json.JSONDecodeError as err:
        raise ConversionError(f"{path}: not valid JSON ({err})") from None
    _check_manifest_shape(path, manifest)
    return manifest


MANIFEST_KEYS = {"dataset": str, "named_by": str, "objects": list, "vocabulary": list, "config_hash": str,
                 "num_episodes": int, "episodes": list}
EPISODE_KEYS = {"file": str, "num_frames": int, "description": str, "action": str}


def _check_manifest_shape(path: Path, manifest: Any) -> None:
    """A manifest that parses but is not the simulator's (``{}``, ``[]``, a key missing or of another type)."""
    if not isinstance(manifest, dict):
        raise ConversionError(f"{path}: not a manifest (a JSON {type(manifest).__name__}, expected an object)")
    for key, kind in MANIFEST_KEYS.items():
        if not isinstance(manifest.get(key), kind):
            raise ConversionError(f"{path}: not a manifest of `pvae simulate`: {key!r} is missing or not a {kind.__name__}")
    for i, episode in enumerate(manifest["episodes"]):
        bad = [k for k, kind in EPISODE_KEYS.items() if not isinstance(episode, dict) or not isinstance(episode.get(k), kind)]
        if bad:
            raise ConversionError(f"{path}: episodes[{i}] has no {bad[0]!r} of type {EPISODE_KEYS[bad[0]].__name__}")


def _check_unlisted(raw: Path, manifest: dict[str, Any]) -> None:
    """An episode file in the folder that the manifest does not list: of another run, or of other settings."""
    listed = {e["file"] for e in manifest["episodes"]}
    unlisted = sorted(p.name for p in raw.glob("episode_*.mcap") if p.name not in listed)
    if unlisted:
        raise ConversionError(f"{raw / unlisted[0]}: not listed in {raw / 'manifest.json'} ({len(unlisted)} such "
                              "file(s)); run `pvae simulate` for this folder again, or remove them")


def _read_all(paths: list[Path], config: ConvertConfig, workers: int, config_hash: str) -> Iterator[EpisodeRows]:
    """Episodes in order; with workers, a window of 2 per worker is read and encoded ahead."""
    if workers <= 1:
        for i, path in enumerate(paths):
            yield episode_rows(path, config, config_hash, i)
        return
    window = 2 * workers
    with ignoring_ctrl_c():  # the processes start on the first submits
        # spawned, not forked: forking a process that runs threads (the progress bar's) can deadlock the child
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))
        pending = [pool.submit(episode_rows, path, config, config_hash, i) for i, path in enumerate(paths[:window])]
    with pool:
        for i in range(len(paths)):
            rows = pending.pop(0).result()
            if i + window < len(paths):
                pending.append(pool.submit(episode_rows, paths[i + window], config, config_hash, i + window))
            yield rows


def episode_rows(path: Path, config: ConvertConfig, config_hash: str | None = None,
                 episode_index: int | None = None) -> EpisodeRows:
    """One MCAP episode as rows to write: PNG frames, joint states and commands, object poses, metadata.

    With ``config_hash`` and ``episode_index`` (the manifest's), a file made with other settings, or
    another episode's file, is an error naming it."""
    if not path.exists():
        raise ConversionError(f"{path}: listed in the manifest but missing")
    try:
        episode = read_episode(path)
    except EpisodeFileError as err:
        raise ConversionError(str(err)) from None
    record = episode.record
    if config_hash is not None and record.config_hash != config_hash:
        raise ConversionError(f"{path}: made with other settings (config hash {record.config_hash}, the manifest's is "
                              f"{config_hash}); run `pvae simulate` for this folder again")
    if episode_index is not None and record.episode_index != episode_index:
        raise ConversionError(f"{path}: holds episode {record.episode_index}, the manifest lists it as {episode_index}")
    rows = EpisodeRows(
        episode_index=episode.record.episode_index,
        state=episode.joint_positions.astype(np.float32),
        action=episode.joint_commands.astype(np.float32),
        metadata=episode_metadata(episode.record.to_dict()),
        images=[encode_png(image, config.png_compress_level) for image in episode.images],
        environment=episode.object_poses.reshape(episode.num_frames, -1).astype(np.float32),
        source_bytes=path.stat().st_size,
    )
    sampled = sample_indices(episode.num_frames)
    rows.image_histogram.add(episode.images if len(sampled) == episode.num_frames else episode.images[sampled])
    return rows


def episode_metadata(record: dict[str, Any]) -> dict[str, Any]:
    """An episode's own facts (its ``pvae.*`` frame columns, and its task) from an episode record.

    The objects' initial poses are not repeated here: they are the first frame's
    ``observation.environment_state``."""
    objects = record["objects"]
    return {
        "pattern_index": record["pattern_index"], "repetition": record["repetition"],
        "arrangement": f"{record['left']}+{record['right']}", "left_object": record["left"],
        "right_object": record["right"], "left_shape": objects["left"]["shape"],
        "left_colour": objects["left"]["colour"], "right_shape": objects["right"]["shape"],
        "right_colour": objects["right"]["colour"], "action": record["action"], "verb": record["verb"],
        "side": record["side"], "speed": record["speed"], "description": record["description"],
        "alternatives": list(record["alternatives"]), "seed": record["seed"],
    }

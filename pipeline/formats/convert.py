"""The ``convert`` stage: a raw dataset of MCAP episodes -> a LeRobot v3.0 Parquet dataset.

Episodes are read and their frames PNG-encoded in worker processes, a bounded window ahead of
the writer, which appends them in episode order: memory stays bounded by the window, not by the
dataset, and the output does not depend on the number of workers.

Past one machine (:func:`convert_in_shards`), slices of the episodes are converted as tasks of an
engine, each into a shard of its own, and the shards are merged in one streaming pass into the
same bytes (pipeline/formats/shards.py).
"""

from __future__ import annotations

import json
import multiprocessing
import shutil
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import CheckConfig, ConvertConfig, Engine
from pipeline.errors import PipelineError
from pipeline.formats.lerobot import DatasetSpec, EpisodeRows
from pipeline.formats.mcap_episode import EpisodeFileError, read_episode
from pipeline.formats.png import encode_png
from pipeline.formats.shards import SHARD_KEY, Shard, ShardError, merge_shards, read_shard, shard_record, shards_folder
from pipeline.formats.stats import sample_indices
from pipeline.formats.video import rgb_to_yuv420p
from pipeline.formats.writer import WriteSummary, write_dataset
from pipeline.interrupts import ignoring_ctrl_c
from pipeline.outcome import frame_successes, recorded_outcome
from pipeline.schema import ActionSpec
from pipeline.tracking import Tracker, silent


class ConversionError(PipelineError):
    """The input cannot be converted (a missing manifest, an unreadable episode, ...)."""


def convert(raw_dir: str | Path, out_dir: str | Path, config: ConvertConfig, *, workers: int = 1,
            limit: int | None = None, shard: Shard | None = None, track: Tracker = silent) -> WriteSummary:
    """The convert stage: the episodes of ``raw_dir`` (the first ``limit``) into the dataset ``out_dir``.

    In one pass, as the single ``shard`` (one job of an array, merged later), or in ``config.shards``
    slices on ``config.engine`` merged into the same bytes. ``out_dir`` must already be the stage's to
    write (``pipeline.outputs.claimed``); ``track`` is told the progress, in frames."""
    from pipeline.config import EPISODES_PER_SHARD

    raw = Path(raw_dir)
    listed = load_manifest(raw)["episodes"][:limit]
    total = sum(e["num_frames"] for e in listed)
    name = raw.name
    if shard is not None and config.video:
        raise ConversionError("convert.video: a dataset of videos is written in one pass; --shard cannot be merged")
    if shard is not None:  # a finished shard of the same settings is kept: an array job may run again
        return convert_shard(raw, Path(out_dir), config, shard, limit, workers, track(f"convert {name} shard {shard}", None))
    count = config.shards or (0 if config.engine == "local" else -(-len(listed) // EPISODES_PER_SHARD))
    if count <= 1 and config.engine == "local":
        return convert_dataset(raw, out_dir, config, workers=workers, limit=limit, progress=track(f"convert {name}", total))
    merged: list = []

    def on_merge(frames: int) -> None:
        if not merged:  # the merge's row (and clock) starts with it
            merged.append(track(f"merge {name}", total))
        merged[0](frames)

    converted = track(f"convert {name} in {count} shard(s) ({config.engine})", total)
    return convert_in_shards(raw, out_dir, config, count, engine=config.engine, workers=workers,
                             address=config.address, limit=limit, on_shard=lambda s: converted(s.frames),
                             on_merge=on_merge)


def convert_dataset(raw_dir: str | Path, out_dir: str | Path, config: ConvertConfig, workers: int = 1,
                    limit: int | None = None, progress: Callable[[int], None] | None = None,
                    shard: Shard | None = None) -> WriteSummary:
    """Convert the episodes listed in ``raw_dir/manifest.json`` (the first ``limit`` of them) into ``out_dir``.

    With ``shard``, only that slice of them, as a dataset of its own numbered from 0 (pipeline/formats/shards.py).
    """
    raw = Path(raw_dir)
    manifest = load_manifest(raw)
    listed = manifest["episodes"][:limit] if limit else manifest["episodes"]
    if not listed:
        raise ConversionError(f"{raw / 'manifest.json'}: lists no episodes")
    _check_unlisted(raw, manifest)
    _declare_recorded(raw, manifest)
    part = shard.episodes(len(listed)) if shard else range(len(listed))
    paths = [raw / listed[i]["file"] for i in part]
    try:
        first = read_episode(paths[0]) if paths[0].exists() else None
    except EpisodeFileError as err:
        raise ConversionError(str(err)) from None
    spec = DatasetSpec(
        name=manifest["dataset"], named_by=manifest["named_by"], objects=manifest["objects"],
        vocabulary=manifest["vocabulary"], fps=first.record.fps if first else 20,
        image_shape=tuple(first.images.shape[1:]) if first else (120, 160, 3), video=config.video,
        objects_per_scene=manifest["dataset_config"].get("objects_per_scene", 2),
        extra={"source": str(raw), "source_config_hash": manifest["config_hash"],
               "manifest_episodes": manifest["num_episodes"],
               **({"declared": manifest["declared"]} if manifest.get("declared") else {})},  # the project's words
    )
    if shard:
        spec.extra[SHARD_KEY] = shard_record(shard, part.start, len(part), config)
    episodes = _read_all(paths, config, workers, manifest["config_hash"], manifest_check(raw, manifest), part.start)
    return write_dataset(episodes, out_dir, spec, config, progress)


def convert_in_shards(raw_dir: str | Path, out_dir: str | Path, config: ConvertConfig, shards: int, *,
                      engine: Engine = "local", workers: int = 1, address: str | None = None, limit: int | None = None,
                      on_shard: Callable[[WriteSummary], None] | None = None,
                      on_merge: Callable[[int], None] | None = None) -> WriteSummary:
    """Convert in ``shards`` slices, as tasks of ``engine`` (pipeline/engines.py), then merge them into ``out_dir``.

    The shards are written to ``<out_dir>.shards`` (a folder every node sees) and removed once merged;
    a finished shard of the same settings is kept by a run that starts again. The result is the
    dataset :func:`convert_dataset` writes in one pass, byte for byte.
    """
    from pipeline.engines import run_tasks

    raw, out = Path(raw_dir), Path(out_dir)
    count = min(shards, len(load_manifest(raw)["episodes"][:limit]))  # no empty shard
    folder = shards_folder(out)
    tasks = [(raw, folder / Shard(k, count).name, config, Shard(k, count), limit) for k in range(count)]
    for summary in run_tasks(convert_shard, tasks, engine=engine, workers=workers, address=address,
                             describe=lambda task: f"shard {task[3]} of {raw}"):
        on_shard and on_shard(summary)
    merged = merge_shards([task[1] for task in tasks], out, on_merge)
    shutil.rmtree(folder, ignore_errors=True)
    return merged


def convert_shard(raw: Path, out: Path, config: ConvertConfig, shard: Shard, limit: int | None, workers: int = 1,
                  progress: Callable[[int], None] | None = None) -> WriteSummary:
    """One shard into ``out`` (a task of :func:`convert_in_shards`, or one job of an array), unless ``out``
    already holds that shard, finished with the same settings from the same episodes."""
    done = _finished_shard(raw, out, config, shard, limit)
    if done:
        progress and progress(done.frames)
        return done
    return convert_dataset(raw, out, config, workers=workers, limit=limit, shard=shard, progress=progress)


def _finished_shard(raw: Path, out: Path, config: ConvertConfig, shard: Shard, limit: int | None) -> WriteSummary | None:
    try:
        found = read_shard(out)
    except ShardError:
        return None
    manifest = load_manifest(raw)
    part = shard.episodes(len(manifest["episodes"][:limit]))
    expected = shard_record(shard, part.start, len(part), config)
    if found.record != expected or found.pvae.get("source_config_hash") != manifest["config_hash"] \
            or found.pvae.get("source") != str(raw):
        return None
    return WriteSummary(found.info["total_episodes"], found.info["total_frames"], found.pvae["data_files"], out, 0,
                        kept=True)


def load_manifest(raw: str | Path) -> dict[str, Any]:
    """The simulator's ``manifest.json`` of a raw dataset folder, with a clear error if absent."""
    path = Path(raw) / "manifest.json"
    if path.is_dir():
        raise ConversionError(f"{path}: is a folder, not the manifest of `pvae simulate`")
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConversionError(f"{path}: not found; run `pvae simulate` for this dataset first") from None
    except json.JSONDecodeError as err:
        raise ConversionError(f"{path}: not valid JSON ({err})") from None
    _check_manifest_shape(path, manifest)
    return manifest


MANIFEST_KEYS = {"dataset": str, "named_by": str, "objects": list, "vocabulary": list, "config_hash": str,
                 "num_episodes": int, "episodes": list, "check": dict}
EPISODE_KEYS = {"file": str, "num_frames": int, "description": str, "action": str}


def _check_manifest_shape(path: Path, manifest: Any) -> None:
    """A manifest that parses but is not the simulator's (``{}``, ``[]``, a key missing or of another type)."""
    if not isinstance(manifest, dict):
        raise ConversionError(f"{path}: not a manifest (a JSON {type(manifest).__name__}, expected an object)")
    for key, kind in MANIFEST_KEYS.items():
        if key == "check" and key not in manifest:
            raise ConversionError(f"{path}: has no 'check' (written by an older `pvae simulate`); run `pvae simulate` "
                                  "for this folder again: its episodes are kept, the manifest is written anew")
        if not isinstance(manifest.get(key), kind):
            raise ConversionError(f"{path}: not a manifest of `pvae simulate`: {key!r} is missing or not a {kind.__name__}")
    for i, episode in enumerate(manifest["episodes"]):
        bad = [k for k, kind in EPISODE_KEYS.items() if not isinstance(episode, dict) or not isinstance(episode.get(k), kind)]
        if bad:
            raise ConversionError(f"{path}: episodes[{i}] has no {bad[0]!r} of type {EPISODE_KEYS[bad[0]].__name__}")
    if manifest["num_episodes"] != len(manifest["episodes"]):
        raise ConversionError(f"{path}: num_episodes is {manifest['num_episodes']} but {len(manifest['episodes'])} "
                              "episodes are listed; run `pvae simulate` for this folder again")


def _declare_recorded(raw: Path, manifest: dict[str, Any]) -> None:
    """The project's verbs, colours and shapes as recorded: next.success is judged along the recorded verbs'
    directions, and params that now declare them otherwise are refused."""
    from pipeline import registry

    try:
        registry.declare_recorded(manifest.get("declared"), str(raw / "manifest.json"))
    except registry.RegistryError as err:
        raise ConversionError(str(err)) from None


def manifest_check(raw: Path, manifest: dict[str, Any]) -> CheckConfig:
    """The outcome check's thresholds the episodes were recorded with (the manifest's ``check``)."""
    from pydantic import ValidationError

    try:
        return CheckConfig(**manifest["check"])
    except (TypeError, ValidationError) as err:
        first = err.errors()[0] if isinstance(err, ValidationError) else {"loc": (), "msg": str(err)}
        where = ".".join(str(part) for part in first["loc"])
        raise ConversionError(f"{raw / 'manifest.json'}: check{'.' + where if where else ''}: {first['msg']}") from None


def _check_unlisted(raw: Path, manifest: dict[str, Any]) -> None:
    """An episode file in the folder that the manifest does not list: of another run, or of other settings."""
    listed = {e["file"] for e in manifest["episodes"]}
    unlisted = sorted(p.name for p in raw.glob("episode_*.mcap") if p.name not in listed)
    if unlisted:
        raise ConversionError(f"{raw / unlisted[0]}: not listed in {raw / 'manifest.json'} ({len(unlisted)} such "
                              "file(s)); run `pvae simulate` for this folder again, or remove them")


def _read_all(paths: list[Path], config: ConvertConfig, workers: int, config_hash: str, check: CheckConfig,
              first: int = 0) -> Iterator[EpisodeRows]:
    """Episodes ``first, first + 1, ...`` in order, numbered from 0; with workers, a window of 2 per worker is
    read and encoded ahead."""
    for rows in _read_ahead(paths, config, workers, config_hash, check, first):
        rows.episode_index -= first
        yield rows


def _read_ahead(paths: list[Path], config: ConvertConfig, workers: int, config_hash: str, check: CheckConfig,
                first: int) -> Iterator[EpisodeRows]:
    if workers <= 1:
        for i, path in enumerate(paths):
            yield episode_rows(path, config, check, config_hash, first + i)
        return
    window = 2 * workers
    with ignoring_ctrl_c():  # the processes start on the first submits
        # spawned, not forked: forking a process that runs threads (the progress bar's) can deadlock the child
        from pipeline.engines import declaring

        init, initargs = declaring(None, ())  # the project's verbs: next.success is judged along their directions
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"), initializer=init,
                                   initargs=initargs)
        pending = [pool.submit(episode_rows, path, config, check, config_hash, first + i)
                   for i, path in enumerate(paths[:window])]
    with pool:
        for i in range(len(paths)):
            rows = pending.pop(0).result()
            if i + window < len(paths):
                pending.append(pool.submit(episode_rows, paths[i + window], config, check, config_hash,
                                           first + i + window))
            yield rows


def episode_rows(path: Path, config: ConvertConfig, check: CheckConfig, config_hash: str | None = None,
                 episode_index: int | None = None) -> EpisodeRows:
    """One MCAP episode as rows to write: PNG frames, joint states and commands, object poses, each
    frame's outcome by ``check`` (the thresholds it was recorded with), metadata.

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
    action = ActionSpec(record.verb, record.side, record.speed)
    final = recorded_outcome(record.target_displacement, record.other_displacement, check)
    rows = EpisodeRows(
        episode_index=episode.record.episode_index,
        state=episode.joint_positions.astype(np.float32),
        action=episode.joint_commands.astype(np.float32),
        metadata=episode_metadata(episode.record.to_dict()),
        images=None if config.video else [encode_png(image, config.png_compress_level) for image in episode.images],
        video=rgb_to_yuv420p(episode.images) if config.video else None,
        environment=episode.object_poses.reshape(episode.num_frames, -1).astype(np.float32),
        success=frame_successes(action, episode.object_poses, final, check),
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
    inner = {f"{side}_{key}": o[fact] for side, o in objects.items() if side not in ("left", "right")
             for key, fact in (("object", "word"), ("shape", "shape"), ("colour", "colour"))}  # a row of 3 or 4
    return {
        "pattern_index": record["pattern_index"], "repetition": record["repetition"],
        "arrangement": "+".join(o["word"] for o in objects.values()), "left_object": record["left"],
        "right_object": record["right"], "left_shape": objects["left"]["shape"],
        "left_colour": objects["left"]["colour"], "right_shape": objects["right"]["shape"],
        "right_colour": objects["right"]["colour"], **inner, "action": record["action"], "verb": record["verb"],
        "side": record["side"], "speed": record["speed"], "description": record["description"],
        "alternatives": list(record["alternatives"]), "seed": record["seed"],
        **(record.get("randomisation") or {}),  # the drawn light, table, camera and objects (pipeline/sim/randomise.py)
    }

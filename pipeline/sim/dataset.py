"""Generate a whole dataset of episodes: plan patterns, record in parallel, resume, write the manifest.

Episode ``i`` is pattern ``i % P`` in repetition ``i // P`` (``P`` patterns), like the original
corpus's recordings. Attempt ``a`` of episode ``i`` draws from the seed
``SeedSequence([dataset.seed, i, a])``; an episode that fails the outcome check is re-drawn with
the next attempt. Episodes are independent, so the files do not depend on the number of workers
or on which episodes an earlier, interrupted run finished.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from itertools import permutations
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel

from pipeline import language, registry
from pipeline.config import DatasetConfig, SimulateConfig, fingerprint
from pipeline.engines import Engine, run_tasks
from pipeline.errors import PipelineError
from pipeline.files import atomic_text
from pipeline.formats.mcap_episode import EpisodeFileError, read_record, verify_episode, write_episode
from pipeline.interrupts import ignoring_ctrl_c
from pipeline.outcome import check_record
from pipeline.outputs import OutputRefused
from pipeline.schema import ActionSpec, all_actions
from pipeline.sim.objects import ObjectSpec
from pipeline.sim.recorder import EpisodeRecorder, EpisodeSpec
from pipeline.sim.scene import Arrangement

MANIFEST = "manifest.json"


class SimulationError(PipelineError):
    """An episode that could not be recorded (e.g. it kept failing its outcome check)."""

    exit_code = 1  # the recording failed, not the user's input


def episode_filename(index: int) -> str:
    """``episode_000042.mcap``."""
    return f"episode_{index:06d}.mcap"


def episode_seed(dataset_seed: int, episode_index: int, attempt: int) -> int:
    """The seed of one attempt at one episode (independent of every other episode)."""
    return int(np.random.SeedSequence([dataset_seed, episode_index, attempt]).generate_state(1)[0])


def group_arrangements(group: list[str]) -> list[tuple[str, str]]:
    """All ordered (left, right) pairs of different objects of a group, in the original corpus's order.

    For ``[red, green, blue]`` this is red+blue, green+red, blue+green, blue+red, red+green,
    green+blue, as in ``arrangements.txt``: block k pairs each object with the one k places
    before it, starting k - 1 places back, which extends to groups of any size.
    """
    n = len(group)
    pairs = []
    for k in range(1, n):
        for i in range(n):
            first = (i - (k - 1)) % n
            pairs.append((group[first], group[(first - k) % n]))
    return pairs


def group_rows(group: list[str], count: int) -> list[tuple[str, ...]]:
    """Every row of ``count`` different objects of a group, left to right: the original corpus's pairs for two
    (:func:`group_arrangements`), every ordered choice in ``itertools.permutations`` order for more."""
    return group_arrangements(group) if count == 2 else list(permutations(group, count))


def arrangements(config: DatasetConfig) -> list[Arrangement]:
    """The dataset's arrangements: explicit ones, or every group's rows, group by group."""
    if config.arrangements:
        rows = [tuple(a.split("+")) for a in config.arrangements]
    else:
        rows = [row for group in config.groups for row in group_rows(group, config.objects_per_scene)]
    make = lambda word: ObjectSpec.named(word, config.named_by, shape=config.shape, colour=config.colour)  # noqa: E731
    return [Arrangement(*(make(word) for word in row)) for row in rows]


def plan(name: str, config: DatasetConfig) -> list[EpisodeSpec]:
    """Every episode of the dataset, in episode-index order."""
    actions = all_actions(config.verbs, config.sides, config.speeds)
    patterns: list[tuple[Arrangement, ActionSpec]] = [
        (arr, action)
        for speed in config.speeds
        for arr in arrangements(config)
        for action in actions
        if action.speed == speed
    ]
    specs = []
    for repetition in range(config.repetitions):
        for pattern_index, (arr, action) in enumerate(patterns):
            target = arr.at(action.side)
            words = (action.verb, target.word, action.speed)
            specs.append(EpisodeSpec(
                dataset=name, episode_index=len(specs), pattern_index=pattern_index, repetition=repetition,
                named_by=config.named_by, arrangement=arr, action=action,
                description=language.description(*words), alternatives=tuple(language.alternatives(*words)),
                randomise=config.randomise,
            ))
    return specs


@dataclass(frozen=True)
class SimulationSummary:
    """What a run did: episodes recorded now vs kept from an earlier run, re-draws, frames."""

    recorded: int
    skipped: int
    redraws: int
    frames: int
    manifest: Path


ProgressFn = Callable[[dict[str, Any]], None]


def simulate_dataset(name: str, dataset: DatasetConfig, sim: SimulateConfig, out_dir: str | Path,
                     workers: int = 1, progress: ProgressFn | None = None, engine: Engine = "local",
                     address: str | None = None, overwrite: bool = False) -> SimulationSummary:
    """Record every episode of ``dataset`` into ``out_dir`` and write its ``manifest.json``.

    Finished episodes of an earlier run with the same config are kept (resume); a recording with
    other settings is refused unless ``overwrite`` (then its episodes are recorded over), and
    leftover temporary files are removed. ``engine`` / ``address``: where the episodes are recorded
    (``pipeline.engines``); the files are the same whatever runs them.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config_hash = dataset_hash(sim, dataset)
    check_settings(out, config_hash, overwrite)
    specs = plan(name, dataset)
    done = _reusable(out, specs, config_hash)
    todo = [s for s in specs if s.episode_index not in done]
    if todo:  # the folder is incomplete until the new manifest is written: never leave an old one
        (out / MANIFEST).unlink(missing_ok=True)
    results: dict[int, dict[str, Any]] = dict(done)
    for summary in done.values():
        progress and progress({**summary, "skipped": True})
    tasks = [(spec, dataset.seed, sim, config_hash, str(out / episode_filename(spec.episode_index))) for spec in todo]
    try:
        for summary in _run(tasks, workers, engine, address):
            results[summary["episode_index"]] = summary
            progress and progress({**summary, "skipped": False})
    except BaseException:  # the pool is shut down by now: a worker that died mid-episode (SIGTERM) left its .tmp
        with ignoring_ctrl_c():
            _remove_temporary(out)
        raise
    manifest = _write_manifest(out, name, dataset, sim, config_hash, [results[s.episode_index] for s in specs])
    return SimulationSummary(
        recorded=len(todo), skipped=len(done), redraws=sum(r["redraws"] for r in results.values()),
        frames=sum(r["num_frames"] for r in results.values()), manifest=manifest,
    )


def dataset_hash(sim: SimulateConfig, dataset: DatasetConfig) -> str:
    """The config hash of a recording: its settings, and the project's verbs, colours and shapes it uses (their
    URDF files' bytes included), so a changed motion or mesh is another recording; built-in words add nothing."""
    used = declared_entries(dataset)
    return fingerprint(sim, dataset, *([_Declared(entries=used)] if used else []))


def declared_entries(dataset: DatasetConfig) -> dict[str, dict[str, Any]]:
    """The project's own (not built-in) verbs, colours and shapes that ``dataset`` records."""
    parts = [language.object_parts(w, dataset.named_by, dataset.shape, dataset.colour) for w in dataset.object_words]
    colours, shapes = list(dict.fromkeys(c for c, _ in parts)), list(dict.fromkeys(s for _, s in parts))
    return registry.declared_used(dataset.verbs, colours, shapes)


class _Declared(BaseModel):
    entries: dict[str, dict[str, Any]]


def check_settings(out: Path, config_hash: str, overwrite: bool = False) -> None:
    """Refuse to record into a folder that holds a recording with other settings, unless ``overwrite``.

    The line says what would go: the recording's episodes, its seed and config hash."""
    if overwrite or not out.is_dir():
        return
    manifest = out / MANIFEST
    if manifest.is_file():
        try:
            found = json.loads(manifest.read_text())
            hash_, count, seed = found["config_hash"], found["num_episodes"], found["dataset_config"]["seed"]
        except (OSError, ValueError, KeyError, TypeError):
            raise OutputRefused(f"{out}: its manifest.json is not one of `pvae simulate` (damaged or another "
                                "program's); give --overwrite to delete the folder's episodes and record again, or "
                                "another --out") from None
        if hash_ != config_hash:
            raise OutputRefused(f"{out}: holds a finished recording with other settings ({count} episodes, seed "
                                f"{seed}, config hash {hash_}; these settings' is {config_hash}); give --overwrite to "
                                "delete it and record again, or another --out")
        return
    other = []
    for path in sorted(out.glob("episode_*.mcap")):
        try:
            if read_record(path).config_hash != config_hash:
                other.append(path.name)
        except EpisodeFileError:
            continue  # damaged: recorded again, as on any resume
    if other:
        raise OutputRefused(f"{out}: holds {len(other)} episode(s) of an unfinished recording with other settings "
                            f"(first {other[0]}); give --overwrite to delete them and record again, or another --out")


def _reusable(out: Path, specs: list[EpisodeSpec], config_hash: str) -> dict[int, dict[str, Any]]:
    """Summaries of finished episodes that match the plan; everything else of ours is removed."""
    _remove_temporary(out)
    planned = {episode_filename(s.episode_index): s for s in specs}
    done = {}
    for path in sorted(out.glob("episode_*.mcap")):
        spec = planned.get(path.name)
        try:  # every CRC checked: a damaged episode is recorded again, never kept
            record = verify_episode(path) if spec else None
        except EpisodeFileError:
            record = None
        if record and record.config_hash == config_hash and record.episode_index == spec.episode_index:
            done[spec.episode_index] = _summary(record, path.name)
        else:
            path.unlink()
    return done


def _remove_temporary(out: Path) -> None:
    """The temporary files of episodes and of the manifest that an ended run left: only ours."""
    for tmp in [*out.glob("episode_*.mcap.tmp"), *out.glob(f"{MANIFEST}.tmp")]:
        tmp.unlink(missing_ok=True)


def _run(tasks: list[tuple], workers: int, engine: Engine, address: str | None):
    """Yield episode summaries as they finish: in-process, or on an engine (pipeline/engines.py)."""
    if not tasks:
        return
    if engine == "local" and workers <= 1:
        with EpisodeRecorder(tasks[0][2], tasks[0][3]) as recorder:
            for task in tasks:
                yield _record_episode(recorder, *task)
        return
    yield from run_tasks(_worker_task, tasks, engine=engine, workers=workers, address=address, init=_init_worker,
                         initargs=(tasks[0][2], tasks[0][3]), describe=lambda task: f"episode {task[0].episode_index}")


_WORKER_RECORDER: EpisodeRecorder | None = None


def _init_worker(sim: SimulateConfig, config_hash: str) -> None:
    global _WORKER_RECORDER
    _WORKER_RECORDER = EpisodeRecorder(sim, config_hash)


def _worker_task(*task) -> dict[str, Any]:
    assert _WORKER_RECORDER is not None
    return _record_episode(_WORKER_RECORDER, *task)


def _record_episode(recorder: EpisodeRecorder, spec: EpisodeSpec, dataset_seed: int,
                    sim: SimulateConfig, config_hash: str, path: str) -> dict[str, Any]:
    """Record one episode, re-drawing until it passes its check, and write it atomically."""
    check = None
    for attempt in range(sim.check.max_redraws + 1):
        seed = episode_seed(dataset_seed, spec.episode_index, attempt)
        episode, check = recorder.record(spec, seed, attempt)
        if check.passed:
            write_episode(episode, path)
            return _summary(episode.record, Path(path).name)
    raise SimulationError(
        f"episode {spec.episode_index} ({spec.action.name} on {spec.arrangement.name}) failed its check "
        f"{sim.check.max_redraws + 1} times; last: target moved {check.target_displacement:.4f} m "
        f"(need >= {sim.check.min_displacement}), other object {check.other_displacement:.4f} m "
        f"(allowed <= {sim.check.max_other_displacement}). Check simulate.scene / simulate.trajectory."
    )


def _summary(record, filename: str) -> dict[str, Any]:
    return {
        "episode_index": record.episode_index, "file": filename, "pattern_index": record.pattern_index,
        "repetition": record.repetition, "arrangement": record.arrangement, "action": record.action,
        "description": record.description, "num_frames": record.num_frames, "seed": record.seed,
        "redraws": record.attempt, "target_displacement": record.target_displacement,
        "other_displacement": record.other_displacement,
    }


def _write_manifest(out: Path, name: str, dataset: DatasetConfig, sim: SimulateConfig, config_hash: str,
                    episodes: list[dict[str, Any]]) -> Path:
    manifest = {
        "dataset": name,
        "config_hash": config_hash,
        "named_by": dataset.named_by,
        "objects": dataset.object_words,
        "vocabulary": language.vocabulary(dataset.object_words, dataset.named_by, dataset.verbs),
        "num_episodes": len(episodes),
        "num_frames": sum(e["num_frames"] for e in episodes),
        "num_patterns": len({e["pattern_index"] for e in episodes}),
        "total_redraws": sum(e["redraws"] for e in episodes),
        "dataset_config": dataset.model_dump(mode="json"),
        **({"declared": used} if (used := declared_entries(dataset)) else {}),  # the project's words it records
        "check": check_record(sim.check),  # what the converter judges each frame's next.success by
        "episodes": episodes,
    }
    path = out / MANIFEST
    atomic_text(path, json.dumps(manifest, indent=1) + "\n")
    return path

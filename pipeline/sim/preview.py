"""PNG previews of a dataset's scene: a first frame and a strip of frames of one episode."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from pipeline.config import DatasetConfig, SimulateConfig
from pipeline.files import atomic_path
from pipeline.sim.dataset import SimulationError, episode_seed, plan
from pipeline.sim.recorder import EpisodeRecorder


def write_preview(name: str, dataset: DatasetConfig, sim: SimulateConfig, episode_index: int,
                  frames: int, out_dir: str | Path, scale: int = 3) -> list[Path]:
    """Simulate one episode (first draw) and write ``<name>_scene.png`` and ``<name>_strip.png``."""
    specs = plan(name, dataset)
    if not 0 <= episode_index < len(specs):
        raise SimulationError(f"episode {episode_index} is out of range: {name} has {len(specs)} episodes")
    spec = specs[episode_index]
    with EpisodeRecorder(sim) as recorder:
        episode, _ = recorder.record(spec, episode_seed(dataset.seed, episode_index, 0))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scene = _upscale(episode.images[0], scale)
    picks = np.linspace(0, episode.num_frames - 1, frames).round().astype(int)
    strip = np.concatenate([_pad(episode.images[t]) for t in picks], axis=1)
    paths = [out / f"{name}_scene.png", out / f"{name}_strip.png"]
    for path, image in zip(paths, (scene, _upscale(strip, 2)), strict=True):
        with atomic_path(path) as tmp:
            Image.fromarray(image).save(tmp, format="PNG")
    return paths


def write_grid(name: str, dataset: DatasetConfig, sim: SimulateConfig, count: int, out_dir: str | Path,
               columns: int = 4) -> Path:
    """The first frames of ``count`` episodes spread evenly over the dataset (first draws), tiled into
    ``<name>_grid.png``: how its scenes vary (their objects, and the randomisation where it has one)."""
    specs = plan(name, dataset)
    picks = np.linspace(0, len(specs) - 1, min(count, len(specs))).round().astype(int)
    with EpisodeRecorder(sim) as recorder:
        firsts = [_pad(recorder.first_frame(specs[i], episode_seed(dataset.seed, int(i), 0)), 4) for i in picks]
    blank = np.full_like(firsts[0], 255)
    firsts += [blank] * (-len(firsts) % columns)
    rows = [np.concatenate(firsts[i:i + columns], axis=1) for i in range(0, len(firsts), columns)]
    path = Path(out_dir) / f"{name}_grid.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Image.fromarray(_upscale(np.concatenate([_pad_below(r, 4) for r in rows], axis=0), 2)).save(tmp, format="PNG")
    return path


def _pad_below(image: np.ndarray, height: int) -> np.ndarray:
    return np.pad(image, ((0, height), (0, 0), (0, 0)), constant_values=255)


def _upscale(image: np.ndarray, factor: int) -> np.ndarray:
    return image.repeat(factor, axis=0).repeat(factor, axis=1)


def _pad(image: np.ndarray, width: int = 2) -> np.ndarray:
    return np.pad(image, ((0, 0), (0, width), (0, 0)), constant_values=255)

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


def _upscale(image: np.ndarray, factor: int) -> np.ndarray:
    return image.repeat(factor, axis=0).repeat(factor, axis=1)


def _pad(image: np.ndarray, width: int = 2) -> np.ndarray:
    return np.pad(image, ((0, 0), (0, width), (0, 0)), constant_values=255)

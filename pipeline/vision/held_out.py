"""What a CAE is measured on while it trains: frames of episodes it never trains on.

The last ``cae.held_out_repetitions`` repetitions of every pattern are held out of CAE training.
Every ``cae.validate_every`` steps the CAE is measured on them:

- ``held_out_loss``: the training loss (pixel cross-entropy) on their frames;
- ``object_error``: the mean squared error of the reconstruction on the objects' pixels alone (the
  simulator's masks of those frames, :mod:`pipeline.sim.masks`), where a CAE that spends its code on
  the arm shows it: the objects cover about 3 % of the image, so the whole image's loss barely moves
  when they blur;
- ``probe``: the left and right objects read from the first frame's features by a nearest-centroid
  classifier fitted on the training episodes and scored on the held-out ones (chance 1/6 or 1/3).

The step kept is the one of the lowest ``object_error`` (ties: fewer steps), and training stops once
``cae.patience`` measures in a row bring it no ``cae.min_improvement`` below the best: the same rule
and the same largest budget (``cae.iterations``) for both kinds of CAE.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline.config import SimulateConfig
from pipeline.errors import PipelineError
from pipeline.formats.lerobot import read_episodes
from pipeline.vision.frames import sampled_frames
from pipeline.vision.probe import nearest_centroid

MEASURES = ("held_out_loss", "object_error", "probe")
RULE = "object_error"  # the measure whose lowest value picks the step


class HeldOutError(PipelineError):
    """The held-out frames cannot be built (no recordings to take the masks from, no episode left to train on)."""


@dataclass
class HeldOut:
    """The held-out frames and their masks, and every episode's first frame for the probe."""

    images: torch.Tensor  # (F, 3, H, W) uint8: frames of the held-out episodes
    masks: torch.Tensor  # (F, 1, H, W) bool: the objects' pixels
    first: torch.Tensor  # (E, 3, H, W) uint8: the first frame of every episode, in episode order
    labels: dict[str, np.ndarray]  # side -> (E,) the object standing there
    held_out: np.ndarray  # (E,) bool: the episodes held out of training and measured on
    excluded: np.ndarray  # (E,) bool: the episodes neither trained nor measured on (a fold's test patterns)

    @property
    def training(self) -> set[int]:
        """The episodes the CAE trains on."""
        return set(np.flatnonzero(~self.held_out & ~self.excluded).tolist())


def held_out_episodes(episodes: list[dict], repetitions: int) -> np.ndarray:
    """(E,) bool: the episodes of each pattern's last ``repetitions`` repetitions."""
    last = max(e["repetition"] for e in episodes)
    held = np.array([e["repetition"] > last - repetitions for e in episodes])
    if repetitions and held.all():
        raise HeldOutError(f"cae.held_out_repetitions {repetitions}: the dataset has {last + 1} repetitions, "
                           "so no episode would be left to train on (set it lower; 0 holds none out)")
    return held


def load_held_out(dataset: str | Path, raw: str | Path, simulate: SimulateConfig, per_episode: int,
                  repetitions: int, excluded: set[int] = frozenset()) -> HeldOut:
    """The held-out frames of converted dataset ``dataset``, their masks rendered from the recordings in ``raw``;
    the ``excluded`` episodes (a fold's test patterns) are neither held out nor in the probe."""
    from pipeline.formats.mcap_episode import read_episode
    from pipeline.sim.dataset import episode_filename
    from pipeline.sim.masks import object_masks
    from pipeline.sim.recorder import EpisodeRecorder

    episodes = read_episodes(dataset)
    out = np.isin(np.arange(len(episodes)), sorted(excluded))
    held = held_out_episodes(episodes, repetitions) & ~out
    images, episode_index, frame_index = sampled_frames(dataset, per_episode, set(np.flatnonzero(held).tolist()))
    masks = np.zeros((len(images), *images.shape[2:]), bool)
    with EpisodeRecorder(simulate) as recorder:
        for e in np.unique(episode_index):
            path = Path(raw) / episode_filename(int(e))
            if not path.exists():
                raise HeldOutError(f"{path}: missing; the held-out masks are rendered from the recordings "
                                   "(run `pvae simulate` first)")
            rows = np.flatnonzero(episode_index == e)
            rendered, _ = object_masks(recorder, read_episode(path), frame_index[rows].tolist())
            masks[rows] = rendered > 0
    first, _, _ = sampled_frames(dataset, 1)
    labels = {side: np.array([e[f"{side}_object"] for e in episodes]) for side in ("left", "right")}
    return HeldOut(images, torch.from_numpy(masks)[:, None], first, labels, held, out)


@torch.no_grad()
def measure(model, held: HeldOut, batch: int = 256) -> dict[str, float]:
    """:data:`MEASURES` of ``model`` on ``held`` (the model is left in the mode it was in)."""
    training = model.training
    model.eval()
    loss = squared = pixels = 0.0
    for start in range(0, len(held.images), batch):
        x = held.images[start:start + batch].float().div_(255)
        mask = held.masks[start:start + batch]
        loss += float(model.loss(x)) * len(x)
        error = (model(x) - x).pow_(2) * mask
        squared += float(error.sum(dtype=torch.float64))
        pixels += float(mask.sum()) * x.shape[1]
    features = torch.cat([model.encode(held.first[s:s + batch].float().div_(255))
                          for s in range(0, len(held.first), batch)]).double().numpy()
    train, test = ~held.held_out & ~held.excluded, held.held_out
    probe = np.mean([(nearest_centroid(features[train], held.labels[side][train], features[test])
                      == held.labels[side][test]).mean() for side in ("left", "right")])
    model.train(training)
    return {"held_out_loss": round(loss / len(held.images), 6), "object_error": round(squared / max(pixels, 1), 6),
            "probe": round(float(probe), 4)}


def chosen(rows: list[dict]) -> dict:
    """The measured row the rule keeps: the lowest :data:`RULE`, ties to fewer steps."""
    return min(rows, key=lambda row: (row[RULE], row["step"]))


def exhausted(rows: list[dict], patience: int, min_improvement: float) -> bool:
    """Whether the last ``patience`` measures in a row each failed to bring :data:`RULE` ``min_improvement``
    (a share) below the best before them: training stops there (``patience`` 0: never)."""
    if not patience or len(rows) <= patience:
        return False
    best = min(row[RULE] for row in rows[:-patience])
    return all(row[RULE] > best * (1 - min_improvement) for row in rows[-patience:])

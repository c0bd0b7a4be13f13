"""One-off translations with a trained run: describe a recorded episode, or turn a typed command into motion.

``translate_text`` encodes any sentence (PVAE-BERT) or any sentence of the vocabulary (PVAE, PRAE)
into the latent, reads back what the model understood (the latent decoded to words), and
generates joints with the action decoder. The decoder is fed recorded vision, as in training: the
recording of the understood action in the requested scene when the dataset has one, else the
scene's first frame held still. The trajectory is as long as the understood speed implies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pipeline.learn.checkpoint import load_member, normaliser_of
from pipeline.learn.data import DataError, EpisodeSet, decode
from pipeline.learn.understanding import tokens


@dataclass
class Generated:
    """A command's translation into motion."""

    text: str
    understood: str  # the language latent decoded back to words
    scene: str
    vision_from: str  # which recording fed the decoder
    joints: np.ndarray  # (T, J) in the dataset's joint units (radians for simulated data)
    joint_names: list[str]
    episode_index: int | None  # the recording whose vision was used (and its ground-truth motion)


def describe_episode(weights, episodes: EpisodeSet, episode_index: int) -> tuple[str, list[str]]:
    """(generated description, the episode's 8 true alternatives) for one recorded episode."""
    model, sidecar = load_member(weights)
    normaliser = normaliser_of(sidecar)
    row = _row_of(episodes, episode_index)
    mask = episodes.mask[row:row + 1]
    vision = normaliser.vision(episodes.vision[sidecar["features"]][row:row + 1]) * mask[..., None]
    joints = normaliser.joints(episodes.joints[row:row + 1]) * mask[..., None]
    with torch.no_grad():
        mean, _ = model.encode_action(torch.from_numpy(vision)[None], torch.from_numpy(joints)[None],
                                      torch.from_numpy(mask)[None])
        words = model.language_decoder(mean).argmax(-1)[0, 0].numpy()
    return decode(words, sidecar["vocabulary"]), episodes.texts[row]


def translate_text(weights, text: str, episodes: EpisodeSet, scene: str, member: tuple | None = None) -> Generated:
    """Language→action for a typed command in scene ``left+right`` (or a row, ``a+b+c``); ``member``: the run's
    (model, sidecar) where they are loaded already (``load_member(weights)``)."""
    model, sidecar = member or load_member(weights)
    normaliser = normaliser_of(sidecar)
    scene_rows = [i for i, m in enumerate(episodes.meta) if m["arrangement"] == scene]
    if not scene_rows:
        scenes = sorted({m["arrangement"] for m in episodes.meta})
        raise DataError(f"--scene {scene!r}: not an arrangement of dataset '{episodes.dataset}' "
                        f"(its scenes: {', '.join(scenes)})")
    with torch.no_grad():
        mean, _ = model.language_encoder(tokens(model, [text], sidecar["vocabulary"]))
        understood = decode(model.language_decoder(mean).argmax(-1)[0, 0].numpy(), sidecar["vocabulary"])
        row, source = _vision_source(episodes, scene_rows, understood)
        steps = _length(understood, episodes)
        vision = normaliser.vision(episodes.vision[sidecar["features"]][row])
        if source == "first frame":
            vision = np.repeat(vision[:1], steps, 0)
        vision = vision[:steps]
        vision = np.pad(vision, ((0, steps - len(vision)), (0, 0)), mode="edge")  # hold the last frame
        first = torch.from_numpy(normaliser.joints(episodes.joints[row, :1]))[None]
        scaled = model.action_decoder(mean, torch.from_numpy(vision)[None, None], first)[0, 0].numpy()
    return Generated(text, understood, scene, source, normaliser.joints_back(scaled), episodes.joint_names,
                     int(episodes.episode_index[row]))


def _vision_source(episodes: EpisodeSet, scene_rows: list[int], understood: str) -> tuple[int, str]:
    """The scene's recording of the understood action (first repetition), else its first episode."""
    for row in scene_rows:
        if understood in episodes.texts[row]:
            return row, f"episode {int(episodes.episode_index[row])} ({episodes.meta[row]['action']})"
    return scene_rows[0], "first frame"


def _length(understood: str, episodes: EpisodeSet) -> int:
    """Time steps of the understood speed: the recorded length of episodes with that speed word."""
    words = understood.split()
    for texts, length in zip(episodes.texts, episodes.lengths, strict=True):
        if words and any(t.split()[-1] == words[-1] for t in texts):
            return int(length)
    return int(episodes.lengths.max())


def _row_of(episodes: EpisodeSet, episode_index: int) -> int:
    rows = np.flatnonzero(episodes.episode_index == episode_index)
    if not len(rows):
        raise DataError(f"--episode {episode_index}: not an episode of this experiment's data "
                        f"(episodes {int(episodes.episode_index.min())}..{int(episodes.episode_index.max())})")
    return int(rows[0])

"""Language→action in closed loop: a trained model drives the simulated arm from its own camera.

A robot does not have the recorded frames of a motion it has not made yet. Here the command is
encoded once; then at every step the environment's live frame (:mod:`pipeline.sim.env`) becomes the
model's visual features (through the run's CAE, as ``pvae cae extract`` computes them), the action
decoder takes one step from those features and its own previous output, and that output, mapped back
to radians, is the next joint target. The motion lasts the steps of the speed the model decodes from
the command itself; the arm then holds its last target for the recorder's settle time. The episode
succeeds when the recorder's check passes (the environment's termination) before then.

Scenes are drawn fresh: :func:`scene_seed` gives each test pattern a seed no recording used.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pipeline.formats.lerobot import ENV_KEY, IMAGE_KEY, STATE_KEY
from pipeline.learn.checkpoint import load_member, normaliser_of
from pipeline.learn.data import Normaliser, decode, encode
from pipeline.learn.evaluate import decoded_lengths
from pipeline.nets.pvae import PairedAutoencoders

CLOSED_LOOP_SEED = 20_261_224  # the namespace of the fresh scenes' seeds (the recordings draw from others)
Features = Callable[[dict[str, Any]], np.ndarray]  # an observation -> the model's visual features (D,)


def scene_seed(episode_index: int, draw: int = 0) -> int:
    """The seed of a fresh scene for test episode ``episode_index`` (its pattern's arrangement and action)."""
    return int(np.random.SeedSequence([CLOSED_LOOP_SEED, episode_index, draw]).generate_state(1)[0])


def cae_features(weights: str | Path) -> Features:
    """The features a CAE gives the live frame: what ``pvae cae extract`` gives a recorded one."""
    from pipeline.vision.train import load_cae

    cae = load_cae(weights)

    @torch.no_grad()
    def features(observation: dict[str, Any]) -> np.ndarray:
        image = torch.from_numpy(np.ascontiguousarray(observation[IMAGE_KEY])).permute(2, 0, 1)[None]
        return cae.encode(image.float() / 255)[0].numpy().astype(np.float32)

    return features


def pose_features(observation: dict[str, Any]) -> np.ndarray:
    """The object poses as features (what a model trained on ``observation.environment_state`` reads)."""
    return np.asarray(observation[ENV_KEY], np.float32)


@dataclass
class Driver:
    """One trained run, ready to drive: its model, normaliser and vocabulary, and how it sees a frame."""

    model: PairedAutoencoders
    normaliser: Normaliser
    vocabulary: list[str]
    lengths: dict[int, int]  # speed word (token id) -> the steps its training episodes last
    features: Features

    @classmethod
    def load(cls, weights: str | Path, features: Features, lengths: dict[int, int]) -> Driver:
        model, sidecar = load_member(weights)
        return cls(model, normaliser_of(sidecar), sidecar["vocabulary"], lengths, features)

    @torch.no_grad()
    def understand(self, text: str) -> tuple[torch.Tensor, str, int]:
        """The command's language latent (1, 1, latent), the words it decodes to, and the steps of their speed."""
        encoder = self.model.language_encoder
        tokens = encoder.tokenize([text]) if hasattr(encoder, "tokenize") else \
            torch.tensor([[encode(text, self.vocabulary, "the command")]])
        mean, _ = encoder(tokens)
        words = self.model.language_decoder(mean).argmax(-1)[0].numpy()
        steps = int(decoded_lengths(words, self.lengths, max(self.lengths.values()))[0])
        return mean, decode(words[0], self.vocabulary), steps

    def vision(self, observation: dict[str, Any]) -> torch.Tensor:
        return torch.from_numpy(self.normaliser.vision(self.features(observation)))[None, None]


@dataclass(frozen=True)
class Driven:
    """What one closed-loop episode did."""

    passed: bool
    understood: str
    steps: int  # the motion's steps, as the model decoded them
    target_displacement: float
    other_displacement: float
    joints: np.ndarray  # (steps, J) the targets sent, in radians


@torch.no_grad()
def drive(driver: Driver, env, text: str, seed: int, options: dict[str, Any]) -> Driven:
    """Reset ``env`` (seed, options: the arrangement and the action the check judges) and let ``driver`` carry
    out ``text`` in it, step by step from the live observations."""
    observation, info = env.reset(seed=seed, options=options)
    z, understood, steps = driver.understand(text)
    decoder = driver.model.action_decoder
    state = decoder.begin(z)
    joints = torch.from_numpy(driver.normaliser.joints(observation[STATE_KEY][None]))[None]  # the pose at the start
    sent, done = [], False
    for _ in range(1, steps):
        joints, state = decoder.step(driver.vision(observation), joints, state)
        target = driver.normaliser.joints_back(joints[0, 0].numpy())
        sent.append(target)
        observation, _, done, _, info = env.step(target)
        if done:
            break
    settle = round(env.unwrapped.config.physics.settle_s * env.unwrapped.config.physics.fps)
    for _ in range(settle if not done and sent else 0):  # the recorder's settle time, the last target held
        observation, _, done, _, info = env.step(sent[-1])
        if done:
            break
    return Driven(bool(info["is_success"]), understood, steps, round(float(info["target_displacement"]), 6),
                  round(float(info["other_displacement"]), 6), np.array(sent).reshape(-1, len(observation[STATE_KEY])))

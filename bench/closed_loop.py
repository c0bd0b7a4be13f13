"""Benchmark of the closed loop (``pvae execute``'s ``closed_loop``); prints ratios measured side by side in one run.

1. closed-loop steps/s in one process (each step: the environment's physics and camera frame, the CAE's
   forward pass on the frame, one action-decoder step) vs the recorder's frames/s (scene, IK, physics,
   rendering) on episodes of the same dataset                                      target >= 0.50
2. where a closed-loop step's time goes: the environment step, the CAE forward, the decoder step.

The weights are drawn at random (the default architectures of params.yaml): a forward pass costs the
same whatever its weights hold. Usage: python bench/closed_loop.py [--episodes 6]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from pipeline import kernels, language
from pipeline.config import load_params
from pipeline.learn.checkpoint import build_model
from pipeline.learn.closed_loop import Driver, cae_features, drive
from pipeline.learn.data import Normaliser
from pipeline.sim.dataset import episode_seed, plan
from pipeline.sim.env import TabletopEnv
from pipeline.sim.recorder import EpisodeRecorder
from pipeline.threads import set_threads
from pipeline.vision.train import model_config, save_cae

REPO = Path(__file__).resolve().parents[1]
seconds: dict[str, float] = defaultdict(float)


def timed(name: str, call: Callable) -> Callable:
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return call(*args, **kwargs)
        finally:
            seconds[name] += time.perf_counter() - start
    return wrapper


def recorder_fps(params, specs) -> float:
    frames, start = 0, time.perf_counter()
    with EpisodeRecorder(params.simulate) as recorder:
        for spec in specs:
            episode, _ = recorder.record(spec, episode_seed(params.dataset("colours").seed, spec.episode_index, 0))
            frames += episode.num_frames
    return frames / (time.perf_counter() - start)


def random_driver(params, folder: Path) -> Driver:
    """A PVAE of the study's architecture seeing through a channel-separated CAE, both of random weights."""
    from pipeline.learn.train import model_config as pvae_config
    from pipeline.vision.cae import CAE

    torch.manual_seed(0)
    cae_path = folder / "cae.safetensors"
    save_cae(CAE(model_config("channel_separated", params.cae)), cae_path, {})
    colours = params.dataset("colours")
    vocabulary = language.vocabulary(sorted({w for group in colours.groups for w in group}), "colour")
    config = pvae_config(params, len(vocabulary), 30)
    model = build_model(config, [True]).eval()
    joints, vision = np.full(5, -1.5), np.zeros(30)
    normaliser = Normaliser(joints, -joints, vision, vision + 1)
    return Driver(model, normaliser, vocabulary, {vocabulary.index("slowly"): 100, vocabulary.index("fast"): 50},
                  cae_features(cae_path))


def closed_loop_steps_per_second(params, driver: Driver, episodes: int) -> tuple[float, int]:
    env = TabletopEnv(params.simulate, named_by="colour", render_mode=None)
    env.step = timed("environment step (physics, camera)", env.step)
    features = driver.features
    driver.features = timed("CAE forward", features)
    decoder = driver.model.action_decoder
    decoder.step = timed("action decoder step", decoder.step)
    steps, start = 0, time.perf_counter()
    for seed in range(episodes):
        observation, _ = env.reset(seed=seed)
        drive(driver, env, str(observation["task"]), seed, {})
        steps += env.steps  # the environment's, settle steps included
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed, steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=6, help="episodes of each side")
    args = parser.parse_args()
    params = load_params(REPO / "params.yaml")
    set_threads(1)  # one simulator process a core, as pvae execute runs them
    kernels.install_products()
    specs = plan("colours", params.dataset("colours"))
    mixed = specs[: args.episodes // 2] + specs[72: 72 + args.episodes - args.episodes // 2]  # slow and fast
    recorded = recorder_fps(params, mixed)
    with tempfile.TemporaryDirectory() as tmp:
        driver = random_driver(params, Path(tmp))
        seconds.clear()
        closed, steps = closed_loop_steps_per_second(params, driver, args.episodes)
    print(f"recorder          : {recorded:8.1f} frames/s")
    print(f"closed loop       : {closed:8.1f} steps/s ({steps} steps, {args.episodes} episodes)")
    print(f"closed/recorder   : {closed / recorded:8.2f}   (target >= 0.50)")
    total = sum(seconds.values())
    for name, spent in seconds.items():
        print(f"  {name:<36}: {1000 * spent / steps:6.2f} ms/step ({100 * spent / total:4.1f} %)")


if __name__ == "__main__":
    main()

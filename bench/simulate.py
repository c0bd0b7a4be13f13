"""Benchmark of the simulate stage; prints ratios measured side by side in one run.

1. frames/s of the whole recorder (scene build, IK, physics, rendering, MCAP writing) vs the
   renderer alone (``getCameraImage`` at 160x120 in the same scene)      target >= 0.80
2. a dataset recorded with 2 workers vs 1 worker (wall time)              target >= 1.7x
3. the full ``colours`` dataset's time, extrapolated from the 2-worker rate (target <= 10 min),
   or measured with ``--full``.
4. the recorder with every part of the scene randomised (``RandomiseConfig.standard()``) vs without,
   on the same episodes                                                     target >= 0.90
5. pybullet's EGL renderer (Mesa's llvmpipe, software) vs TinyRenderer at the camera's size: frames/s,
   and whether it renders the same bytes again, in this process and in a second one.
6. the cost of an episode against the objects on the table (2, 3, 4 in a row; the same number of fast
   episodes each): seconds per episode and the ratio to two objects, and the episodes of a whole dataset
   of four colours at each count (one recording of every pattern).

Usage: python bench/simulate.py [--episodes 48] [--full]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from pipeline.config import DatasetConfig, RandomiseConfig, SimulateConfig, load_params
from pipeline.formats.mcap_episode import write_episode
from pipeline.sim.dataset import episode_seed, plan, simulate_dataset
from pipeline.sim.recorder import EpisodeRecorder
from pipeline.sim.scene import HeadCamera, build_scene

REPO = Path(__file__).resolve().parents[1]


def renderer_fps(sim: SimulateConfig, specs, frames: int, egl: bool = False) -> tuple[float, set[str]]:
    """getCameraImage alone, in the scene of the first episode: frames/s, and the sha256 of every frame rendered
    (one value when it renders the same bytes every time). ``egl``: pybullet's EGL renderer instead of TinyRenderer."""
    import hashlib
    from importlib.util import find_spec

    import numpy as np
    import pybullet as p

    client = p.connect(p.DIRECT)
    if egl:
        p.loadPlugin(find_spec("eglRenderer").origin, "_eglRendererPlugin", physicsClientId=client)
    scene = build_scene(client, specs[0].arrangement, sim.scene, np.random.default_rng(0), sim.physics.physics_hz)
    scene.robot.reset(np.array(sim.trajectory.home))
    camera = HeadCamera(scene, sim.camera)
    cam = sim.camera
    renderer = p.ER_BULLET_HARDWARE_OPENGL if egl else p.ER_TINY_RENDERER

    def render() -> bytes:
        rgba = p.getCameraImage(cam.width, cam.height, camera.view, camera.projection, shadow=int(cam.shadows),
                                renderer=renderer, flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=client,
                                **camera.light)[2]
        return np.asarray(rgba, np.uint8).tobytes()

    render()
    digests = set()
    start = time.perf_counter()
    for _ in range(frames):
        digests.add(hashlib.sha256(render()).hexdigest())
    elapsed = time.perf_counter() - start
    p.disconnect(client)
    return frames / elapsed, digests


def _egl_in_a_new_process(frames: int) -> set[str]:
    """The EGL renderer's frame digests, rendered by a second Python process (its own llvmpipe JIT)."""
    import json
    import subprocess
    import sys

    code = ("import json, sys; sys.path.insert(0, sys.argv[1]); from bench.simulate import _egl_digests; "
            "print(json.dumps(sorted(_egl_digests(int(sys.argv[2])))))")
    out = subprocess.run([sys.executable, "-c", code, str(REPO), str(frames)], capture_output=True, text=True,
                         check=True).stdout
    return set(json.loads(out.strip().splitlines()[-1]))


def _egl_digests(frames: int) -> set[str]:
    params = load_params(REPO / "params.yaml")
    return renderer_fps(params.simulate, plan("colours", params.dataset("colours")), frames, egl=True)[1]


def recorder_fps(sim: SimulateConfig, specs, seed: int, out: Path) -> float:
    """The whole recorder, writing MCAP files, in one process."""
    frames = 0
    start = time.perf_counter()
    with EpisodeRecorder(sim) as recorder:
        for spec in specs:
            episode, _ = recorder.record(spec, episode_seed(seed, spec.episode_index, 0))
            write_episode(episode, out / f"{spec.episode_index}.mcap")
            frames += episode.num_frames
    return frames / (time.perf_counter() - start)


def dataset_seconds(name: str, dataset: DatasetConfig, sim: SimulateConfig, workers: int) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        summary = simulate_dataset(name, dataset, sim, tmp, workers=workers)
        return time.perf_counter() - start, summary.frames


def per_object_count(sim: SimulateConfig, episodes: int = 12, rounds: int = 3) -> dict[int, tuple[float, int]]:
    """Objects in the row -> (seconds per episode of the whole recorder, the fastest of ``rounds`` taken in turn so
    that a busy neighbour weighs on every count alike; episodes in a dataset of four colours)."""
    plans = {count: plan("rows", DatasetConfig(groups=[["red", "green", "blue", "yellow"]], objects_per_scene=count,
                                               speeds=["fast"], repetitions=1)) for count in (2, 3, 4)}
    best = dict.fromkeys(plans, float("inf"))
    for _ in range(rounds):
        for count, specs in plans.items():
            with tempfile.TemporaryDirectory() as tmp:
                start = time.perf_counter()
                recorder_fps(sim, specs[:episodes], 0, Path(tmp))
                best[count] = min(best[count], (time.perf_counter() - start) / episodes)
    return {count: (best[count], len(specs)) for count, specs in plans.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=48, help="episodes in the worker comparison (multiple of 24)")
    parser.add_argument("--full", action="store_true", help="also record the whole colours dataset with 2 workers")
    args = parser.parse_args()
    params = load_params(REPO / "params.yaml")
    sim, colours = params.simulate, params.dataset("colours")
    specs = plan("colours", colours)

    mixed = specs[:6] + specs[72:78]  # 6 slow + 6 fast episodes of the first arrangement
    with tempfile.TemporaryDirectory() as tmp:
        rec = recorder_fps(sim, mixed, colours.seed, Path(tmp))
    ren = renderer_fps(sim, specs, 600)[0]
    print(f"renderer alone   : {ren:8.1f} frames/s")
    print(f"whole recorder   : {rec:8.1f} frames/s")
    print(f"recorder/renderer: {rec / ren:8.2f}   (target >= 0.80)")

    reps = max(1, args.episodes // 24)
    subset = colours.model_copy(update={"arrangements": ["red+blue", "green+red", "blue+green", "blue+red"], "speeds": ["fast"], "repetitions": reps})
    one, frames = dataset_seconds("bench", subset, sim, workers=1)
    two, _ = dataset_seconds("bench", subset, sim, workers=2)
    print(f"1 worker         : {one:8.1f} s for {frames} frames ({frames / one:.0f} frames/s)")
    print(f"2 workers        : {two:8.1f} s ({frames / two:.0f} frames/s)")
    print(f"speed-up 2 vs 1  : {one / two:8.2f}x  (target >= 1.7x)")

    total = sum(sim.trajectory.steps(s.action.speed) for s in specs)
    print(f"colours dataset  : {len(specs)} episodes, {total} frames; at the 2-worker rate "
          f"{total / (frames / two) / 60:.1f} min (target <= 10 min, re-draws excluded)")
    with tempfile.TemporaryDirectory() as tmp:
        plain = recorder_fps(sim, mixed, colours.seed, Path(tmp))
        varied = recorder_fps(sim, [replace(s, randomise=RandomiseConfig.standard()) for s in mixed], colours.seed,
                              Path(tmp))
    print(f"randomised       : {varied:8.1f} frames/s, without {plain:.1f} ({varied / plain:.2f}; target >= 0.90)")

    tiny, tiny_digests = renderer_fps(sim, specs, 300)
    egl, egl_digests = renderer_fps(sim, specs, 300, egl=True)
    again = _egl_in_a_new_process(20)
    print(f"EGL (llvmpipe)   : {egl:8.1f} frames/s, TinyRenderer {tiny:.1f} ({egl / tiny:.2f}x); the same bytes every "
          f"frame: EGL {len(egl_digests) == 1}, TinyRenderer {len(tiny_digests) == 1}; EGL in a second process: "
          f"{again == egl_digests}; EGL's image is TinyRenderer's: {egl_digests == tiny_digests}")
    rows = per_object_count(sim)
    for count, (seconds, total) in rows.items():
        print(f"{count} objects        : {seconds * 1000:8.0f} ms an episode ({seconds / rows[2][0]:.2f}x two's); "
              f"{total} episodes in a dataset of four colours")
    if args.full:
        seconds, _ = dataset_seconds("colours", colours, sim, workers=2)
        print(f"colours, measured: {seconds / 60:8.1f} min with 2 workers")


if __name__ == "__main__":
    main()

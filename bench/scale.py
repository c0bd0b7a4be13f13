"""Benchmark of the engines: recording throughput of the local pool against Ray, side by side in one run.

Rows, each recording the same episodes into a fresh folder (interleaved over ``--rounds``; the best
round counts, since on a shared machine noise only adds time):

1. local pool, 1 and 2 workers
2. Ray, a new local instance of 1 and 2 CPUs                       target: overhead <= 10 %
3. Ray, a simulated cluster of 2 nodes of 1 CPU on this machine     target: within 10 % of the local pool at 2

Two figures per row: episodes/s over the whole call (with the engine's start-up), and the steady
rate (episodes after the first, over the time since the first finished). The ratios printed are
each Ray row's to the local pool at the same CPU count. Every row's files are checked equal.

Run it on a quiet machine: Ray starts its workers at a lower scheduling priority (nice) than the
local pool's, so beside other load its rows lose more than the engine costs.

Usage: python bench/scale.py [--episodes 24] [--rounds 2]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from pipeline.config import DatasetConfig, SimulateConfig
from pipeline.sim.dataset import group_arrangements, simulate_dataset


def dataset(episodes: int) -> DatasetConfig:
    """About ``episodes`` fast episodes (a multiple of 6: the fast actions of each arrangement used)."""
    group = ["red", "green", "blue"]
    pairs = ["+".join(pair) for pair in group_arrangements(group)]
    arrangements = -(-episodes // 6)
    return DatasetConfig(named_by="colour", groups=[group], speeds=["fast"], seed=3,
                         arrangements=(pairs * arrangements)[:arrangements] if arrangements <= len(pairs) else None,
                         repetitions=max(1, -(-arrangements // len(pairs))))


def record(folder: Path, config: DatasetConfig, workers: int, engine: str, address: str | None) -> tuple[float, float]:
    """(episodes/s over the call, steady episodes/s after the first) for one recording into ``folder``."""
    shutil.rmtree(folder, ignore_errors=True)
    finished: list[float] = []
    start = time.perf_counter()
    summary = simulate_dataset("bench", config, SimulateConfig(), folder, workers=workers, engine=engine,
                               address=address, progress=lambda _: finished.append(time.perf_counter()))
    total = time.perf_counter() - start
    steady = (len(finished) - 1) / (finished[-1] - finished[0]) if len(finished) > 1 else float("nan")
    return summary.recorded / total, steady


def files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=24)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    from ray.cluster_utils import Cluster

    config = dataset(args.episodes)
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    rows = {"local, 1 worker": (1, "local", None), "local, 2 workers": (2, "local", None),
            "ray, local instance, 1 CPU": (1, "ray", None), "ray, local instance, 2 CPUs": (2, "ray", None),
            "ray, 2 nodes x 1 CPU": (2, "ray", cluster.address)}
    best = {label: (0.0, 0.0) for label in rows}
    reference = None
    with tempfile.TemporaryDirectory() as tmp:
        try:
            for _ in range(args.rounds):
                for label, (workers, engine, address) in rows.items():
                    folder = Path(tmp) / label.replace(" ", "_").replace(",", "")
                    total, steady = record(folder, config, workers, engine, address)
                    best[label] = (max(best[label][0], total), max(best[label][1], steady))
                    reference = reference or files(folder)
                    assert files(folder) == reference, f"{label}: other bytes than the local pool"
        finally:
            cluster.shutdown()
    episodes = len(reference) - 1  # the manifest
    print(f"{episodes} episodes per row, the best of {args.rounds} interleaved rounds; episodes/s over the call "
          "(with start-up) / steady after the first episode")
    for label, (total, steady) in best.items():
        print(f"  {label:30s} {total:6.2f} / {steady:6.2f}")
    for label, same in (("ray, local instance, 1 CPU", "local, 1 worker"), ("ray, local instance, 2 CPUs", "local, 2 workers"),
                        ("ray, 2 nodes x 1 CPU", "local, 2 workers")):
        print(f"  {label} / {same}: {best[label][0] / best[same][0]:.2f} over the call, "
              f"{best[label][1] / best[same][1]:.2f} steady   (target >= 0.90)")


if __name__ == "__main__":
    main()

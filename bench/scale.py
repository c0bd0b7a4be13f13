"""Benchmark of the engines: throughput of the local pool against Ray, side by side in one run.

Recording rows, each recording the same episodes into a fresh folder (interleaved over ``--rounds``;
the best round counts, since on a shared machine noise only adds time):

1. local pool, 1 and 2 workers
2. Ray, a new local instance of 1 and 2 CPUs                       target: overhead <= 10 %
3. Ray, a simulated cluster of 2 nodes of 1 CPU on this machine     target: within 10 % of the local pool at 2

Conversion rows, each converting the same ``--convert-episodes`` episodes (recorded once beforehand):
one pass with 2 local workers, then in shards of ``--shard-episodes`` on the local pool (2 workers),
a local Ray instance of 2 CPUs and the 2-node cluster, each with its merge.

Two figures per row: episodes/s over the whole call (with the engine's start-up, and the merge),
and the steady rate (episodes after the first episode or shard, over the time since it finished).
The ratios printed are each Ray row's to the local pool at the same CPU count. Every row's files
are checked equal.

Run it on a quiet machine: Ray starts its workers at a lower scheduling priority (nice) than the
local pool's, so beside other load its rows lose more than the engine costs.

Usage: python bench/scale.py [--episodes 24] [--convert-episodes 96] [--shard-episodes 8] [--rounds 2]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from pipeline.config import ConvertConfig, DatasetConfig, SimulateConfig
from pipeline.formats.convert import convert_dataset, convert_in_shards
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


def convert(raw: Path, folder: Path, shards: int, engine: str, address: str | None) -> tuple[float, float]:
    """(episodes/s over the call, steady episodes/s after the first episode or shard) for one conversion."""
    shutil.rmtree(folder, ignore_errors=True)
    finished: list[tuple[float, int]] = []
    start = time.perf_counter()
    if shards:
        summary = convert_in_shards(raw, folder, ConvertConfig(), shards, engine=engine, workers=2, address=address,
                                    on_shard=lambda s: finished.append((time.perf_counter(), s.episodes)))
    else:
        summary = convert_dataset(raw, folder, ConvertConfig(), workers=2,
                                  progress=lambda _: finished.append((time.perf_counter(), 1)))
    total = time.perf_counter() - start
    after_first = sum(n for _, n in finished[1:])
    steady = after_first / (finished[-1][0] - finished[0][0]) if len(finished) > 1 else float("nan")
    return summary.episodes / total, steady


def files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def report(title: str, best: dict[str, tuple[float, float]], pairs: list[tuple[str, str]]) -> None:
    print(title)
    for label, (total, steady) in best.items():
        print(f"  {label:34s} {total:6.2f} / {steady:6.2f}")
    for label, same in pairs:
        print(f"  {label} / {same}: {best[label][0] / best[same][0]:.2f} over the call, "
              f"{best[label][1] / best[same][1]:.2f} steady   (target >= 0.90)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=24)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--convert-episodes", type=int, default=96)
    parser.add_argument("--shard-episodes", type=int, default=8)
    args = parser.parse_args()
    from ray.cluster_utils import Cluster

    config = dataset(args.episodes)
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    rows = {"local, 1 worker": (1, "local", None), "local, 2 workers": (2, "local", None),
            "ray, local instance, 1 CPU": (1, "ray", None), "ray, local instance, 2 CPUs": (2, "ray", None),
            "ray, 2 nodes x 1 CPU": (2, "ray", cluster.address)}
    shards = -(-args.convert_episodes // args.shard_episodes)
    conversions = {"convert, one pass, 2 local workers": (0, "local", None),
                   f"convert, {shards} shards, local pool of 2": (shards, "local", None),
                   f"convert, {shards} shards, ray 2 CPUs": (shards, "ray", None),
                   f"convert, {shards} shards, ray 2 nodes": (shards, "ray", cluster.address)}
    best = {label: (0.0, 0.0) for label in [*rows, *conversions]}
    reference: dict[str, dict] = {}

    def measure(label: str, kind: str, call) -> None:
        """One row: its figures (the best so far kept), its files checked against the first row of its kind."""
        folder = Path(tmp) / label.replace(" ", "_").replace(",", "")
        total, steady = call(folder)
        best[label] = (max(best[label][0], total), max(best[label][1], steady))
        reference.setdefault(kind, files(folder))
        assert files(folder) == reference[kind], f"{label}: other bytes than the first {kind} row"

    with tempfile.TemporaryDirectory() as tmp:
        try:
            raw = Path(tmp) / "to-convert"
            simulate_dataset("bench", dataset(args.convert_episodes), SimulateConfig(), raw, workers=2)
            for _ in range(args.rounds):
                for label, (workers, engine, address) in rows.items():
                    measure(label, "recording", lambda f, w=workers, e=engine, a=address: record(f, config, w, e, a))
                for label, (count, engine, address) in conversions.items():
                    measure(label, "conversion", lambda f, c=count, e=engine, a=address: convert(raw, f, c, e, a))
        finally:
            cluster.shutdown()
    print(f"the best of {args.rounds} interleaved rounds; episodes/s over the call (with start-up) / steady "
          "after the first episode or shard")
    report(f"recording, {len(reference['recording']) - 1} episodes per row", {k: best[k] for k in rows},
           [("ray, local instance, 1 CPU", "local, 1 worker"), ("ray, local instance, 2 CPUs", "local, 2 workers"),
            ("ray, 2 nodes x 1 CPU", "local, 2 workers")])
    labels = list(conversions)
    report(f"conversion, {args.convert_episodes} episodes per row", {k: best[k] for k in conversions},
           [(labels[1], labels[0]), (labels[2], labels[1]), (labels[3], labels[1])])


if __name__ == "__main__":
    main()

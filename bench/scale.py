"""Benchmark of the engines: throughput of the local pool against Ray, side by side in one run.

Recording rows, each recording the same episodes into a fresh folder (interleaved over ``--rounds``;
the best round counts, since on a shared machine noise only adds time):

1. local pool, 1 and 2 workers
2. Ray, a new local instance of 1 and 2 CPUs                       target: overhead <= 10 %
3. Ray, a simulated cluster of 2 nodes of 1 CPU on this machine     target: within 10 % of the local pool at 2

Conversion rows, each converting the same ``--convert-episodes`` episodes (recorded once beforehand):
one pass with 2 local workers, then in shards of ``--shard-episodes`` on the local pool (2 workers),
a local Ray instance of 2 CPUs and the 2-node cluster, each with its merge.

Training rows, each training the same ``--train-groups`` groups (small PVAE / PRAE runs on recorded
poses, one run per group, ``train.threads: 1``): in this process one after another (``engine:
local``), as tasks on a local Ray instance of 1 and of 2 CPUs, and on the 2-node cluster; every
row's model files are checked equal (portable numerics).

Two figures per row: episodes (groups) /s over the whole call (with the engine's start-up, and the merge),
and the steady rate (episodes after the first episode or shard, over the time since it finished).
The ratios printed are each Ray row's to the local pool at the same CPU count. Every row's files
are checked equal.

Run it on a quiet machine: Ray starts its workers at a lower scheduling priority (nice) than the
local pool's, so beside other load its rows lose more than the engine costs.

Usage: python bench/scale.py [--episodes 24] [--convert-episodes 96] [--shard-episodes 8] [--train-groups 8]
       [--train-steps 60] [--rounds 2]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.learn.common: the small learning setup

from pipeline import numerics  # noqa: E402

numerics.apply("portable")  # before torch loads: the training rows compare bytes across engines

from pipeline.config import ConvertConfig, DatasetConfig, SimulateConfig  # noqa: E402
from pipeline.formats.convert import convert_dataset, convert_in_shards  # noqa: E402
from pipeline.sim.dataset import group_arrangements, simulate_dataset  # noqa: E402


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


def training_project(root: Path, raw: Path, groups: int, steps: int):
    """A project folder training ``groups`` groups of one run each (``groups`` / 2 folds x PVAE and PRAE) on the
    recorded poses of ``raw`` (converted once here); returns its workspace."""
    import yaml

    from pipeline import paths
    from pipeline.workspace import Workspace
    from tests.learn.common import DATASET, EXPERIMENT, FEATURES, raw_params, write_pose_features

    data = root / "data"
    convert_dataset(raw, paths.dataset(DATASET, data), ConvertConfig(), workers=2)
    write_pose_features(paths.dataset(DATASET, data), paths.features(DATASET, FEATURES, data))
    params = raw_params({"train.iterations": steps, "train.ensemble": False, "train.threads": 1,
                         "train.checkpoint_every": steps})
    params["experiments"][EXPERIMENT]["folds"] = max(2, groups // 2)
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    return Workspace(data=data, models=root / "models", reports=root / "reports", params_file=root / "params.yaml")


def train(ws, folder: Path, engine: str, address: str | None, workers: int) -> tuple[float, float]:
    """(groups/s over the call, steady groups/s after the first) for one training of every group into ``folder``."""
    from dataclasses import replace

    from pipeline.learn import stages
    from tests.learn.common import EXPERIMENT

    shutil.rmtree(folder, ignore_errors=True)
    finished: list[float] = []

    def on_group(label: str, steps: int):
        return lambda step, total, terms: step == total and finished.append(time.perf_counter())

    start = time.perf_counter()
    stages.train(replace(ws, models=folder), EXPERIMENT, on_group=on_group, engine=engine, address=address,
                 workers=workers)
    total = time.perf_counter() - start
    steady = (len(finished) - 1) / (finished[-1] - finished[0]) if len(finished) > 1 else float("nan")
    return len(finished) / total, steady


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
    parser.add_argument("--train-groups", type=int, default=8)
    parser.add_argument("--train-steps", type=int, default=60)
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
    trainings = {"train, here, one group after another": ("local", None, 1),
                 "train, ray local instance, 1 CPU": ("ray", None, 1),
                 "train, ray local instance, 2 CPUs": ("ray", None, 2),
                 "train, ray 2 nodes x 1 CPU": ("ray", cluster.address, 2)}
    best = {label: (0.0, 0.0) for label in [*rows, *conversions, *trainings]}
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
            project = training_project(Path(tmp) / "project", raw, args.train_groups, args.train_steps)
            for _ in range(args.rounds):
                for label, (engine, address, workers) in trainings.items():
                    measure(label, "training", lambda f, e=engine, a=address, w=workers: train(project, f, e, a, w))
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
    labels = list(trainings)
    report(f"training, {args.train_groups} groups of {args.train_steps} steps per row (groups/s)",
           {k: best[k] for k in trainings}, [(labels[1], labels[0]), (labels[3], labels[2])])


if __name__ == "__main__":
    main()

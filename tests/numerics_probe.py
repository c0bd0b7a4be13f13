"""Train each kind of the study's models, small, and print the digests of their bytes as one JSON line.

``python -m tests.numerics_probe <converted dataset> <work folder>``: a regular CAE (3 steps) and the
features it extracts, a PVAE + PRAE ensemble (2 folds, 12 steps) and PVAE-BERT (2 folds, 3 steps) on
the dataset's recorded poses. The numerics come from ``$PVAE_NUMERICS`` (portable unless set) and are
set up before torch loads, as a stage does; the thread count from ``$PVAE_THREADS`` (portable: 2, the
params' default; native: 0, one per core). tests/test_numerics.py runs this under other ISA caps, core
counts, compilers and Pythons and compares the digests.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

from pipeline import numerics

MODE = numerics.apply(os.environ.get("PVAE_NUMERICS", "portable"))  # before torch loads

import torch  # noqa: E402

from pipeline import paths  # noqa: E402
from pipeline.config import CAETrainConfig  # noqa: E402
from pipeline.learn.runs import load_experiment_data, plan_runs  # noqa: E402
from pipeline.learn.train import group_runs, train_group  # noqa: E402
from pipeline.vision.extract import extract_features  # noqa: E402
from pipeline.vision.train import train_cae  # noqa: E402
from tests.learn.common import DATASET, FEATURES, make_params, write_pose_features  # noqa: E402


def digest(files: list[Path]) -> str:
    """sha256 of the files' bytes, in the order given (first 16 hex digits)."""
    h = hashlib.sha256()
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _models(experiment: str, data: Path, models: Path, threads: int, overrides: dict) -> str:
    params = make_params({"train.threads": threads, "numerics": MODE, **overrides})
    episodes = load_experiment_data(params, experiment, data)
    weights = [w for group in group_runs(plan_runs(params, experiment, episodes), True)
               for w in train_group(group, episodes, params, models).weights]
    return digest(sorted(weights))


def probe(dataset: Path, work: Path) -> dict[str, str]:
    threads = int(os.environ.get("PVAE_THREADS", "2" if MODE == "portable" else "0"))
    cae = work / "cae" / "regular.safetensors"
    train_cae(dataset, "regular", CAETrainConfig(iterations=3, batch_size=20, threads=threads, seed=0), cae,
              work / "cae" / "loss.csv", work / "cae" / "reconstructions.png")
    features = work / "features.parquet"
    extract_features(dataset, cae, features, batch=32, threads=threads)
    data = work / "data"
    (data / "lerobot").mkdir(parents=True)
    (data / "lerobot" / DATASET).symlink_to(dataset.resolve(), target_is_directory=True)
    write_pose_features(dataset, paths.features(DATASET, FEATURES, data))
    return {"cae": digest([cae]), "features": digest([features]),
            "pvae": _models("learn", data, work / "models", threads, {"train.iterations": 12}),
            "pvae-bert": _models("bert", data, work / "models", threads, {"train.iterations": 3}),
            "numerics": MODE, "threads": str(torch.get_num_threads()),
            "cpu_capability": torch.backends.cpu.get_cpu_capability()}


if __name__ == "__main__":
    print(json.dumps(probe(Path(sys.argv[1]), Path(sys.argv[2]))))

"""What portable numerics cost: seconds per training step of each model kind, portable against native.

Rows: the regular and the channel-separated CAE (a batch of 100 frames of 120 x 160), a PVAE ensemble of
4 members (the study's sizes, 100 episodes of 100 / 50 steps) and PVAE-BERT (one model, the same batch),
each a whole Adam step on the params' thread count (2). The numerics are fixed before torch loads, so
each mode runs in its own fresh processes; the two take turns over ``--rounds`` (a busy spell of the
shared machine then falls on both alike) and each row's fastest step counts.      target: portable <= 1.15x

Usage: python bench/numerics.py [--rounds 3] [--steps 5]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
THREADS = 2  # the params' default (cae.threads, train.threads)


def cae_step(kind: str):
    import torch

    from pipeline.config import CAETrainConfig
    from pipeline.vision.cae import CAE
    from pipeline.vision.train import model_config

    torch.manual_seed(0)
    model = CAE(model_config(kind, CAETrainConfig()))
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    frames = torch.rand(100, 3, 120, 160, generator=torch.Generator().manual_seed(0))

    def step():
        optimiser.zero_grad(set_to_none=True)
        model.backward(frames)
        optimiser.step()
    return step


def worker(mode: str, steps: int) -> dict[str, float]:
    """Seconds per step of each row under ``mode`` (this process's numerics, set before torch loads)."""
    from pipeline import numerics

    numerics.apply(mode)
    sys.path.insert(0, str(HERE))
    from train import B, ours_step, seconds_per_step  # bench/train.py: the PVAE bench batch and step

    from pipeline import kernels
    from pipeline.config import load_params
    from pipeline.nets.bert import BertLanguageEncoder
    from pipeline.nets.pvae import PVAEConfig
    from pipeline.threads import set_threads

    set_threads(THREADS)
    kernels.install_products()  # as every stage does (portable: the products in a fixed order; native: nothing)
    config = PVAEConfig(**load_params(HERE.parent / "params.yaml").model.model_dump())
    bert = BertLanguageEncoder()
    bert_input = bert.tokenize(["push red slowly", "move-up scarlet unhurriedly"] * (B // 2))
    rows = {"regular CAE": cae_step("regular"), "channel-separated CAE": cae_step("channel_separated"),
            "PVAE, ensemble of 4 (per model)": ours_step(4, True, None, None, config),
            "PVAE-BERT": ours_step(1, True, bert, bert_input, config)}
    per_model = {"PVAE, ensemble of 4 (per model)": 4}
    return {label: seconds_per_step(step, steps) / per_model.get(label, 1) for label, step in rows.items()}


def run(mode: str, steps: int) -> dict[str, float]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ATEN_", "ONEDNN_", "MKL_", "OMP_DYNAMIC"))}
    done = subprocess.run([sys.executable, __file__, "--worker", mode, "--steps", str(steps)], env=env,
                          cwd=HERE.parent, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--worker", choices=["portable", "native"], help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker, args.steps)))
        return
    best: dict[str, dict[str, float]] = {"portable": {}, "native": {}}
    for _ in range(args.rounds):
        for mode in best:
            for label, seconds in run(mode, args.steps).items():
                best[mode][label] = min(best[mode].get(label, float("inf")), seconds)
    print(f"seconds per training step on {THREADS} threads, the fastest of {args.steps} steps in the fastest of "
          f"{args.rounds} alternating rounds of fresh processes")
    print(f"{'model':34s} {'portable':>9s} {'native':>9s} {'portable / native':>18s}")
    for label, native in best["native"].items():
        portable = best["portable"][label]
        print(f"{label:34s} {portable:9.4f} {native:9.4f} {portable / native:17.2f}x", flush=True)


if __name__ == "__main__":
    main()

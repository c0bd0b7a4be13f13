"""Benchmark of the CAEs; prints ratios measured side by side in one run.

1. training frames/s of our channel-separated CAE (three branches in one pass) vs three separate
   per-channel models trained one after the other, written the plain way the reference is
   (contiguous tensors, sigmoid + BCE, out-of-place ReLU)                    target >= 2x
2. the same three per-channel models with our layer code, one after the other (how much of the
   gain is the one pass, how much the layer code)
3. feature extraction frames/s of both CAE kinds

Random frames of the real size (the speed does not depend on content). Usage:
python bench/cae.py [--steps 5] [--batch 200]
"""

from __future__ import annotations

import argparse
import time

import torch
from torch import nn
from torch.nn import functional as F

from pipeline.vision.cae import ChannelSeparatedCAE, ConvAutoencoder, RegularCAE


class ReferenceStyleCAE(nn.Module):
    """The Table 1 per-channel autoencoder written plainly, as the reference implementation does."""

    def __init__(self) -> None:
        super().__init__()
        self.encoder = nn.Sequential(
            nn.Conv2d(1, 8, 4, 2, 1), nn.ReLU(), nn.Conv2d(8, 16, 4, 2, 1), nn.ReLU(),
            nn.Conv2d(16, 32, 4, 2, 1), nn.ReLU(), nn.Conv2d(32, 64, 8, 5, 2), nn.ReLU(), nn.Flatten(),
            nn.Linear(768, 384), nn.Linear(384, 192), nn.Linear(192, 10))
        self.decoder_fc = nn.Sequential(nn.Linear(10, 192), nn.Linear(192, 384))
        self.decoder = nn.Sequential(
            nn.ConvTranspose2d(32, 32, 8, 5, 2, output_padding=1), nn.ReLU(), nn.ConvTranspose2d(32, 16, 4, 2, 1),
            nn.ReLU(), nn.ConvTranspose2d(16, 8, 4, 2, 1), nn.ReLU(), nn.ConvTranspose2d(8, 1, 4, 2, 1), nn.Sigmoid())

    def loss(self, x: torch.Tensor) -> torch.Tensor:
        z = self.decoder_fc(self.encoder(x)).reshape(len(x), 32, 3, 4)
        return F.binary_cross_entropy(self.decoder(z), x)


def train_seconds(models_and_inputs, steps: int) -> float:
    """Seconds to train each (model, input) pair for ``steps`` Adam steps, one model after the other."""
    total = 0.0
    for model, make_input in models_and_inputs:
        optimiser = torch.optim.Adam(model.parameters(), 1e-3)
        for step in range(steps + 1):  # the first step warms up and is not timed
            x = make_input()
            start = time.perf_counter()
            optimiser.zero_grad()
            if hasattr(model, "backward"):  # our CAE back-propagates branch by branch
                model.backward(x)
            else:
                model.loss(x).backward()
            optimiser.step()
            total += 0 if step == 0 else time.perf_counter() - start
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--batch", type=int, default=200)
    args = parser.parse_args()
    torch.manual_seed(0)
    frames = torch.randint(0, 256, (args.batch, 3, 120, 160), dtype=torch.uint8)
    rgb = lambda: frames.float() / 255  # noqa: E731
    channel = lambda c: (lambda: frames[:, c: c + 1].float() / 255)  # noqa: E731
    n = args.steps * args.batch

    ours = train_seconds([(ChannelSeparatedCAE(), rgb)], args.steps)
    reference = train_seconds([(ReferenceStyleCAE(), channel(c)) for c in range(3)], args.steps)
    ours_sequential = train_seconds(
        [(ConvAutoencoder(1, 10).to(memory_format=torch.channels_last),
          (lambda c=c: channel(c)().contiguous(memory_format=torch.channels_last))) for c in range(3)], args.steps)
    regular = train_seconds([(RegularCAE(), rgb)], args.steps)
    print(f"training, batch {args.batch}, {args.steps} steps, frames/s (a frame = all 3 channels):")
    print(f"  channel-separated CAE, one pass          : {n / ours:7.0f}")
    print(f"  3 per-channel models one after the other : {n / reference:7.0f}   (the reference's way)")
    print(f"  3 of our branches one after the other    : {n / ours_sequential:7.0f}")
    print(f"  regular CAE                              : {n / regular:7.0f}")
    print(f"  speed-up vs the reference's way          : {reference / ours:7.2f}x  (target >= 2x)")
    print(f"  reference's way, s per batch-{args.batch} step per channel: {reference / args.steps / 3:.3f}")
    with torch.no_grad():
        for name, model in (("channel-separated", ChannelSeparatedCAE().eval()), ("regular", RegularCAE().eval())):
            batch = frames[:256] if len(frames) >= 256 else frames
            model.encode(batch.float() / 255)
            start = time.perf_counter()
            for _ in range(args.steps):
                model.encode(batch.float() / 255)
            print(f"extraction, {name:17s}: {args.steps * len(batch) / (time.perf_counter() - start):7.0f} frames/s")


if __name__ == "__main__":
    main()

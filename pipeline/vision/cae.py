"""Convolutional autoencoders of the paper's Table 1: the regular CAE and the channel-separated one.

The layer plan of one autoencoder over C input channels::

    input  C x 120 x 160
    conv   8, 16, 32   4x4 stride 2 pad 1, ReLU -> 32 x 15 x 20
    conv   64          8x8 stride 5 pad 2, ReLU -> 64 x 3 x 4 = 768
    fc     768 -> 384 -> 192 -> bottleneck (linear)         <- features (FC 3)
    fc     bottleneck -> 192 -> 384 (linear), reshape 32 x 3 x 4
    deconv 32          8x8 stride 5 pad 2 output pad 1, ReLU -> 32 x 15 x 20
    deconv 16, 8       4x4 stride 2 pad 1, ReLU
    deconv C           4x4 stride 2 pad 1, sigmoid  -> C x 120 x 160

- ``RegularCAE``: one autoencoder over all three channels, a 30-feature bottleneck (a param; the
  paper does not state it).
- ``ChannelSeparatedCAE``: three independent single-channel autoencoders (R, G, B; no shared
  weights), 10 features each, concatenated to 30 in R, G, B order. They train in one pass (one
  batch, one optimiser step); on CPUs, oneDNN runs three small convolutions faster than one grouped
  convolution (measured in ``bench/cae.py``), so each branch runs its own layers, and back-propagates
  on its own (:meth:`CAE.backward`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F

from pipeline.vision.kinds import KINDS, CaeError, normalise_kind  # noqa: F401 - re-exported

IMAGE_SHAPE = (120, 160)
CONV_WIDTHS = (8, 16, 32, 64)
FC_WIDTHS = (768, 384, 192)
DECODER_SEED_SHAPE = (32, 3, 4)  # the FC output (384) reshaped before the deconvolutions
@dataclass(frozen=True)
class CAEConfig:
    """The architecture of one CAE kind."""

    kind: str  # "regular" or "channel_separated"
    bottleneck: int  # features of the whole model (regular) or of each branch (channel-separated)

    @property
    def features(self) -> int:
        """Features per frame."""
        return self.bottleneck * (3 if self.kind == "channel_separated" else 1)

    def to_dict(self) -> dict:
        """A JSON-ready dict."""
        return asdict(self)


class _ChannelsLastReLUFunction(torch.autograd.Function):
    """ReLU whose backward brings the incoming gradient to the output's channels-last layout first.

    oneDNN's convolution backward can hand back an NCHW gradient for a channels-last activation;
    PyTorch's ReLU backward on such a mixed pair is about 8x slower than on matching layouts.
    """

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        out = torch.relu(x)
        ctx.save_for_backward(out)
        return out

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (out,) = ctx.saved_tensors
        if out.dim() == 4 and out.is_contiguous(memory_format=torch.channels_last):
            grad = grad.contiguous(memory_format=torch.channels_last)
        return torch.ops.aten.threshold_backward(grad, out, 0)


class ChannelsLastReLU(nn.Module):
    """``nn.ReLU`` with a layout-matched backward (same values, faster on CPU)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _ChannelsLastReLUFunction.apply(x)


class ConvAutoencoder(nn.Module):
    """One autoencoder of the Table 1 plan over ``channels`` input channels."""

    def __init__(self, channels: int, bottleneck: int) -> None:
        super().__init__()
        widths = [channels, *CONV_WIDTHS]
        layers: list[nn.Module] = []
        for i, (a, b) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
            kernel, stride, pad = (8, 5, 2) if i == 3 else (4, 2, 1)
            layers += [nn.Conv2d(a, b, kernel, stride, pad), ChannelsLastReLU()]
        self.encoder_conv = nn.Sequential(*layers)
        self.encoder_fc = nn.Sequential(nn.Linear(768, 384), nn.Linear(384, 192), nn.Linear(192, bottleneck))
        self.decoder_fc = nn.Sequential(nn.Linear(bottleneck, 192), nn.Linear(192, 384))
        self.decoder_conv = nn.Sequential(
            nn.ConvTranspose2d(32, 32, 8, 5, 2, output_padding=1), ChannelsLastReLU(),
            nn.ConvTranspose2d(32, 16, 4, 2, 1), ChannelsLastReLU(),
            nn.ConvTranspose2d(16, 8, 4, 2, 1), ChannelsLastReLU(),
            nn.ConvTranspose2d(8, channels, 4, 2, 1),  # logits; sigmoid in forward / the loss
        )

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """Bottleneck features (B, bottleneck) of images (B, C, 120, 160) in [0, 1]."""
        return self.encoder_fc(self.encoder_conv(images).flatten(1))

    def decode_logits(self, features: torch.Tensor) -> torch.Tensor:
        """Pre-sigmoid reconstructions (B, C, 120, 160)."""
        seed = self.decoder_fc(features).reshape(len(features), *DECODER_SEED_SHAPE)
        return self.decoder_conv(seed.contiguous(memory_format=torch.channels_last))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.decode_logits(self.encode(images)))

    def loss(self, images: torch.Tensor) -> torch.Tensor:
        """Binary cross-entropy of the reconstruction, averaged over pixels and channels."""
        return F.binary_cross_entropy_with_logits(self.decode_logits(self.encode(images)), images)


class CAE(nn.Module):
    """A CAE of either kind, reading RGB images (B, 3, 120, 160) in [0, 1]."""

    def __init__(self, config: CAEConfig) -> None:
        super().__init__()
        self.config = config
        channels, branches = (1, 3) if config.kind == "channel_separated" else (3, 1)
        self.branches = nn.ModuleList(ConvAutoencoder(channels, config.bottleneck) for _ in range(branches))
        self.to(memory_format=torch.channels_last)  # about 1.3x faster convolutions on CPU

    def _split(self, images: torch.Tensor) -> list[torch.Tensor]:
        if len(self.branches) == 1:
            return [images.contiguous(memory_format=torch.channels_last)]
        # Slice channels from the planar (NCHW) batch: each slice is one dense plane per image.
        return [images[:, c: c + 1].contiguous(memory_format=torch.channels_last) for c in range(3)]

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """Features (B, 30): the bottleneck, or the branches' bottlenecks in R, G, B order."""
        return torch.cat([branch.encode(x) for branch, x in zip(self.branches, self._split(images), strict=True)], 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return torch.cat([branch(x) for branch, x in zip(self.branches, self._split(images), strict=True)], 1)

    def loss(self, images: torch.Tensor) -> torch.Tensor:
        """BCE per branch (mean over its pixels), summed over branches.

        Summing the branches' own mean losses gives each branch exactly the gradient of a separate
        single-channel model trained on that channel.
        """
        return sum(branch.loss(x) for branch, x in zip(self.branches, self._split(images), strict=True))

    def backward(self, images: torch.Tensor) -> float:
        """Accumulate the gradients of :meth:`loss` branch by branch; returns the loss.

        The branches share no parameter, so back-propagating each branch's loss on its own gives
        the same gradients as one backward of the sum, while only one branch's activations are
        alive at a time (faster on CPU: they stay in cache).
        """
        total = 0.0
        for branch, x in zip(self.branches, self._split(images), strict=True):
            loss = branch.loss(x)
            loss.backward()
            total += loss.item()
        return total


def ChannelSeparatedCAE(bottleneck: int = 10) -> CAE:  # noqa: N802 - a named model family
    """Three independent single-channel autoencoders (R, G, B), ``bottleneck`` features each."""
    return CAE(CAEConfig("channel_separated", bottleneck))


def RegularCAE(bottleneck: int = 30) -> CAE:  # noqa: N802
    """One autoencoder over all three channels."""
    return CAE(CAEConfig("regular", bottleneck))



"""Losses of PRAE / PVAE: masked reconstruction, cross-entropy, KL divergence and the binding loss.

Every loss reduces the batch and feature axes and keeps any leading axes, so an ensemble of E
models (tensors (E, B, ...)) gets one value per member, (E,).
"""

from __future__ import annotations

import torch
from torch.nn import functional as F


def masked_mse(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over valid time steps only; (..., B, T, D) tensors, (..., B, T) mask."""
    weights = mask.unsqueeze(-1).to(prediction.dtype)
    squared = ((prediction - target) ** 2 * weights).sum((-3, -2, -1))
    return squared / (weights.sum((-3, -2, -1)) * prediction.shape[-1])


def cross_entropy(logits: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Mean token cross-entropy; (..., B, L, V) logits, (..., B, L) target indices."""
    per_token = F.cross_entropy(logits.flatten(0, -2), targets.flatten(), reduction="none")
    return per_token.view(targets.shape).mean((-2, -1))


def kl_divergence(mean: torch.Tensor, log_variance: torch.Tensor) -> torch.Tensor:
    """KL(N(mean, exp(log_variance)) || N(0, 1)), summed over latent units, averaged over the batch."""
    return 0.5 * (mean.pow(2) + log_variance.exp() - 1 - log_variance).sum(-1).mean(-1)


def binding_loss(language: torch.Tensor, action: torch.Tensor, margin: float = 1.0) -> torch.Tensor:
    """The paired distance plus hinge terms that push every unpaired description / action further.

    For a batch of paired latent means (..., B, Z): L = mean_i d(l_i, a_i) + mean over i != j of
    max(0, margin + d(l_i, a_i) - d(l_i, a_j)) + max(0, margin + d(l_i, a_i) - d(l_j, a_i)),
    with Euclidean d.
    """
    distances = torch.cdist(language, action)  # d(l_i, a_j)
    paired = distances.diagonal(dim1=-2, dim2=-1)
    batch = language.shape[-2]
    if batch < 2:
        return paired.mean(-1)
    off = ~torch.eye(batch, dtype=torch.bool, device=language.device)
    pairs = batch * (batch - 1)
    push_action = (torch.relu(margin + paired.unsqueeze(-1) - distances) * off).sum((-2, -1)) / pairs
    push_language = (torch.relu(margin + paired.unsqueeze(-2) - distances) * off).sum((-2, -1)) / pairs
    return paired.mean(-1) + push_action + push_language

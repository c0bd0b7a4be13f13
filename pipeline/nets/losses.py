"""Losses of PRAE / PVAE: masked reconstruction, KL divergence and the binding loss."""

from __future__ import annotations

import torch


def masked_mse(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over valid time steps only; (B, T, D) tensors, (B, T) mask."""
    weights = mask.unsqueeze(-1).to(prediction.dtype)
    return ((prediction - target) ** 2 * weights).sum() / (weights.sum() * prediction.shape[-1])


def kl_divergence(mean: torch.Tensor, log_variance: torch.Tensor) -> torch.Tensor:
    """KL(N(mean, exp(log_variance)) || N(0, 1)), summed over latent units, averaged over the batch."""
    return 0.5 * (mean.pow(2) + log_variance.exp() - 1 - log_variance).sum(-1).mean()


def binding_loss(language: torch.Tensor, action: torch.Tensor, margin: float = 1.0) -> torch.Tensor:
    """The paired distance plus hinge terms that push every unpaired description / action further.

    For a batch of paired latent means (B, Z): L = mean_i d(l_i, a_i) + mean over i != j of
    max(0, margin + d(l_i, a_i) - d(l_i, a_j)) + max(0, margin + d(l_i, a_i) - d(l_j, a_i)),
    with Euclidean d.
    """
    distances = torch.cdist(language, action)  # d(l_i, a_j)
    paired = distances.diagonal()
    off = ~torch.eye(len(language), dtype=torch.bool, device=language.device)
    push_action = torch.relu(margin + paired.unsqueeze(1) - distances)[off]  # wrong action for description i
    push_language = torch.relu(margin + paired.unsqueeze(0) - distances)[off]  # wrong description for action j
    if off.any():
        return paired.mean() + push_action.mean() + push_language.mean()
    return paired.mean()

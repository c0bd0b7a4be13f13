"""PRAE and PVAE: a language autoencoder and an action autoencoder bound in latent space.

Sizes follow the study (shared/REFERENCE.md): LSTM 100 units (language: 1 layer, action: 2),
latent 50, noise std 0.1, tanh joint output. The language decoder starts from the latent through
a linear map to its initial (h, c) and is fed BOS, then its own previous prediction; the action
decoder is fed the recorded vision at step t and its own previous joints (the first is the true
first pose). PRAE is the deterministic variant: no sampling, no KL term.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from pipeline.nets.losses import binding_loss, kl_divergence, masked_mse
from pipeline.nets.peephole import PeepholeLSTM


@dataclass(frozen=True)
class PVAEConfig:
    """Sizes and loss weights of PRAE / PVAE."""

    vocabulary: int = 23
    words: int = 5  # BOS, verb, object, speed, EOS
    vision: int = 30
    joints: int = 5
    hidden: int = 100
    action_layers: int = 2
    latent: int = 50
    noise_std: float = 0.1
    forget_bias: float = 0.8
    variational: bool = True  # False: PRAE
    alpha: float = 1.0  # language reconstruction
    beta: float = 1.0  # action reconstruction
    gamma: float = 2.0  # binding
    kl_weight: float = 1.0
    margin: float = 1.0


class Encoder(nn.Module):
    """A peephole LSTM over a sequence, then linear maps of its final state to a mean and log-variance."""

    def __init__(self, inputs: int, config: PVAEConfig, layers: int) -> None:
        super().__init__()
        self.lstm = PeepholeLSTM(inputs, config.hidden, layers, config.forget_bias)
        self.mean = nn.Linear(config.hidden, config.latent)
        self.log_variance = nn.Linear(config.hidden, config.latent)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        _, state = self.lstm(x, mask)
        h = state[-1][0]
        return self.mean(h), self.log_variance(h)


class LanguageDecoder(nn.Module):
    """Generates the words after BOS from a latent vector, feeding back its own predictions."""

    def __init__(self, config: PVAEConfig) -> None:
        super().__init__()
        self.config = config
        self.init = nn.Linear(config.latent, 2 * config.hidden)
        self.lstm = PeepholeLSTM(config.vocabulary, config.hidden, 1, config.forget_bias)
        self.out = nn.Linear(config.hidden, config.vocabulary)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """Logits (B, words - 1, vocabulary) of verb, object, speed and EOS."""
        h, c = self.init(z).chunk(2, -1)
        state = [(h, c)]
        token = F.one_hot(torch.zeros(len(z), dtype=torch.long, device=z.device), self.config.vocabulary).to(z.dtype)
        logits = []
        for _ in range(self.config.words - 1):
            out, state = self.lstm(token.unsqueeze(1), state=state)
            step = self.out(out[:, 0])
            logits.append(step)
            token = F.one_hot(step.argmax(-1), self.config.vocabulary).to(z.dtype)
        return torch.stack(logits, 1)


class ActionDecoder(nn.Module):
    """Generates joint trajectories from a latent vector, the recorded vision and its own previous joints."""

    def __init__(self, config: PVAEConfig) -> None:
        super().__init__()
        self.init = nn.Linear(config.latent, 2 * config.hidden * config.action_layers)
        self.lstm = PeepholeLSTM(config.vision + config.joints, config.hidden, config.action_layers, config.forget_bias)
        self.out = nn.Linear(config.hidden, config.joints)

    def forward(self, z: torch.Tensor, vision: torch.Tensor, first_joints: torch.Tensor,
                mask: torch.Tensor | None = None) -> torch.Tensor:
        """Joints (B, T, joints) in [-1, 1]; step 0 is the given first pose."""
        parts = self.init(z).chunk(2 * len(self.lstm.cells), -1)
        state = [(parts[2 * k], parts[2 * k + 1]) for k in range(len(self.lstm.cells))]
        joints, outputs = first_joints, [first_joints]
        for t in range(vision.shape[1] - 1):
            step_mask = None if mask is None else mask[:, t: t + 1]
            out, state = self.lstm(torch.cat([vision[:, t], joints], -1).unsqueeze(1), step_mask, state)
            joints = torch.tanh(self.out(out[:, 0]))
            outputs.append(joints)
        return torch.stack(outputs, 1)


class PairedAutoencoders(nn.Module):
    """PVAE (``config.variational``) or PRAE: language and action autoencoders with a binding loss."""

    def __init__(self, config: PVAEConfig) -> None:
        super().__init__()
        self.config = config
        self.language_encoder = Encoder(config.vocabulary, config, 1)
        self.language_decoder = LanguageDecoder(config)
        self.action_encoder = Encoder(config.vision + config.joints, config, config.action_layers)
        self.action_decoder = ActionDecoder(config)

    def sample(self, mean: torch.Tensor, log_variance: torch.Tensor) -> torch.Tensor:
        """z = mean + exp(log_variance / 2) * eps, eps ~ N(0, noise_std^2), when training a PVAE."""
        if not (self.config.variational and self.training):
            return mean
        return mean + torch.exp(log_variance / 2) * torch.randn_like(mean) * self.config.noise_std

    def losses(self, words: torch.Tensor, vision: torch.Tensor, joints: torch.Tensor,
               mask: torch.Tensor) -> dict[str, torch.Tensor]:
        """All loss terms for one batch: one-hot ``words`` (B, 5, V), ``vision`` (B, T, 30),
        ``joints`` (B, T, 5) in [-1, 1], ``mask`` (B, T) of valid steps."""
        cfg = self.config
        language_mean, language_log_variance = self.language_encoder(words)
        action_mean, action_log_variance = self.action_encoder(torch.cat([vision, joints], -1), mask)
        logits = self.language_decoder(self.sample(language_mean, language_log_variance))
        predicted = self.action_decoder(self.sample(action_mean, action_log_variance), vision, joints[:, 0], mask)
        terms = {
            "language": F.cross_entropy(logits.flatten(0, 1), words[:, 1:].argmax(-1).flatten()),
            "action": masked_mse(predicted, joints, mask),
            "binding": binding_loss(language_mean, action_mean, cfg.margin),
        }
        terms["kl"] = (kl_divergence(language_mean, language_log_variance) +
                       kl_divergence(action_mean, action_log_variance)) if cfg.variational else logits.new_zeros(())
        terms["total"] = (cfg.alpha * terms["language"] + cfg.beta * terms["action"] + cfg.gamma * terms["binding"]
                          + cfg.kl_weight * terms["kl"])
        return terms

"""PRAE, PVAE and PVAE-BERT: a language autoencoder and an action autoencoder bound in latent space.

Sizes follow the study (Özdemir et al. 2022; docs/models.md, "Networks"): LSTM 100 units (language: 1 layer, action: 2),
latent 50, noise std 0.1, tanh joint output. The language decoder starts from the latent through
a linear map to its initial (h, c) and is fed BOS, then its own previous prediction; the action
decoder is fed the recorded vision at step t and its own previous joints (the first is the true
first pose). PRAE is the deterministic variant: no sampling, no KL term. PVAE-BERT replaces the
LSTM language encoder by a pretrained BERT-family encoder (``pipeline.nets.bert``).

Like the LSTM (``pipeline.nets.peephole``) every module is an ensemble of E independent members
with tensors shaped (E, B, ...): folds and methods of one experiment train as one batched model.
Which members are variational (PVAE) and which deterministic (PRAE) is a per-member flag.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence

import torch
from pydantic import Field
from torch import nn
from torch.nn import functional as F

from pipeline.config import ModelConfig
from pipeline.errors import PipelineError
from pipeline.nets import fused
from pipeline.nets.fused import FusedDecoder
from pipeline.nets.losses import binding_loss, cross_entropy, kl_divergence, masked_mse
from pipeline.nets.peephole import PeepholeLSTM, PeepholeLSTMCell, State, pad_rows, reverse_steps, row_segments


class PVAEConfig(ModelConfig):
    """The model's settings, ``params.yaml: model`` (declared and validated once, in ``pipeline.config``),
    with the sizes its data gives."""

    vocabulary: int = Field(23, ge=2, description="words incl. the shared BOS/EOS token 0")
    words: int = Field(5, ge=2, description="tokens per description: BOS, verb, object, speed, EOS")
    vision: int = Field(30, ge=1, description="visual features per step")
    joints: int = Field(5, ge=1, description="arm joints per step")


def first_frame_held(vision: torch.Tensor) -> torch.Tensor:
    """(E, B, T, D) visual features with every step showing the first frame: the scene before the motion."""
    return vision[:, :, :1].expand_as(vision).contiguous()


class EnsembleLinear(nn.Module):
    """``members`` independent linear maps, (E, B, in) -> (E, B, out); initialised as ``nn.Linear``."""

    def __init__(self, inputs: int, outputs: int, members: int = 1) -> None:
        super().__init__()
        bound = 1 / math.sqrt(inputs)
        self.weight = nn.Parameter(torch.empty(members, inputs, outputs).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(members, outputs).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias.unsqueeze(1), x, self.weight)


class GaussianHead(nn.Module):
    """Linear maps of an encoding to a latent mean and log-variance."""

    def __init__(self, inputs: int, latent: int, members: int = 1) -> None:
        super().__init__()
        self.mean = EnsembleLinear(inputs, latent, members)
        self.log_variance = EnsembleLinear(inputs, latent, members)

    def forward(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.mean(h), self.log_variance(h)


class LSTMEncoder(nn.Module):
    """A peephole LSTM over a sequence; its final state gives a latent mean and log-variance.

    The reference code reads the sequence backwards (``reverse_input``: its first steps come last,
    next to the latent, after Sutskever et al. 2014) and the latent from the final (h, c) of every
    layer (``encoder_state: all_layers``). Both are options; on validation the latent from every
    layer wins for every method, and backwards wins for every method but the regular-CAE PVAE
    (docs/models.md). The reading order is each member's own (``reverse``, one flag a member;
    default ``config.reverse_input`` for all), so methods that differ only in it train as one ensemble.
    """

    def __init__(self, inputs: int, layers: int, config: PVAEConfig, members: int = 1,
                 reverse: Sequence[bool] | None = None) -> None:
        super().__init__()
        self.reverse = _member_flags(config.reverse_input if reverse is None else reverse, members)
        self.register_buffer("reads_backwards", torch.tensor(self.reverse).view(-1, 1, 1, 1), persistent=False)
        self.all_layers = config.encoder_state == "all_layers"
        self.lstm = PeepholeLSTM(inputs, config.hidden, layers, config.forget_bias, config.peepholes, members)
        width = 2 * config.hidden * layers if self.all_layers else config.hidden
        self.head = GaussianHead(width, config.latent, members)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        _, state = self.lstm(self.in_reading_order(x, mask), mask, outputs=False)
        return self.head(torch.cat([t for h_c in state for t in h_c], -1) if self.all_layers else state[-1][0])

    def in_reading_order(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """``x`` (E, B, T, D) as each member reads it: backwards over the valid steps where ``reverse`` is set."""
        if not any(self.reverse):
            return x
        backwards = reverse_steps(x, mask)
        if all(self.reverse):
            return backwards
        return torch.where(self.reads_backwards, backwards, x)


def _member_flags(flags: bool | Sequence[bool], members: int) -> tuple[bool, ...]:
    """One flag a member: ``flags`` itself, or one flag for all."""
    out = (bool(flags),) * members if isinstance(flags, bool) else tuple(bool(f) for f in flags)
    if len(out) != members:
        raise ValueError(f"{len(out)} reading-order flags for {members} ensemble members")
    return out


class WordEncoder(LSTMEncoder):
    """The PVAE language encoder: the LSTM over the one-hot words of a description (BOS ... EOS)."""

    def __init__(self, config: PVAEConfig, members: int = 1, reverse: Sequence[bool] | None = None) -> None:
        super().__init__(config.vocabulary, config.language_layers, config, members, reverse)
        self.vocabulary = config.vocabulary

    def forward(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:  # type: ignore[override]
        """``tokens``: (E, B, words) word indices."""
        return super().forward(F.one_hot(tokens, self.vocabulary).to(self.head.mean.weight.dtype))


def _initial_state(init: EnsembleLinear, z: torch.Tensor, layers: int) -> State:
    parts = init(z).chunk(2 * layers, -1)
    return [(parts[2 * k], parts[2 * k + 1]) for k in range(layers)]


class LanguageDecoder(nn.Module):
    """Generates the words after BOS from a latent vector, feeding back its own greedy predictions."""

    def __init__(self, config: PVAEConfig, members: int = 1) -> None:
        super().__init__()
        self.config = config
        self.init = EnsembleLinear(config.latent, 2 * config.hidden * config.language_layers, members)
        self.lstm = PeepholeLSTM(config.vocabulary, config.hidden, config.language_layers, config.forget_bias,
                                 config.peepholes, members)
        self.out = EnsembleLinear(config.hidden, config.vocabulary, members)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """Logits (E, B, words - 1, vocabulary) of verb, object, speed and EOS."""
        state = _initial_state(self.init, z, len(self.lstm.cells))
        token = z.new_zeros(*z.shape[:2], self.config.vocabulary)
        token[..., 0] = 1  # BOS
        logits = []
        for _ in range(self.config.words - 1):
            out, state = self.lstm(token.unsqueeze(2), state=state)
            step = self.out(out[:, :, 0])
            logits.append(step)
            token = F.one_hot(step.argmax(-1), self.config.vocabulary).to(z.dtype)
        return torch.stack(logits, 2)


class ActionDecoder(nn.Module):
    """Generates joint trajectories from a latent vector, the recorded vision and its own previous joints."""

    def __init__(self, config: PVAEConfig, members: int = 1) -> None:
        super().__init__()
        self.config = config
        layers = config.action_layers
        self.init = EnsembleLinear(config.latent, 2 * config.hidden * layers, members)
        self.lstm = PeepholeLSTM(config.vision + config.joints, config.hidden, layers, config.forget_bias,
                                 config.peepholes, members)
        self.out = EnsembleLinear(config.hidden, config.joints, members)

    def forward(self, z: torch.Tensor, vision: torch.Tensor, first_joints: torch.Tensor,
                mask: torch.Tensor | None = None) -> torch.Tensor:
        """Joints (E, B, T, joints) in [-1, 1]; step 0 is the given first pose (E, B, joints).

        The decoder is causal, so steps past a sequence's end never affect its valid steps; the
        loss masks them out. With the (E, B, T) ``mask`` of a batch sorted longest first, rows
        that have ended are no longer computed (``row_segments``) and their later steps are zeros.
        """
        cells, vision_size = self.lstm.cells, self.config.vision
        rows, steps = vision.shape[1:3]
        state = _initial_state(self.init, z, len(cells))
        first = cells[0]
        joints, outputs = first_joints, [first_joints.unsqueeze(1)]
        for a, b, n in row_segments(mask, steps, rows):
            a = max(a, 1)  # output step t is computed from the vision and joints of step t - 1
            if a >= b:
                continue
            if n < joints.shape[1]:  # rows n.. have ended
                joints, state = joints[:, :n], [(h[:, :n], c[:, :n]) for h, c in state]
            vision_steps = vision[:, :n, a - 1:b - 1].transpose(1, 2).contiguous()  # (E, steps, n, vision), time-major
            if first.fused:  # each step's whole product of [vision, joints, h] inside the kernel
                segment, state = self._fused_segment(vision_steps, joints, state)
            else:  # the vision half of layer 1's input product for the segment's steps in one product
                flat, weight = vision_steps.flatten(1, 2), first.weight[:, :vision_size]
                vision_gates = torch.baddbmm(first.bias.unsqueeze(1), flat, weight).view(*vision_steps.shape[:3], -1)
                segment, state = self._segment(vision_gates, joints, state)
            joints = segment[:, -1]
            outputs.append(segment)
        return pad_rows(outputs, rows).transpose(1, 2)

    def begin(self, z: torch.Tensor) -> State:
        """The state before the first step of :meth:`step`, from the latent ``z`` (E, B, latent)."""
        return _initial_state(self.init, z, len(self.lstm.cells))

    def step(self, vision: torch.Tensor, joints: torch.Tensor, state: State) -> tuple[torch.Tensor, State]:
        """One step of :meth:`forward`: the next joints (E, B, joints) from a step's vision (E, B, vision), the
        joints before them and the state. In closed loop the vision is that of the frame the joints before led to."""
        first = self.lstm.cells[0]
        gates = torch.baddbmm(first.bias.unsqueeze(1), vision, first.weight[:, :self.config.vision])
        segment, state = self._segment(gates.unsqueeze(1), joints, state)
        return segment[:, 0], state

    def _weights(self) -> list[torch.Tensor]:
        """Per layer, the weight rows of the eager decoder's product of [input, h] per step: layer 1
        takes [previous joints, h] (its vision half is projected per segment), the others [h below, h]."""
        cells = self.lstm.cells
        return [cells[0].weight[:, self.config.vision:]] + [cell.weight for cell in cells[1:]]

    def _segment(self, vision_gates: torch.Tensor, joints: torch.Tensor, state: State) -> tuple[torch.Tensor, State]:
        """Joints (E, S, n, joints) of a segment's steps from its projected vision (E, S, n, 4h),
        the joints before it and the state, step by step; and the final state."""
        state, segment, weights = list(state), [], self._weights()
        for step_gates in vision_gates.unbind(1):
            below = joints
            for k, cell in enumerate(self.lstm.cells):
                base = step_gates if k == 0 else cell.bias.unsqueeze(1)
                gates = torch.baddbmm(base, torch.cat([below, state[k][0]], -1), weights[k])
                state[k] = cell.activate(gates, state[k])
                below = state[k][0]
            joints = torch.tanh(self.out(below))
            segment.append(joints)
        return torch.stack(segment, 1), state

    def _fused_segment(self, vision_steps: torch.Tensor, joints: torch.Tensor,
                       state: State) -> tuple[torch.Tensor, State]:
        """The same as ``_segment``, the loop over steps in C++ (``FusedDecoder``), from the segment's
        vision (E, S, n, vision): layer 1's whole weight multiplies [vision, joints, h] at each step."""
        cells, per_layer = self.lstm.cells, []
        for k, cell in enumerate(cells):
            per_layer += [state[k][0], state[k][1], cell.weight, cell.bias, cell.peephole]
        segment, *finals = FusedDecoder.apply(cells[0].forget_bias, len(cells), vision_steps, joints,
                                              self.out.weight, self.out.bias, *per_layer)
        return segment, [(finals[2 * k], finals[2 * k + 1]) for k in range(len(cells))]


class PairedAutoencoders(nn.Module):
    """An ensemble of PVAE / PRAE members (``variational`` per member), optionally with a BERT language encoder.

    ``language_encoder`` replaces the LSTM word encoder (PVAE-BERT); it maps its own input to a
    latent mean and log-variance shaped (E, B, latent). ``reverse`` gives each member's reading order
    (None: ``config.reverse_input`` for every member; given, it is the order, whatever the config says).
    """

    def __init__(self, config: PVAEConfig, variational: Sequence[bool] = (True,),
                 language_encoder: nn.Module | None = None, reverse: Sequence[bool] | None = None) -> None:
        super().__init__()
        members = len(variational)
        self.config = config
        self.register_buffer("variational", torch.tensor([bool(v) for v in variational]), persistent=False)
        self.language_encoder = language_encoder if language_encoder is not None else \
            WordEncoder(config, members, reverse)
        self.language_decoder = LanguageDecoder(config, members)
        self.action_encoder = LSTMEncoder(config.vision + config.joints, config.action_layers, config, members,
                                          reverse)
        self.action_decoder = ActionDecoder(config, members)

    @property
    def members(self) -> int:
        return len(self.variational)

    def sample(self, mean: torch.Tensor, log_variance: torch.Tensor,
               generators: Sequence[torch.Generator] | None = None) -> torch.Tensor:
        """z = mean + exp(log_variance / 2) * eps, eps ~ N(0, noise_std^2), for variational members in training.

        ``generators`` (one per member) make the noise reproducible member by member.
        """
        if not self.training or not self.variational.any():
            return mean
        if generators is None:
            eps = torch.randn_like(mean)
        else:  # deterministic members draw nothing, so their streams match a run trained alone
            eps = torch.stack([torch.randn(mean.shape[1:], generator=g, dtype=mean.dtype, device=g.device)
                               if variational else torch.zeros(mean.shape[1:], dtype=mean.dtype)
                               for g, variational in zip(generators, self.variational.tolist(), strict=True)])
            eps = eps.to(mean.device)
        noise = torch.exp(log_variance / 2) * eps * self.config.noise_std
        return mean + noise * self.variational.view(-1, 1, 1).to(mean.dtype)

    def encode_action(self, vision: torch.Tensor, joints: torch.Tensor,
                      mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Latent mean and log-variance of actions: ``vision`` (E, B, T, 30), ``joints`` (E, B, T, 5)."""
        return self.action_encoder(torch.cat([vision, joints], -1), mask)

    def losses(self, language: torch.Tensor | dict, targets: torch.Tensor, vision: torch.Tensor,
               joints: torch.Tensor, mask: torch.Tensor, generators: Sequence[torch.Generator] | None = None,
               ) -> dict[str, torch.Tensor]:
        """Every loss term per member, (E,), for one batch.

        ``language`` is the language encoder's input (word indices (E, B, words) for the LSTM, token
        ids and attention mask for BERT), ``targets`` (E, B, words) the word indices to reconstruct,
        ``vision`` (E, B, T, 30), ``joints`` (E, B, T, 5) in [-1, 1], ``mask`` (E, B, T) of valid steps.
        """
        cfg = self.config
        language_mean, language_log_variance = self.language_encoder(language)
        action_mean, action_log_variance = self.encode_action(vision, joints, mask)
        logits = self.language_decoder(self.sample(language_mean, language_log_variance, generators))
        scene = vision if cfg.decoder_vision == "recorded" else first_frame_held(vision)
        predicted = self.action_decoder(self.sample(action_mean, action_log_variance, generators), scene,
                                        joints[:, :, 0], mask)
        terms = {
            "language": cross_entropy(logits, targets[:, :, 1:]),
            "action": masked_mse(predicted, joints, mask),
            "binding": binding_loss(language_mean, action_mean, cfg.margin),
            "kl": (kl_divergence(language_mean, language_log_variance)
                   + kl_divergence(action_mean, action_log_variance)) * self.variational.to(logits.dtype),
        }
        terms["total"] = (cfg.alpha * terms["language"] + cfg.beta * terms["action"] + cfg.gamma * terms["binding"]
                          + cfg.kl_weight * terms["kl"])
        return terms


class KernelOutOfDate(PipelineError):
    """The eager maths changed since the fused kernels were checked against them."""


def eager_maths() -> list:
    """What the fused kernels compute in place of the eager code: the cell, its recurrence, the linear
    output and the action decoder's loop (the kernels replace exactly these functions)."""
    return [PeepholeLSTMCell.project, PeepholeLSTMCell.step, PeepholeLSTMCell.activate, PeepholeLSTMCell.recur,
            EnsembleLinear.forward, ActionDecoder.forward, ActionDecoder._weights, ActionDecoder._segment]


def eager_maths_digest() -> str:
    """A digest of the code of :func:`eager_maths`, blind to comments, layout and docstrings.

    Hashes ``ast.unparse`` of each function rather than ``ast.dump``: the dump's fields change between
    Python versions (3.12 added ``type_params``), the unparsed source does not.
    """
    import ast
    import hashlib
    import inspect
    import textwrap

    trees = []
    for function in eager_maths():
        tree = ast.parse(textwrap.dedent(_AS_LOADED.get(function) or inspect.getsource(function)))
        for node in ast.walk(tree):  # a docstring is the first statement of a body, when it is a string
            body = getattr(node, "body", None)
            if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and isinstance(
                    getattr(body[0], "value", None), ast.Constant) and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
        trees.append(ast.unparse(tree))
    return hashlib.sha256("\n".join(trees).encode()).hexdigest()[:16]


# The source of the eager maths as this process loaded it: read later, an edited file (a line added
# above a function) would hand inspect other lines than the code that runs, and refuse the kernels.
_AS_LOADED = {function: inspect.getsource(function) for function in eager_maths()}


def use_fused(module: nn.Module, enabled: bool = True) -> bool:
    """Run every peephole cell and action decoder of ``module`` in the fused kernels; returns whether they are on.

    Off where the kernels cannot be built. Refused (:class:`KernelOutOfDate`) when the eager maths are
    no longer those the kernels were checked against: an edit of the readable path must never be
    skipped silently by a kernel that computes the old one.
    """
    on = enabled and fused.available()
    if on and eager_maths_digest() != fused.CHECKED_AGAINST:
        raise KernelOutOfDate(
            f"the eager LSTM maths (pipeline/nets: digest {eager_maths_digest()}) are not those the fused kernels "
            f"were checked against ({fused.CHECKED_AGAINST or 'none'}); train with train.fused: false, or make "
            "pipeline/nets/fused_cell.cpp compute the same, run tests/nets/test_fused.py and update "
            "fused.CHECKED_AGAINST")
    for cell in module.modules():
        if isinstance(cell, PeepholeLSTMCell):
            cell.fused = on
    return on

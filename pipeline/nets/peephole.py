"""The peephole LSTM of the paper (TensorFlow ``LSTMCell(use_peepholes=True)`` semantics).

For input x, previous state (h, c)::

    i  = sigmoid(W_i [x, h] + w_ci * c_prev + b_i)
    f  = sigmoid(W_f [x, h] + w_cf * c_prev + b_f + forget_bias)
    c  = f * c_prev + i * tanh(W_j [x, h] + b_j)
    o  = sigmoid(W_o [x, h] + w_co * c + b_o)        # the output gate peeps at the new c
    h  = o * tanh(c)

The input and forget gates look at c(t-1), the output gate at c(t); ``forget_bias`` (0.8 in the
study) is added to the forget gate's pre-activation.

Every module here is an *ensemble*: its parameters carry a leading ``members`` axis and its
tensors a leading (E, ...) axis, so several independent models (folds, methods) train as one
batched model with one matrix product per step instead of one per model. Members share nothing;
with ``members=1`` this is a plain LSTM. In the eager cells the input half of each gate product is
computed for all time steps in one batched product before the recurrence (it does not depend on
h), so each step only multiplies the hidden state; with the fused kernels (``pipeline.nets.fused``)
a layer's whole loop over time runs in C++, each step one product of [x, h] whose inputs stay in
cache. A (E, B, T) validity mask makes padded steps keep the previous state and output zeros, so
padding never leaks into encodings — and, unlike the reference, no state is detached.
"""

from __future__ import annotations

import torch
from torch import nn

from pipeline.nets.fused import FusedCell, FusedLayer

State = list[tuple[torch.Tensor, torch.Tensor]]


class PeepholeLSTMCell(nn.Module):
    """One peephole LSTM layer of ``members`` independent cells; gate order (i, j, f, o) as in TensorFlow."""

    def __init__(self, input_size: int, hidden_size: int, forget_bias: float = 0.8, peepholes: bool = True,
                 members: int = 1) -> None:
        super().__init__()
        self.input_size, self.hidden_size, self.forget_bias = input_size, hidden_size, forget_bias
        self.fused = False  # the C++ kernels of pipeline.nets.fused, same maths: switched on by pvae.use_fused
        self.weight = nn.Parameter(torch.empty(members, input_size + hidden_size, 4 * hidden_size))
        self.bias = nn.Parameter(torch.zeros(members, 4 * hidden_size))
        self.peephole = nn.Parameter(torch.empty(members, 3, hidden_size)) if peepholes else None  # w_ci, w_cf, w_co
        for k in range(members):  # TensorFlow's glorot-uniform default, per member
            nn.init.xavier_uniform_(self.weight.data[k])
        if self.peephole is not None:
            nn.init.uniform_(self.peephole, -0.1, 0.1)

    def project(self, x: torch.Tensor) -> torch.Tensor:
        """The input part of the gates plus bias for all steps at once (the eager cells):
        (E, S1, S2, in) -> (E, S1, S2, 4h).

        The two middle axes are batch and time in either order; recurrences pass time first, so
        that each step's (E, B, 4h) slice is one block per member and no 4h-wide tensor is ever
        transposed (that copy cost more than the products themselves).
        """
        members, first, second, _ = x.shape
        flat, weight = x.reshape(members, first * second, -1), self.weight[:, :self.input_size]
        return torch.baddbmm(self.bias.unsqueeze(1), flat, weight).view(members, first, second, -1)

    def step(self, gates_x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor],
             recurrent: torch.Tensor | None = None,
             valid: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """One step from projected input ``gates_x`` (E, B, 4h) and state (h, c), each (E, B, h).

        Rows with ``valid`` (E, B, 1) False keep their previous state.
        """
        recurrent = self.weight[:, self.input_size:] if recurrent is None else recurrent
        return self.activate(torch.baddbmm(gates_x, state[0], recurrent), state, valid)

    def activate(self, gates: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor],
                 valid: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The element-wise rest of a step, from complete gate pre-activations (E, B, 4h)."""
        h, c = state
        if self.fused:
            mask = None if valid is None else valid[..., 0].to(gates.dtype)
            return FusedCell.apply(gates, c, h, self.peephole, self.forget_bias, mask)
        i, j, f, o = gates.chunk(4, -1)
        if self.peephole is not None:
            peep = self.peephole.unsqueeze(2)  # (E, 3, 1, h) broadcasts over the batch
            i = i + peep[:, 0] * c
            f = f + peep[:, 1] * c
        c_new = torch.sigmoid(f + self.forget_bias) * c + torch.sigmoid(i) * torch.tanh(j)
        if self.peephole is not None:
            o = o + self.peephole[:, 2].unsqueeze(1) * c_new
        h_new = torch.sigmoid(o) * torch.tanh(c_new)
        if valid is not None:
            h_new, c_new = torch.where(valid, h_new, h), torch.where(valid, c_new, c)
        return h_new, c_new

    def forward(self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """One step from raw input ``x`` (E, B, in)."""
        return self.step(self.project(x.unsqueeze(2))[:, :, 0], state)

    def recur(self, inputs: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor],
              valid: torch.Tensor | None = None) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """Every step of ``inputs`` (E, S, n, in), time-major, from ``state``: the outputs
        (E, S, n, h) and the final state. Rows with ``valid`` (E, S, n) False keep their state
        through that step. Fused: the whole loop runs in C++ (``FusedLayer``), each step's input
        and recurrent products as one product of [x, h] inside it."""
        if self.fused:
            mask = None if valid is None else valid.to(inputs.dtype)
            hs, h, c = FusedLayer.apply(inputs, state[0], state[1], self.weight, self.bias, self.peephole,
                                        self.forget_bias, mask)
            return hs, (h, c)
        recurrent = self.weight[:, self.input_size:]
        gates_x = self.project(inputs)
        # unbound per step: indexing per step would write a zero tensor of all steps in backward
        steps_valid = [None] * gates_x.shape[1] if valid is None else valid.unsqueeze(-1).unbind(1)
        hs = []
        for gates, step_valid in zip(gates_x.unbind(1), steps_valid, strict=True):  # padded steps keep the state
            state = self.step(gates, state, recurrent, step_valid)
            hs.append(state[0])
        return torch.stack(hs, 1), state


class PeepholeLSTM(nn.Module):
    """A stack of peephole LSTM layers over (E, B, T, input) with an optional (E, B, T) validity mask."""

    def __init__(self, input_size: int, hidden_size: int, layers: int = 1, forget_bias: float = 0.8,
                 peepholes: bool = True, members: int = 1) -> None:
        super().__init__()
        sizes = [input_size] + [hidden_size] * (layers - 1)
        self.cells = nn.ModuleList(PeepholeLSTMCell(s, hidden_size, forget_bias, peepholes, members) for s in sizes)

    def initial_state(self, like: torch.Tensor) -> State:
        """Zero (h, c) for every layer, shaped like ``like``'s (E, B) with the hidden size."""
        zeros = like.new_zeros(like.shape[0], like.shape[1], self.cells[0].hidden_size)
        return [(zeros, zeros) for _ in self.cells]

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None, state: State | None = None,
                outputs: bool = True) -> tuple[torch.Tensor | None, State]:
        """Outputs (E, B, T, hidden) of the last layer (zeros at padded steps; None with
        ``outputs=False``) and the final state of every layer, taken at each sequence's own last
        valid step. Rows that have ended are no longer computed where ``row_segments`` allows."""
        members, rows, steps, _ = x.shape
        state = list(state) if state is not None else self.initial_state(x)
        segments = row_segments(mask, steps, rows)
        # time-major (E, T, B, in) per segment: only `in` wide, so the transpose is cheap
        chunks = [x[:, :n, a:b].transpose(1, 2).contiguous() for a, b, n in segments]
        valid = [None if mask is None else mask[:, :n, a:b].transpose(1, 2).bool() for a, b, n in segments]
        for k, cell in enumerate(self.cells):  # layer by layer: a layer's every step runs in one call
            h, c = state[k]
            retired, outs = [], []
            for (_, _, n), inputs, segment_valid in zip(segments, chunks, valid, strict=True):
                if n < h.shape[1]:  # rows n.. have ended: their state is final
                    retired.append((h[:, n:], c[:, n:]))
                    h, c = h[:, :n], c[:, :n]
                hs, (h, c) = cell.recur(inputs, (h, c), segment_valid)
                outs.append(hs)
            for h_end, c_end in reversed(retired):
                h, c = torch.cat([h, h_end], 1), torch.cat([c, c_end], 1)
            state[k] = (h, c)
            chunks = outs
        if not outputs:
            return None, state
        out = pad_rows(chunks, rows).transpose(1, 2)
        return (out if mask is None else out * mask.unsqueeze(-1).to(out.dtype)), state


Segment = tuple[int, int, int]  # steps [start, stop) computed for the first `rows` rows


def row_segments(mask: torch.Tensor | None, steps: int, rows: int, min_saving: float = 0.125) -> list[Segment]:
    """Where a recurrence over a batch sorted longest first can stop computing the rows that have ended.

    After step t only the rows longer than t (in any member) need computing; when those are a
    prefix of the batch, the others keep their final state untouched. A new segment starts where
    that prefix has shrunk by ``min_saving`` of the batch. Masks that are not a prefix of valid
    steps, or batches not sorted, get one segment of every row: still correct, nothing saved.
    """
    whole = [(0, steps, rows)]
    if mask is None or steps == 0:
        return whole
    lengths = mask.sum(-1)  # (E, B)
    if not torch.equal(torch.arange(steps, device=mask.device) < lengths.unsqueeze(-1), mask.bool()):
        return whole
    longest = lengths.amax(0).flip(0).cummax(0).values.flip(0)  # (B,): the longest of rows b, b+1, ...
    needed = (longest.unsqueeze(0) > torch.arange(steps, device=mask.device).unsqueeze(1)).sum(1).clamp(min=1)
    segments: list[list[int]] = []
    for t, n in enumerate(needed.tolist()):
        if segments and segments[-1][2] - n < min_saving * rows:
            segments[-1][1] = t + 1  # not worth a new segment: keep computing the segment's rows
        else:
            segments.append([t, t + 1, n])
    return [(a, b, n) for a, b, n in segments]


def pad_rows(chunks: list[torch.Tensor], rows: int) -> torch.Tensor:
    """Segments' outputs (E, steps, n, ...) as one (E, T, rows, ...) tensor, zeros in the rows not computed."""
    if len(chunks) == 1 and chunks[0].shape[2] == rows:
        return chunks[0]
    pad = lambda t: torch.cat([t, t.new_zeros(*t.shape[:2], rows - t.shape[2], *t.shape[3:])], 2)  # noqa: E731
    return torch.cat([pad(t) if t.shape[2] < rows else t for t in chunks], 1)


def reverse_steps(x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Every sequence of ``x`` (E, B, T, D) backwards over its own valid steps; padding stays at the end.

    ``mask`` (E, B, T) marks the valid steps, a prefix of each row (None: every step is valid).
    """
    if mask is None:
        return x.flip(2)
    lengths = mask.sum(-1, keepdim=True)
    steps = torch.arange(x.shape[2], device=x.device)
    index = torch.where(steps < lengths, lengths - 1 - steps, steps)
    return x.gather(2, index.unsqueeze(-1).expand_as(x))

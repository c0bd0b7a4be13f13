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
with ``members=1`` this is a plain LSTM. The input half of each gate product is computed for all
time steps in one batched product before the recurrence (it does not depend on h), so each step
only multiplies the hidden state. A (E, B, T) validity mask makes padded steps keep the previous
state and output zeros, so padding never leaks into encodings — and, unlike the reference, no
state is detached.
"""

from __future__ import annotations

import torch
from torch import nn

State = list[tuple[torch.Tensor, torch.Tensor]]


class PeepholeLSTMCell(nn.Module):
    """One peephole LSTM layer of ``members`` independent cells; gate order (i, j, f, o) as in TensorFlow."""

    def __init__(self, input_size: int, hidden_size: int, forget_bias: float = 0.8, peepholes: bool = True,
                 members: int = 1) -> None:
        super().__init__()
        self.input_size, self.hidden_size, self.forget_bias = input_size, hidden_size, forget_bias
        self.fused = False  # the C++ kernel of pipeline.nets.fused (set_fused), same maths
        self.weight = nn.Parameter(torch.empty(members, input_size + hidden_size, 4 * hidden_size))
        self.bias = nn.Parameter(torch.zeros(members, 4 * hidden_size))
        self.peephole = nn.Parameter(torch.empty(members, 3, hidden_size)) if peepholes else None  # w_ci, w_cf, w_co
        for k in range(members):  # TensorFlow's glorot-uniform default, per member
            nn.init.xavier_uniform_(self.weight.data[k])
        if self.peephole is not None:
            nn.init.uniform_(self.peephole, -0.1, 0.1)

    def project(self, x: torch.Tensor) -> torch.Tensor:
        """The input part of the gates plus bias for all steps at once: (E, B, T, in) -> (E, B, T, 4h)."""
        members, batch, steps, _ = x.shape
        flat = torch.baddbmm(self.bias.unsqueeze(1), x.reshape(members, batch * steps, -1),
                             self.weight[:, :self.input_size])
        return flat.view(members, batch, steps, -1)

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
            from pipeline.nets.fused import FusedCell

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

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None,
                state: State | None = None) -> tuple[torch.Tensor, State]:
        """Outputs (E, B, T, hidden) of the last layer (zeros at padded steps) and the final state of
        every layer, taken at each sequence's own last valid step."""
        state = list(state) if state is not None else self.initial_state(x)
        valid = None if mask is None else mask.unsqueeze(-1).bool()  # (E, B, T, 1)
        inputs = x
        for k, cell in enumerate(self.cells):  # layer by layer: each layer's input projection is one product
            # time-major and unbound: each step's slice is contiguous, and its backward is one stack
            # (indexing per step would write a zero tensor of all steps in backward)
            gates_x = cell.project(inputs).permute(2, 0, 1, 3).contiguous().unbind(0)
            recurrent = cell.weight[:, cell.input_size:]
            steps_valid = valid.unbind(2) if valid is not None else None
            h, c = state[k]
            outputs = []
            for t, gates in enumerate(gates_x):  # padded steps keep the previous state
                h, c = cell.step(gates, (h, c), recurrent, None if steps_valid is None else steps_valid[t])
                outputs.append(h)
            state[k] = (h, c)
            inputs = torch.stack(outputs, 2)
        if valid is not None:
            inputs = inputs * valid
        return inputs, state

"""The peephole LSTM of the paper (TensorFlow ``LSTMCell(use_peepholes=True)`` semantics).

For input x, previous state (h, c)::

    i  = sigmoid(W_i [x, h] + w_ci * c_prev + b_i)
    f  = sigmoid(W_f [x, h] + w_cf * c_prev + b_f + forget_bias)
    c  = f * c_prev + i * tanh(W_j [x, h] + b_j)
    o  = sigmoid(W_o [x, h] + w_co * c + b_o)        # the output gate peeps at the new c
    h  = o * tanh(c)

The input and forget gates look at c(t-1), the output gate at c(t); ``forget_bias`` (0.8 in the
study) is added to the forget gate's pre-activation. ``PeepholeLSTM`` stacks layers and handles
variable-length batches: a padded step (mask 0) leaves the state unchanged and outputs zeros, so
padding never leaks into the encodings — unlike the reference, no state is detached.
"""

from __future__ import annotations

import torch
from torch import nn


class PeepholeLSTMCell(nn.Module):
    """One peephole LSTM step; gate order in ``weight`` is (i, j, f, o) as in TensorFlow."""

    def __init__(self, input_size: int, hidden_size: int, forget_bias: float = 0.8, peepholes: bool = True) -> None:
        super().__init__()
        self.hidden_size = hidden_size
        self.forget_bias = forget_bias
        self.weight = nn.Parameter(torch.empty(input_size + hidden_size, 4 * hidden_size))
        self.bias = nn.Parameter(torch.zeros(4 * hidden_size))
        self.peephole = nn.Parameter(torch.zeros(3, hidden_size)) if peepholes else None  # w_ci, w_cf, w_co
        nn.init.xavier_uniform_(self.weight)  # TensorFlow's glorot-uniform default
        if self.peephole is not None:
            nn.init.uniform_(self.peephole, -0.1, 0.1)

    def forward(self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        h, c = state
        i, j, f, o = (torch.cat([x, h], -1) @ self.weight + self.bias).chunk(4, -1)
        if self.peephole is not None:
            i = i + self.peephole[0] * c
            f = f + self.peephole[1] * c
        c_new = torch.sigmoid(f + self.forget_bias) * c + torch.sigmoid(i) * torch.tanh(j)
        if self.peephole is not None:
            o = o + self.peephole[2] * c_new
        return torch.sigmoid(o) * torch.tanh(c_new), c_new


class PeepholeLSTM(nn.Module):
    """A stack of peephole LSTM layers over (B, T, input) with an optional (B, T) validity mask."""

    def __init__(self, input_size: int, hidden_size: int, layers: int = 1, forget_bias: float = 0.8,
                 peepholes: bool = True) -> None:
        super().__init__()
        sizes = [input_size] + [hidden_size] * (layers - 1)
        self.cells = nn.ModuleList(PeepholeLSTMCell(s, hidden_size, forget_bias, peepholes) for s in sizes)

    def initial_state(self, batch: int, like: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Zero (h, c) for every layer."""
        zeros = like.new_zeros(batch, self.cells[0].hidden_size)
        return [(zeros, zeros) for _ in self.cells]

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None,
                state: list[tuple[torch.Tensor, torch.Tensor]] | None = None):
        """Outputs (B, T, hidden) of the last layer (zeros at padded steps) and the final state of
        every layer, taken at each sequence's own last valid step."""
        batch, steps, _ = x.shape
        state = list(state) if state is not None else self.initial_state(batch, x)
        outputs = []
        for t in range(steps):
            inp = x[:, t]
            valid = None if mask is None else mask[:, t].unsqueeze(-1).to(x.dtype)
            for k, cell in enumerate(self.cells):
                h, c = cell(inp, state[k])
                if valid is not None:  # padded steps keep the previous state
                    h = valid * h + (1 - valid) * state[k][0]
                    c = valid * c + (1 - valid) * state[k][1]
                state[k] = (h, c)
                inp = h
            outputs.append(inp if valid is None else inp * valid)
        return torch.stack(outputs, 1), state

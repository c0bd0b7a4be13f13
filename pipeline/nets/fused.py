"""The fused peephole LSTM: C++ kernels for the cell's element-wise maths and for whole recurrences.

``FusedCell`` is one step's element-wise maths. ``FusedLayer`` (an encoder layer over all its
steps) and ``FusedDecoder`` (the action decoder's layers, fed back their own joints) run the
whole loop over time in C++, forward and backward: no Python or autograd node per step, and each
weight gradient is summed inside the backward loop, step by step in each block of rows (float32),
or is one product over all steps (bfloat16), instead of one product and one sum per step.
Inside :func:`matmul_precision` ("bfloat16") their per-step products take bfloat16 inputs and sum
in float32, as PyTorch's own products then do.

Compiled on first use (``pipeline.kernels``: one build per numerics and compiler). Where it cannot be
built, :func:`available` is False and the cells keep the eager PyTorch maths, which compute the same
function (tests/nets/test_fused.py).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch

from pipeline.kernels import SOURCE, available, build, build_folder, extension, module_name, unavailable_reason  # noqa: F401

_EMPTY = torch.empty(0)

# The digest of the eager maths these kernels compute (``pipeline.nets.pvae.eager_maths_digest``) when
# tests/nets/test_fused.py last showed them equal. An edit of the eager cell, recurrence or decoder
# changes the digest, and the model then refuses the kernels (``use_fused``) until they compute the
# same again and this is updated: the readable path stays the specification.
CHECKED_AGAINST = "78ed053ad013d70f"


# train.matmul_precision -> PyTorch's float32 matmul precision ("medium": bfloat16 inputs, float32 sums)
MATMUL_PRECISIONS = {"float32": "highest", "bfloat16": "medium"}


@contextmanager
def matmul_precision(precision: str) -> Iterator[None]:
    """Every float32 matrix product inside at ``precision``: PyTorch's own (through its float32 matmul
    precision) and the fused recurrences' per-step products. bfloat16 rounds both sides of each product
    to bfloat16 and sums in float32 (oneDNN, AMX); weights, states, gates and the optimiser stay float32."""
    before = torch.get_float32_matmul_precision()
    torch.set_float32_matmul_precision(MATMUL_PRECISIONS[precision])
    try:
        yield
    finally:
        torch.set_float32_matmul_precision(before)


def bfloat16_products() -> bool:
    """Whether the fused recurrences' products run in bfloat16 now (PyTorch's precision is "medium")."""
    return torch.get_float32_matmul_precision() == "medium"


def bfloat16_kernel() -> bool:
    """Whether oneDNN's bfloat16 kernel runs here; elsewhere bfloat16 products are rounded, then done in float32."""
    return available() and extension().bf16_kernel()


def _tensor(x: torch.Tensor | None) -> torch.Tensor:
    return _EMPTY if x is None else x


def _grad(x: torch.Tensor | None) -> torch.Tensor:
    return _EMPTY if x is None else x.contiguous()


class FusedCell(torch.autograd.Function):
    """(gates, c_prev, h_prev, peep, forget_bias, valid) -> (h, c); ``valid`` (E, B) keeps masked rows' state."""

    @staticmethod
    def forward(ctx, gates, c_prev, h_prev, peep, forget_bias, valid):
        peep, valid = _tensor(peep), _tensor(valid)
        h, c, acts, tanh_c = extension().cell_forward(gates, c_prev, h_prev, peep.detach(), forget_bias, valid)
        ctx.save_for_backward(acts, tanh_c, c_prev, c, peep, valid)
        ctx.has_peep = peep.numel() > 0
        return h, c

    @staticmethod
    def backward(ctx, dh, dc):
        acts, tanh_c, c_prev, c, peep, valid = ctx.saved_tensors
        dh = torch.zeros_like(c) if dh is None else dh
        dc = torch.zeros_like(c) if dc is None else dc
        d_gates, dc_prev, dh_prev, d_peep = extension().cell_backward(dh, dc, acts, tanh_c, c_prev, c,
                                                                        peep.detach(), valid)
        return d_gates, dc_prev, dh_prev, (d_peep if ctx.has_peep else None), None, None


class FusedLayer(torch.autograd.Function):
    """(inputs (E, S, n, in), h0, c0 (E, n, H), weight (E, in + H, 4H), bias (E, 4H), peep, forget_bias,
    valid (E, S, n)) -> (hs (E, S, n, H), final h, final c); ``valid`` False keeps a row's state
    through a step.

    Each step's gates are one product of [x(t), h(t-1)] inside the kernel, which adds the bias in
    the cell's pass and sums its gradient there: no input projection of all steps is written and
    read back. In backward the weight's gradient is summed step by step inside the kernel too
    (float32; bfloat16: one product over all steps). The inputs get a gradient only where they
    need one.
    """

    @staticmethod
    def forward(ctx, inputs, h0, c0, weight, bias, peep, forget_bias, valid):
        inputs, h0, c0 = inputs.contiguous(), h0.contiguous(), c0.contiguous()  # as backward reads them again
        peep_, valid_ = _tensor(peep), _tensor(valid)
        ctx.bf16 = bfloat16_products()
        hs, cs, tcs, acts = extension().layer_forward(inputs, h0, c0, weight.detach(), bias.detach(),
                                                      peep_.detach(), forget_bias, valid_, ctx.bf16)
        ctx.save_for_backward(inputs, h0, c0, hs, cs, tcs, acts, weight, peep_, valid_)
        ctx.has_peep = peep is not None
        return hs, hs[:, -1].clone(), cs[:, -1].clone()

    @staticmethod
    def backward(ctx, d_hs, dh_last, dc_last):
        inputs, h0, c0, hs, cs, tcs, acts, weight, peep, valid = ctx.saved_tensors
        input_grad = ctx.needs_input_grad[0]
        d_inputs, dh0, dc0, d_weight, d_bias, d_peep = extension().layer_backward(
            _grad(d_hs), _grad(dh_last), _grad(dc_last), inputs.detach(), h0.detach(), c0, hs.detach(), cs, tcs,
            acts, weight.detach(), peep.detach(), valid, input_grad, ctx.bf16)
        return ((d_inputs if input_grad else None), dh0, dc0, d_weight, d_bias, (d_peep if ctx.has_peep else None),
                None, None)


class FusedDecoder(torch.autograd.Function):
    """The action decoder's recurrence (see ``ActionDecoder.forward``) over S steps:
    (forget_bias, layers, vision (E, S, n, V), joints0 (E, n, J), w_out, b_out, then per layer h0, c0,
    weight (layer 1's for [vision(t), joints(t-1), h]: (E, V + J + H, 4H)), bias, peep)
    -> (joints (E, S, n, J), then per layer final h, c). The vision gets no gradient. Backward reads
    each step's inputs [vision(t), joints(t-1), h(t-1)] again from the saved vision, joints and states."""

    @staticmethod
    def forward(ctx, forget_bias, layers, vision, joints0, w_out, b_out, *per_layer):
        h0s, c0s, weights, biases, peeps = (list(per_layer[k::5]) for k in range(5))
        vision, joints0 = vision.contiguous(), joints0.contiguous()  # as backward reads them again
        h0s, c0s = [h.contiguous() for h in h0s], [c.contiguous() for c in c0s]
        ctx.bf16 = bfloat16_products()
        out = extension().decoder_forward(vision, joints0, w_out.detach(), b_out.detach(), h0s, c0s,
                                          [w.detach() for w in weights], [b.detach() for b in biases],
                                          [_tensor(p).detach() for p in peeps], forget_bias, ctx.bf16)
        joints, finals, saved = out[0], out[1:1 + 2 * layers], out[1 + 2 * layers:]
        ctx.save_for_backward(vision, joints0, joints, w_out, *h0s, *c0s, *weights, *(_tensor(p) for p in peeps),
                              *saved)
        ctx.layers, ctx.has_peep = layers, [p is not None for p in peeps]
        return (joints, *finals)

    @staticmethod
    def backward(ctx, d_joints, *d_finals):
        layers = ctx.layers
        vision, joints0, joints, w_out, *rest = ctx.saved_tensors
        h0s, c0s, weights, peeps = (rest[k * layers:(k + 1) * layers] for k in range(4))
        saved = rest[4 * layers:]
        hs, cs, tcs, acts = (list(saved[k::4]) for k in range(4))
        out = extension().decoder_backward(_grad(d_joints), [_grad(d) for d in d_finals[0::2]],
                                           [_grad(d) for d in d_finals[1::2]], vision.detach(), joints0.detach(),
                                           joints, w_out.detach(), [h.detach() for h in h0s], list(c0s),
                                           [w.detach() for w in weights], [p.detach() for p in peeps],
                                           hs, cs, tcs, acts, ctx.bf16)
        d_joints0, d_w_out, d_b_out, per_layer = out[0], out[1], out[2], out[3:]
        grads = []
        for k in range(layers):
            dh0, dc0, d_weight, d_bias, d_peep = per_layer[5 * k:5 * k + 5]
            grads += [dh0, dc0, d_weight, d_bias, d_peep if ctx.has_peep[k] else None]
        return (None, None, None, d_joints0, d_w_out, d_b_out, *grads)

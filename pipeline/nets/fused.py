"""The fused peephole LSTM cell: a C++ kernel for the cell's element-wise maths, forward and backward.

Compiled on first use with ``torch.utils.cpp_extension`` (gcc and ninja; about a minute, cached
in ``~/.cache/torch_extensions``). Where it cannot be built, :func:`available` is False and the
cells keep the eager PyTorch maths, which compute the same function (tests/nets/test_fused.py).
"""

from __future__ import annotations

import os
import shutil
import sys
import warnings
from functools import cache
from pathlib import Path

import torch

SOURCE = Path(__file__).with_name("fused_cell.cpp")
_EMPTY = torch.empty(0)


@cache
def extension():
    """The compiled kernel module, or None where it cannot be built."""
    from torch.utils.cpp_extension import load

    scripts = Path(sys.executable).parent  # pip's ninja lives beside the interpreter, maybe not on PATH
    if shutil.which("ninja") is None and (scripts / "ninja").exists():
        os.environ["PATH"] = f"{scripts}{os.pathsep}{os.environ.get('PATH', '')}"
    try:
        # -march=native is safe: the kernel is built on the machine that runs it
        return load(name="pvae_fused_cell", sources=[str(SOURCE)], verbose=False,
                    extra_cflags=["-O3", "-march=native", "-ffast-math", "-fopenmp-simd"], extra_ldflags=["-lmvec"])
    except Exception as err:  # noqa: BLE001 - any build failure falls back to the eager cell
        warnings.warn(f"fused LSTM cell unavailable, using the eager cell ({str(err).splitlines()[0]})", stacklevel=2)
        return None


def available() -> bool:
    return extension() is not None


class FusedCell(torch.autograd.Function):
    """(gates, c_prev, h_prev, peep, forget_bias, valid) -> (h, c); ``valid`` (E, B) keeps masked rows' state."""

    @staticmethod
    def forward(ctx, gates, c_prev, h_prev, peep, forget_bias, valid):
        peep = _EMPTY if peep is None else peep
        valid = _EMPTY if valid is None else valid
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


def set_fused(module: torch.nn.Module, enabled: bool = True) -> bool:
    """Use the fused kernel in every peephole cell of ``module`` (if it builds); returns whether it is on."""
    from pipeline.nets.peephole import PeepholeLSTMCell

    on = enabled and available()
    for cell in module.modules():
        if isinstance(cell, PeepholeLSTMCell):
            cell.fused = on
    return on

"""The pipeline's compiled kernels (pipeline/nets/fused_cell.cpp): their build, and the portable products.

One C++ module holds the fused LSTM's kernels (``pipeline.nets.fused`` wraps them for autograd) and the
matrix product of portable numerics (:func:`install_products`). It is compiled on first use with
``torch.utils.cpp_extension`` (a C++ compiler with OpenMP, and ninja; about a minute), and cached in
``~/.cache/torch_extensions``, one build per torch and Python version, numerics and compiler. Where it
cannot be built, :func:`available` is False: the LSTM keeps its eager maths (under portable numerics,
with ``train.fused`` on, a stage refuses instead: the eager cell computes the same function, not the
same bytes) and the products stay torch's (then MKL's COMPATIBLE branch, still portable, slower).

This module sits below the vision and the networks, which both use it (the CAEs' linear layers and
the recurrences' products go through the same product).
"""

from __future__ import annotations

import os
import re
import shutil
import sys
import warnings
from functools import cache
from pathlib import Path
from types import ModuleType

import torch

from pipeline import numerics

SOURCE = Path(__file__).with_name("nets") / "fused_cell.cpp"


def build(name: str = "pvae_fused_cell", source: Path = SOURCE) -> ModuleType:
    """Compile ``source`` (fused_cell.cpp; a benchmark may pass a variant of it) as the module ``name``.

    torch marks a build in progress with a plain ``lock`` file in the build folder, which a killed build
    leaves behind and on which every later build then waits forever. The build runs under an OS file
    lock of our own instead (released when its process dies): whoever holds it may remove that file.
    """
    from filelock import FileLock
    from torch.utils.cpp_extension import load

    scripts = Path(sys.executable).parent  # pip's ninja lives beside the interpreter, maybe not on PATH
    if shutil.which("ninja") is None and (scripts / "ninja").exists():
        os.environ["PATH"] = f"{scripts}{os.pathsep}{os.environ.get('PATH', '')}"
    mode = numerics.in_force()
    name = module_name(name)
    folder = build_folder(name)
    folder.mkdir(parents=True, exist_ok=True)
    with FileLock(str(folder.with_name(f"{name}.building"))):
        (folder / "lock").unlink(missing_ok=True)  # a killed build's: no build of ours runs now
        return load(name=name, sources=[str(source)], verbose=False, extra_cflags=numerics.kernel_flags(mode),
                    extra_ldflags=["-lmvec", "-fopenmp"], build_directory=str(folder))


def module_name(name: str = "pvae_fused_cell") -> str:
    """The module ``name`` as built here: one per numerics and C++ compiler (``$CXX``, else ``c++``, as torch
    builds with), each with its own flags and cache folder; one process cannot load two modules of one name."""
    compiler = re.sub(r"[^A-Za-z0-9]+", "_", Path(os.environ.get("CXX", "c++")).name)
    return f"{name}_{numerics.in_force()}_{compiler}"


def build_folder(name: str) -> Path:
    """Where the module ``name`` is built and cached: torch's extension root, one folder per torch and Python
    version (a module is built against both)."""
    from torch.utils.cpp_extension import get_default_build_root

    python = f"py{sys.version_info.major}{sys.version_info.minor}"
    return Path(get_default_build_root()) / f"pvae-torch-{torch.__version__}-{python}" / name


_UNAVAILABLE: list[str] = []  # why extension() found no kernels, once it has looked


@cache
def extension():
    """The compiled kernel module, or None where it cannot be built (the reason: :func:`unavailable_reason`)."""
    try:
        module = build()
    except Exception as err:  # noqa: BLE001 - any build failure falls back to the eager cell
        return _unavailable(f"the build failed: {_first_error(str(err))}")
    if not module.products_work():
        return _unavailable("this PyTorch build's brgemm kernel does not run here")
    # process-wide, for the recurrences' large per-iteration buffers: freed memory is kept for reuse
    # instead of being returned to the OS and faulted in again (fused_cell.cpp, keep_freed_memory)
    module.keep_freed_memory()
    return module


def _unavailable(reason: str) -> None:
    _UNAVAILABLE.append(reason)
    warnings.warn(f"fused LSTM cell unavailable, using the eager cell ({reason})", stacklevel=3)
    return None


def _first_error(message: str) -> str:
    """The compiler's first error line of a failed build (torch's message opens with the whole command)."""
    lines = [line.strip() for line in message.splitlines()[1:] if line.strip()]
    return next((line for line in lines if "error" in line.lower() or "not found" in line),
                lines[-1] if lines else message.strip() or "unknown error")


def available() -> bool:
    return extension() is not None


def unavailable_reason() -> str:
    """Why the kernels are unavailable ("" where they are available or were never looked for)."""
    return _UNAVAILABLE[-1] if extension() is None and _UNAVAILABLE else ""


# --- the products of portable numerics ---

_INSTALLED: list[torch.library.Library] = []


def install_products() -> bool:
    """Under portable numerics, route this process's float32 CPU ``mm``, ``addmm`` (every ``nn.Linear``),
    ``bmm`` and ``mv`` to :func:`products`; once per process. Returns whether they run there.

    torch computes these with MKL, whose blocking, and so the order of every sum, depends on the CPU (its
    maker, its caches) and the thread count. MKL's COMPATIBLE branch is documented as the same on every
    CPU but runs SSE2 code (PVAE-BERT's steps took 1.8x as long). :func:`products` is the kernels' own:
    oneDNN's brgemm at AVX2 on blocks of 64 x 64 outputs, one block per task, each output's K summed in
    even chunks of at most 64, one after another, so its results depend on the shapes alone. It is
    installed below autograd, so the backward products run there too; other dtypes keep torch's kernels
    (tests/nets/test_products.py: torch's values within float32 rounding, the same at any thread count).
    """
    if _INSTALLED:
        return True
    if numerics.in_force() != "portable" or not available():
        return False
    library = torch.library.Library("aten", "IMPL")
    with warnings.catch_warnings():  # "overriding a previously registered kernel": that is the point
        warnings.simplefilter("ignore")
        for name, kernel in (("mm", _mm), ("addmm", _addmm), ("bmm", _bmm), ("mv", _mv)):
            library.impl(name, kernel, "CPU")
    _INSTALLED.append(library)
    return True


def products(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(E, M, K) @ (E, K, N) in float32, in the order the shapes fix (``gemm`` in fused_cell.cpp)."""
    return extension().gemm(a, b)


def _float32(*tensors: torch.Tensor) -> bool:
    return all(t.dtype == torch.float32 for t in tensors)


def _mm(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    if not _float32(a, b):
        return torch.mm(a, b, out=a.new_empty((a.shape[0], b.shape[1])))  # mm.out: torch's own kernel
    return products(a.unsqueeze(0), b.unsqueeze(0))[0]


def _bmm(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    if not _float32(a, b):
        return torch.bmm(a, b, out=a.new_empty((a.shape[0], a.shape[1], b.shape[2])))
    return products(a, b)


def _mv(a: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    if not _float32(a, v):
        return torch.mv(a, v, out=a.new_empty(a.shape[0]))
    return products(a.unsqueeze(0), v.view(1, -1, 1))[0, :, 0]


def _addmm(bias: torch.Tensor, a: torch.Tensor, b: torch.Tensor, *, beta: float = 1, alpha: float = 1) -> torch.Tensor:
    if not _float32(bias, a, b):
        return torch.addmm(bias, a, b, beta=beta, alpha=alpha, out=a.new_empty((a.shape[0], b.shape[1])))
    product = _mm(a, b)
    if alpha != 1:
        product = product * alpha
    if beta == 0:  # the bias ignored, NaN included, as torch's addmm
        return product
    return product + (bias if beta == 1 else bias * beta)

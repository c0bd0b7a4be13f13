"""What the CPU kernels may depend on: ``portable`` numerics (the same bytes on every x86-64-v3 machine) or ``native``.

A float32 sum depends on its order, and the libraries under torch choose the order by the machine:
ATen and oneDNN by the widest vector unit the CPU has (AVX2, AVX-512, AMX), MKL by the CPU's maker and
vector unit, every parallel reduction by the thread count, and the fused kernels by the flags they
are compiled with. ``portable`` fixes each of these before torch loads:

- ATen's vectorised kernels and oneDNN's (convolutions, the fused kernels' brgemm products) are capped
  at AVX2, the x86-64-v3 level nearly every x86-64 CPU of the last decade has;
- torch's float32 matrix products run the pipeline's own (pipeline/kernels.py), in an order fixed by
  their shapes, and what still reaches MKL runs its COMPATIBLE branch, the one MKL documents as the same
  on Intel's CPUs and others (its AVX2 branch is taken on Intel CPUs only);
- MKL and OpenMP use exactly the threads they are given (no dynamic adjustment), and every stage runs
  a fixed thread count from the params, never "one per core";
- the fused kernels are compiled for x86-64-v3 without fast-math or floating-point contraction, and
  sum in an order written in the source, so any compiler gives the same values.

``native`` leaves all of that to the machine: each library's fastest path, the bytes of this CPU kind
and core count. The mode in force is recorded in every model's sidecar, selection record and report.
Environment variables are read once, when a library first runs, so :func:`apply` must come before
torch is imported; a process that imported torch first is refused rather than silently mixed.
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path
from typing import Literal

from pipeline.errors import PipelineError

Numerics = Literal["portable", "native"]
MODES: tuple[Numerics, ...] = ("portable", "native")

# What portable sets, before torch loads. Each library reads its variable once, on first use.
PORTABLE_ENV = {
    "ATEN_CPU_CAPABILITY": "avx2",  # ATen's vectorised kernels (default: the widest the CPU has)
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # oneDNN's kernels, the fused recurrences' products among them
    "MKL_CBWR": "COMPATIBLE",  # MKL's one branch that is the same on every maker's CPU
    "MKL_DYNAMIC": "FALSE",  # MKL uses the threads it is given, not fewer of its choosing
    "OMP_DYNAMIC": "FALSE",  # ... and so does OpenMP
}

# x86-64-v3 as /proc/cpuinfo names its features (abm: lzcnt); the fused kernels are compiled for it
X86_64_V3 = ("avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave")


class NumericsError(PipelineError):
    """Portable numerics cannot be had here (no AVX2, or torch already loaded with other settings)."""


def cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> set[str]:
    """The CPU's feature flags, as the kernel lists them (empty where there is no /proc/cpuinfo)."""
    try:
        text = cpuinfo.read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.partition(":")[2].split())
    return set()


def check_cpu(machine: str | None = None, flags: set[str] | None = None) -> None:
    """Refuse, in one line, a machine that cannot run the portable kernels."""
    machine = machine or platform.machine()
    if machine not in ("x86_64", "AMD64"):
        raise NumericsError(f"numerics: portable is defined for x86-64 CPUs; this machine is {machine}: "
                            "set numerics: native (its bytes are this machine's own)")
    missing = [f for f in X86_64_V3 if f not in (cpu_flags() if flags is None else flags)]
    if missing:
        raise NumericsError(f"numerics: portable needs an x86-64-v3 CPU (AVX2, FMA); this one lacks "
                            f"{', '.join(missing)}: set numerics: native (its bytes are this machine's own)")


def in_force() -> Numerics:
    """The numerics this process runs with: portable when every setting of :data:`PORTABLE_ENV` holds."""
    return "portable" if all(os.environ.get(k) == v for k, v in PORTABLE_ENV.items()) else "native"


def apply(mode: Numerics) -> Numerics:
    """Set ``mode`` up for this process and the processes it starts; returns the mode in force.

    Portable sets :data:`PORTABLE_ENV` (overriding what the shell had: a setting left to the machine
    would make the bytes the machine's). Native changes nothing: the libraries pick for this CPU, and
    whatever the shell set is theirs to read. Once torch is loaded its settings cannot change, so a
    request for portable in a process that loaded torch without them is refused.
    """
    if mode not in MODES:
        raise NumericsError(f"numerics: {mode!r} is not one of {', '.join(MODES)}")
    if mode == "native":
        return in_force()
    check_cpu()
    if "torch" in sys.modules:
        if in_force() != "portable":
            raise NumericsError("numerics: portable must be set up before torch is imported, and this process "
                                "imported torch first: call pipeline.numerics.apply('portable') before importing "
                                "torch, or set numerics: native")
        return "portable"
    os.environ.update(PORTABLE_ENV)
    return "portable"


def kernel_flags(mode: Numerics) -> list[str]:
    """The compiler flags of the fused kernels in ``mode``.

    Portable: for x86-64-v3 whatever this CPU has, with no fast-math and no contraction of a * b + c
    into one rounding (compilers differ in where they contract); -fno-math-errno and
    -fno-trapping-math change no value, they let loops with floor and comparisons vectorise.
    Native: this CPU's widest vectors and fast-math, the fastest build of the same maths.
    """
    if mode == "portable":
        return ["-O3", "-march=x86-64-v3", "-ffp-contract=off", "-fno-math-errno", "-fno-trapping-math", "-fopenmp"]
    return ["-O3", "-march=native", "-ffast-math", "-fopenmp"]

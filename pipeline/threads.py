"""Torch's CPU threads for a stage, set so that fresh processes repeat each other bit for bit."""

from __future__ import annotations

import os


def available_cores() -> int:
    """The cores this process may run on (its affinity: a taskset, a cgroup's cpuset, a SLURM job's cores)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):  # no affinity on this OS
        return os.cpu_count() or 1


def set_threads(threads: int = 0) -> int:
    """Run torch on ``threads`` CPU threads (0: one per core this process may use); returns the number set.

    Before that, one ``exp`` on this thread alone. PyTorch computes exp, log, tanh and their kin
    with MKL's vector maths (VML), split over its threads, and MKL sets that library up lazily, on
    its first call. When that first call comes from two threads at once, the second thread's share
    of it can come out of other code: in fresh processes on two threads, the latent noise's
    ``exp(log_variance / 2)`` of a training step differed in the half one thread computed (by
    about 4e-7, several ulp) in 3 of 12 processes, and training went on from there to other
    weights. Set up on one thread first, 20 of 20 agreed (docs/models.md, *Determinism*).
    """
    import torch

    torch.exp(torch.zeros(1))  # one element: computed on this thread only
    count = threads or available_cores()
    torch.set_num_threads(count)
    return count

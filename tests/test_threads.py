"""``set_threads``: the thread count it sets, and fresh processes whose first parallel exp agrees bit for bit."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

from pipeline.threads import available_cores, set_threads

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

# A fresh process's first VML call (exp) split over two threads, against the same exp on one thread.
# Without set_threads' set-up on one thread, 2-8 of 30 such processes printed False on the 2-core
# development machine (docs/models.md, *Determinism*): a guard that catches the race's return most of
# the time, and never fails where the set-up works.
FIRST_EXP = """
import pytest
import torch
from pipeline.threads import set_threads
set_threads(2)
x = torch.randn(3, 100, 50, generator=torch.Generator().manual_seed(0)) * 0.035
first = torch.exp(x)
torch.set_num_threads(1)
print(torch.equal(first, torch.exp(x)))
"""


def test_set_threads_sets_the_count_and_zero_means_one_per_core():
    before = torch.get_num_threads()
    try:
        assert set_threads(1) == 1 and torch.get_num_threads() == 1
        assert set_threads(0) == available_cores() == torch.get_num_threads()
    finally:
        torch.set_num_threads(before)


@pytest.mark.slow
def test_fresh_processes_compute_their_first_parallel_exp_as_one_thread_does():
    results = [subprocess.run([sys.executable, "-c", FIRST_EXP], capture_output=True, text=True,
                              check=True).stdout.strip() for _ in range(12)]
    assert results == ["True"] * 12

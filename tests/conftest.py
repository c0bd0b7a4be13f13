"""Shared fixtures: small real datasets simulated once per test session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pipeline import numerics

numerics.apply("portable")  # before torch loads: the tests run under the study's default numerics

from pipeline.config import DatasetConfig, SimulateConfig  # noqa: E402
from pipeline.sim.dataset import simulate_dataset  # noqa: E402

# Nothing in the tests may reach a hub.
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")


@pytest.fixture(autouse=True)
def _scheduling_kept():
    """No test may leave the test process real-time: every process started after would inherit it (a library
    that raised it once made a later single-core test wait past its limit)."""
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    yield
    after = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    if after != before:
        os.sched_setscheduler(0, before[0], os.sched_param(before[1]))
        pytest.fail(f"the test changed the process's scheduling from {before} to {after} (policy, priority)")



def small_dataset_config(**overrides) -> DatasetConfig:
    """One arrangement (red left, blue right) x the 6 fast actions x 1 repetition."""
    fields = dict(named_by="colour", groups=[["red", "green", "blue"]], arrangements=["red+blue"],
                  speeds=["fast"], repetitions=1, seed=7)
    fields.update(overrides)
    return DatasetConfig(**fields)


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory) -> Path:
    """A real simulated dataset of 6 fast episodes (recorded in one process)."""
    out = tmp_path_factory.mktemp("raw") / "small"
    simulate_dataset("small", small_dataset_config(), SimulateConfig(), out, workers=1)
    return out


@pytest.fixture(scope="session")
def small_lerobot(small_dataset, tmp_path_factory) -> Path:
    """The small dataset converted to LeRobot v3.0 (data files kept tiny so they roll over)."""
    from pipeline.config import ConvertConfig
    from pipeline.formats.convert import convert_dataset

    out = tmp_path_factory.mktemp("lerobot") / "small"
    convert_dataset(small_dataset, out, ConvertConfig(data_file_size_mb=0.2), workers=1)
    return out

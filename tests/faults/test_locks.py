"""One writer per output at a time, for every stage that writes one: a second run is refused in one line that
names the holder, and leaves the holder's output alone."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pipeline.files import output_lock
from tests.faults.common import assert_one_line_error, run_pvae
from tests.learn.common import DATASET, EXPERIMENT, FEATURES, write_params


@pytest.fixture
def project(learn_data, tmp_path) -> Path:
    """A project folder: params, the small converted dataset and its feature file (linked), nothing else."""
    write_params(tmp_path / "params.yaml")
    (tmp_path / "data" / "features" / DATASET).mkdir(parents=True)
    (tmp_path / "data" / "lerobot").symlink_to(learn_data / "lerobot", target_is_directory=True)
    name = f"{FEATURES}.parquet"
    (tmp_path / "data" / "features" / DATASET / name).symlink_to(learn_data / "features" / DATASET / name)
    return tmp_path


STAGES = {  # command -> the output it locks (its lock file is <output>.lock)
    "cae train": (["cae", "train", DATASET, "--kind", "regular"], f"models/cae/{DATASET}/regular"),
    "cae extract": (["cae", "extract", DATASET, "--kind", "regular"], f"data/features/{DATASET}/regular"),
    "train": (["train", EXPERIMENT], f"models/{EXPERIMENT}"),
    "evaluate": (["evaluate", EXPERIMENT], f"reports/latents/{EXPERIMENT}"),
    "execute": (["execute", EXPERIMENT], f"reports/execution/{EXPERIMENT}"),
    "report": (["report"], "reports/report"),
    "publish": (["publish", f"data/lerobot/{DATASET}", "--repo-id", "me/small", "--dry-run", "--out", "out"], "out"),
    "import-corpus": (["import-corpus", "corpus", "--out", "imported"], "imported"),
}


@pytest.mark.parametrize("stage", list(STAGES))
def test_a_second_writer_is_refused_naming_the_holder(project, stage):
    args, output = STAGES[stage]
    with output_lock(project / output):
        result = run_pvae(*args, cwd=project)
    assert_one_line_error(result, 2, f"{output}: another run is writing it (pid {os.getpid()} on host")
    assert not (project / output).exists()  # the refused run wrote nothing

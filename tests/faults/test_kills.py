"""Kills and Ctrl-C at seeded random moments of simulate, convert and train: the next run resumes, and what it
ends with is byte-identical to an uninterrupted run. Nothing finished is lost; nothing half-written is kept."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from pipeline.formats.mcap_episode import verify_episode
from tests.faults.common import ENV, REPO, assert_one_line_error, interrupt_when, pvae_command, run_pvae, tree_hashes
from tests.learn.common import EXPERIMENT, write_params

# each test starts, interrupts and resumes real runs several times; signals are CPython's own: run again on 3.12
pytestmark = [pytest.mark.slow, pytest.mark.versions]

SIMULATE = ["simulate", "small", "--objects", "red,green,blue", "--arrangement", "red+blue", "--speeds", "fast",
            "--repetitions", "1", "--seed", "7", "--workers", "2"]  # the conftest's small dataset, by the CLI


def _check_interrupted(result: subprocess.CompletedProcess, sig: int) -> None:
    """Ctrl-C: one line and exit 130; SIGTERM: one line and exit 143 (or a finished run, if the signal came after
    its end, or ended it while Python itself started)."""
    if sig == signal.SIGINT and result.returncode != 0:
        assert_one_line_error(result, 130, "interrupted")
    elif sig == signal.SIGTERM and result.returncode not in (0, -sig):
        assert_one_line_error(result, 143, "terminated (SIGTERM)")
    elif sig != signal.SIGINT:
        assert result.returncode in (-sig, 0), result.stderr[-2000:]


@pytest.mark.parametrize(("sig", "seed"), [(signal.SIGINT, 0), (signal.SIGKILL, 1), (signal.SIGTERM, 2),
                                           (signal.SIGINT, 3)])
def test_simulate_interrupted_twice_then_resumed_is_byte_identical(small_dataset, tmp_path, sig, seed):
    rng = np.random.default_rng(seed)
    out = tmp_path / "raw"
    (tmp_path / "none.yaml").write_text("# every field at its code default, as the fixture\n")
    args = [*SIMULATE, "--out", str(out), "--params", str(tmp_path / "none.yaml")]
    for _ in range(2):
        after = int(rng.integers(0, 5))  # finished episodes before the signal (0: while it starts)
        result = interrupt_when(args, lambda after=after: len(list(out.glob("episode_*.mcap"))) >= after,
                                float(rng.uniform(0, 0.8)), sig)
        _check_interrupted(result, sig)
        if result.returncode != 0:
            assert not (out / "manifest.json").exists()  # an interrupted run never looks complete
            if sig != signal.SIGKILL:
                assert not list(out.glob("*.tmp")) and not out.with_name("raw.lock.owner").exists()
        for path in out.glob("episode_*.mcap"):  # whatever is there is whole
            verify_episode(path)
    final = run_pvae(*args)
    assert final.returncode == 0, final.stderr
    reference = {p.name: p.read_bytes() for p in [*small_dataset.glob("episode_*.mcap"), small_dataset / "manifest.json"]}
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == reference


def test_ctrl_c_while_the_command_loads_is_one_line_at_every_moment(tmp_path):
    """A sweep of the start-up: Ctrl-C lands inside one import or another (pydantic's class set-up among them,
    which wraps a KeyboardInterrupt in its own error); every moment gives one line and exit 130."""
    args = ["convert", "small", "--raw", str(tmp_path / "raw"), "--out", str(tmp_path / "out"), "--params",
            "params.yaml"]
    interrupted = 0
    for delay in np.arange(0.0, 3.0, 0.02):
        result = interrupt_when(args, lambda: True, float(delay), signal.SIGINT)
        if "manifest.json: not found" in result.stderr:  # it had loaded and reached its first check
            break
        assert_one_line_error(result, 130, "interrupted")
        interrupted += 1
    assert interrupted >= 5, interrupted  # the sweep covered the start-up
    assert not (tmp_path / "out").exists()


def test_convert_interrupted_at_random_moments_never_touches_the_finished_dataset(small_dataset, tmp_path):
    out = tmp_path / "lerobot"
    args = ["convert", "small", "--raw", str(small_dataset), "--out", str(out), "--params", "params.yaml"]
    first = run_pvae(*args)
    assert first.returncode == 0, first.stderr
    reference = tree_hashes(out)
    rng = np.random.default_rng(0)
    for sig in [signal.SIGINT] * 4 + [signal.SIGKILL] * 3:  # Ctrl-C first: each starts from a clean folder
        result = interrupt_when(args, lambda: True, float(rng.uniform(0, 3.0)), sig)
        _check_interrupted(result, sig)
        assert tree_hashes(out) == reference  # the dataset of the earlier run, whole, whatever the moment
        if sig == signal.SIGINT:
            assert not out.with_name("lerobot.tmp").exists() and not out.with_name("lerobot.old").exists()
    last = run_pvae(*args)
    assert last.returncode == 0 and tree_hashes(out) == reference
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lerobot", "lerobot.lock"]


def _project(root: Path, learn_data: Path) -> Path:
    """A project folder whose training takes a few seconds and checkpoints every 20 steps."""
    root.mkdir()
    write_params(root / "params.yaml", {"train.iterations": 300, "train.checkpoint_every": 20, "train.log_every": 20})
    (root / "data").symlink_to(learn_data, target_is_directory=True)
    return root


def _weights(root: Path) -> dict[str, str]:
    return {k: v for k, v in tree_hashes(root / "models").items() if not Path(k).name.startswith(".checkpoint")}


def test_train_killed_at_random_moments_resumes_to_the_same_weights(learn_data, tmp_path):
    args = ["train", EXPERIMENT, "--method", "pvae"]  # both folds, one 2-member ensemble
    whole = _project(tmp_path / "whole", learn_data)
    assert run_pvae(*args, cwd=whole).returncode == 0
    resumed = _project(tmp_path / "resumed", learn_data)
    checkpoints = resumed / "models" / EXPERIMENT
    rng = np.random.default_rng(0)
    for sig in (signal.SIGKILL, signal.SIGINT, signal.SIGTERM):
        result = interrupt_when(args, lambda: bool(list(checkpoints.glob(".checkpoint-*.safetensors"))),
                                float(rng.uniform(0, 1.0)), sig, cwd=resumed)
        _check_interrupted(result, sig)
        assert not list(checkpoints.rglob("*.tmp")) or sig == signal.SIGKILL
    final = run_pvae(*args, cwd=resumed)
    assert final.returncode == 0, final.stderr
    assert _weights(resumed) == _weights(whole) and _weights(whole)
    assert not list(checkpoints.glob(".checkpoint-*"))


def _worker_pids(parent: int) -> list[int]:
    """The pool's worker processes among ``parent``'s children (not multiprocessing's resource tracker)."""
    children = Path(f"/proc/{parent}/task/{parent}/children")
    pids = [int(p) for p in children.read_text().split()] if children.exists() else []
    return [p for p in pids if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()]


def test_a_worker_killed_mid_episode_is_one_line_and_the_rerun_is_identical(small_dataset, tmp_path):
    out = tmp_path / "raw"
    (tmp_path / "none.yaml").write_text("# every field at its code default, as the fixture\n")
    args = [*SIMULATE, "--out", str(out), "--params", str(tmp_path / "none.yaml")]
    proc = subprocess.Popen(pvae_command(*args), cwd=REPO, env=ENV, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list(out.glob("episode_*.mcap")) and time.monotonic() < deadline:  # the workers are recording
        time.sleep(0.02)
    victim = _worker_pids(proc.pid)[0]
    os.kill(victim, signal.SIGKILL)
    result = subprocess.CompletedProcess(args, proc.wait(timeout=120), "", proc.stderr.read())
    assert_one_line_error(result, 2, "a worker process died (killed, or out of memory)")
    assert not (out / "manifest.json").exists()
    final = run_pvae(*args)
    assert final.returncode == 0, final.stderr
    for path in [*small_dataset.glob("episode_*.mcap"), small_dataset / "manifest.json"]:
        assert (out / path.name).read_bytes() == path.read_bytes(), path.name

"""Recording on Ray (pipeline/engines.py): the same bytes as the local pool, on a local instance and on a
simulated two-node cluster, with a worker killed mid-episode; an unreachable cluster is one line."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from pipeline.config import SimulateConfig
from pipeline.sim.dataset import simulate_dataset
from tests.conftest import small_dataset_config
from tests.ray_tasks import running_task_pids, signal_dispositions

REPO = Path(__file__).resolve().parents[2]


def _same_files(out: Path, reference: Path) -> None:
    names = sorted(p.name for p in reference.iterdir())
    assert sorted(p.name for p in out.iterdir()) == names
    for name in names:
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name


@pytest.mark.slow
def test_a_local_ray_instance_records_the_same_bytes_as_the_local_pool(small_dataset, tmp_path):
    simulate_dataset("small", small_dataset_config(), SimulateConfig(), tmp_path / "ray", workers=2, engine="ray")
    _same_files(tmp_path / "ray", small_dataset)


@pytest.mark.slow
def test_a_two_node_cluster_records_the_same_bytes_with_a_worker_killed_mid_episode(small_dataset, tmp_path):
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    killed: list[int] = []

    def kill_one_worker() -> None:
        deadline = time.monotonic() + 120
        while not killed and time.monotonic() < deadline:
            pids = running_task_pids()
            if pids and list((tmp_path / "ray").glob("episode_*.mcap")):  # mid-run: some done, some running
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
            time.sleep(0.05)

    killer = threading.Thread(target=kill_one_worker)
    try:
        killer.start()
        simulate_dataset("small", small_dataset_config(), SimulateConfig(), tmp_path / "ray", workers=2,
                         engine="ray", address=cluster.address)
    finally:
        killer.join()
        cluster.shutdown()
    assert killed, "no worker was running a task to kill"
    _same_files(tmp_path / "ray", small_dataset)


def test_an_unreachable_cluster_is_one_line(tmp_path):
    (tmp_path / "none.yaml").write_text("# every field at its code default\n")
    result = subprocess.run([sys.executable, "-m", "pipeline", "simulate", "small", "--objects", "red,green,blue",
                             "--engine", "ray", "--address", "127.0.0.1:1", "--out", str(tmp_path / "raw"),
                             "--params", str(tmp_path / "none.yaml")], cwd=REPO, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "error: cannot reach the Ray cluster at '127.0.0.1:1': Connection refused" in result.stderr


def test_local_workers_ignore_ctrl_c_but_not_sigterm():
    """Ctrl-C is the command's alone; SIGTERM must still end a worker, or a pool that stops its workers with it
    (multiprocessing.Pool.terminate) would wait for them forever."""
    from pipeline.engines import run_tasks
    from pipeline.interrupts import take_sigterm

    take_sigterm()  # as the command does: its own SIGTERM handler must not reach the workers
    try:
        seen = set(run_tasks(signal_dispositions, [(i,) for i in range(4)], engine="local", workers=2))
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    assert seen == {("ignored", "default")}

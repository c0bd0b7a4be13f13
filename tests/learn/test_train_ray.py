"""Training on Ray (``pvae train --engine ray``): each group one task, the same bytes as training here, on a
local instance and on a simulated cluster that loses the node running the task mid-training."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from pipeline.learn import stages
from pipeline.workspace import Workspace
from tests.learn.common import EXPERIMENT, write_params
from tests.ray_tasks import parent_pid, running_task_pids


def _workspace(root: Path, learn_data: Path) -> Workspace:
    root.mkdir()
    write_params(root / "params.yaml")
    (root / "data").symlink_to(learn_data, target_is_directory=True)
    return Workspace(data=root / "data", models=root / "models", reports=root / "reports",
                     params_file=root / "params.yaml")


def _same_models(models: Path, reference: Path) -> None:
    names = sorted(p.relative_to(reference) for p in (reference / EXPERIMENT).rglob("fold-*"))
    assert names and sorted(p.relative_to(models) for p in (models / EXPERIMENT).rglob("fold-*")) == names
    for name in names:
        assert (models / name).read_bytes() == (reference / name).read_bytes(), name


@pytest.mark.slow
def test_ray_trains_the_same_bytes_on_a_local_instance(trained, learn_data, tmp_path):
    ws = _workspace(tmp_path / "project", learn_data)
    result = stages.train(ws, EXPERIMENT, engine="ray", workers=2)
    assert [g.runs for g in result.groups] == [len(trained.runs)]
    _same_models(ws.models, trained.models)
    assert (ws.reports / "train" / f"{EXPERIMENT}.csv").exists()


@pytest.mark.slow
def test_ray_trains_the_same_bytes_when_the_node_training_a_group_is_removed(trained, learn_data, tmp_path):
    """A head without CPUs and two worker nodes; once the group has written a checkpoint, the node running it
    is removed (its raylet and workers killed): Ray runs the task again on the other node, which resumes."""
    from ray.cluster_utils import Cluster

    ws = _workspace(tmp_path / "project", learn_data)
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    nodes = [cluster.add_node(num_cpus=1) for _ in range(2)]
    raylets = {node.all_processes["raylet"][0].process.pid: node for node in nodes}
    removed = []

    def remove_the_training_node() -> None:
        deadline = time.monotonic() + 300
        while not removed and time.monotonic() < deadline:
            if list((ws.models / EXPERIMENT).glob(".checkpoint-*")):
                for pid in running_task_pids():
                    if parent_pid(pid) in raylets:
                        cluster.remove_node(raylets[parent_pid(pid)], allow_graceful=False)
                        removed.append(pid)
                        return
            time.sleep(0.01)

    remover = threading.Thread(target=remove_the_training_node)
    try:
        remover.start()
        stages.train(ws, EXPERIMENT, engine="ray", address=cluster.address)
    finally:
        remover.join()
        cluster.shutdown()
    assert removed, "the group never ran past a checkpoint on a worker node"
    _same_models(ws.models, trained.models)


@pytest.mark.slow
def test_a_cae_trained_as_a_ray_task_is_the_same_bytes_as_one_trained_here(learn_data, tmp_path):
    from pipeline.vision.cli import _train_remotely, train_task

    overrides = {"cae.iterations": 3, "cae.batch_size": 20, "cae.held_out_repetitions": 0}  # one repetition
    ws = _workspace(tmp_path / "project", learn_data)
    local = train_task(ws, "small", "regular", overrides)
    files = [local.weights, local.weights.with_suffix(".json")]
    here = [f.read_bytes() for f in files]
    for f in files:
        f.unlink()
    remote = _train_remotely(ws, "small", "regular", overrides, "ray", None, 2)
    assert remote.weights == local.weights
    assert [f.read_bytes() for f in files] == here

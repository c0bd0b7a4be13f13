"""Sharded conversion (pipeline/formats/shards.py): shards converted apart, by the engines or as separate jobs,
merge into the bytes of a one-pass conversion; a shard is a dataset of its own; bad sets of shards are one line."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.config import ConvertConfig
from pipeline.formats.convert import convert_dataset, convert_in_shards, convert_shard
from pipeline.formats.shards import Shard, ShardError, merge_shards, read_shard
from pipeline.formats.validate import validate_dataset
from tests.ray_tasks import parent_pid, running_task_pids

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

REPO = Path(__file__).resolve().parents[2]
SMALL_FILES = ConvertConfig(data_file_size_mb=0.2)  # the small_lerobot fixture's: data files roll over mid-shard


def same_folder(out: Path, reference: Path) -> None:
    """Every file of ``reference`` and no other, byte for byte."""
    names = sorted(p.relative_to(reference) for p in reference.rglob("*") if p.is_file())
    assert sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file()) == names
    for name in names:
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name


@pytest.mark.parametrize("shards", [2, 4, 6])
def test_shards_merge_into_the_bytes_of_one_pass(small_dataset, small_lerobot, tmp_path, shards):
    summary = convert_in_shards(small_dataset, tmp_path / "out", SMALL_FILES, shards, workers=2)
    same_folder(tmp_path / "out", small_lerobot)
    assert summary.episodes == 6 and len(list((small_lerobot / "data").rglob("*.parquet"))) > 1
    assert not (tmp_path / "out.shards").exists()  # removed once merged


def test_a_shard_is_a_dataset_of_its_own_numbered_from_zero(small_dataset, tmp_path):
    convert_dataset(small_dataset, tmp_path / "s", SMALL_FILES, shard=Shard(1, 3))
    shard = read_shard(tmp_path / "s")
    assert shard.record["first_episode"] == 2 and shard.info["total_episodes"] == 2
    assert validate_dataset(tmp_path / "s", small_dataset) == []  # checked against episodes 2 and 3 of the manifest
    from pipeline.formats.lerobot import read_episodes

    episodes = read_episodes(tmp_path / "s")
    assert [e["episode_index"] for e in episodes] == [0, 1]
    manifest = json.loads((small_dataset / "manifest.json").read_text())
    assert [e["description"] for e in episodes] == [e["description"] for e in manifest["episodes"][2:4]]


def _pvae(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


def test_one_shard_per_job_then_merge_shards_is_the_one_pass_dataset(small_dataset, small_lerobot, tmp_path):
    """What a SLURM array does: each job converts its own shard (here in reverse order) to the default
    shard folder, and one job merges them; the commands as docs/scale.md gives them."""
    (tmp_path / "params.yaml").write_text("convert:\n  data_file_size_mb: 0.2\n")
    shard_job = ["convert", "small", "--raw", str(small_dataset), "--shard"]
    for k in (2, 1, 0):
        result = _pvae(*shard_job, f"{k}/3", cwd=tmp_path)
        assert result.returncode == 0, result.stderr
    again = _pvae(*shard_job, "1/3", cwd=tmp_path)
    assert "kept: finished earlier with the same settings" in " ".join(again.stderr.split())  # no work twice
    assert sorted(p.name for p in (tmp_path / "data/lerobot/small.shards").glob("*/")) == [
        "shard-00000-of-00003", "shard-00001-of-00003", "shard-00002-of-00003"]
    result = _pvae("merge-shards", "small", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    same_folder(tmp_path / "data/lerobot/small", small_lerobot)


def test_a_finished_shard_is_kept_and_one_of_other_settings_is_written_again(small_dataset, small_lerobot, tmp_path):
    folder = tmp_path / "out.shards"
    kept = convert_shard(small_dataset, folder / Shard(0, 3).name, SMALL_FILES, Shard(0, 3), None)
    stale = convert_shard(small_dataset, folder / Shard(1, 3).name, ConvertConfig(data_file_size_mb=0.2,
                                                                                   png_compress_level=0),
                          Shard(1, 3), None)
    seen = []
    convert_in_shards(small_dataset, tmp_path / "out", SMALL_FILES, 3, on_shard=seen.append)
    assert not kept.kept and stale.episodes == 2
    assert [s.kept for s in sorted(seen, key=lambda s: s.output.name)] == [True, False, False]
    same_folder(tmp_path / "out", small_lerobot)


@pytest.fixture
def three_shards(small_dataset, tmp_path) -> list[Path]:
    folders = [tmp_path / "shards" / str(k) for k in range(3)]
    for k, folder in enumerate(folders):
        convert_dataset(small_dataset, folder, SMALL_FILES, shard=Shard(k, 3))
    return folders


def _other_settings(folders: list[Path], small_dataset: Path) -> str:
    shutil.rmtree(folders[1])
    convert_dataset(small_dataset, folders[1], ConvertConfig(png_compress_level=3), shard=Shard(1, 3))
    return f"{folders[1]}: its settings differ from those of {folders[0]}"


def _moved_slice(folders: list[Path], small_dataset: Path) -> str:
    shutil.rmtree(folders[1])
    convert_dataset(small_dataset, folders[1], SMALL_FILES, limit=5, shard=Shard(1, 3))  # episodes 1-2 of 5
    return f"{folders[1]}: holds episodes from 1 (2 of them), expected from 2"


@pytest.mark.parametrize("case, message", [
    ("missing", "shard 2/3 is missing (1 of 3 missing)"),
    ("twice", "shard 0/3 is given twice"),
    ("other settings", None),
    ("moved slice", None),
    ("a dataset", "a dataset, not a shard (meta/pvae.json has no 'shard')"),
])
def test_shards_that_do_not_make_one_dataset_are_refused_by_name(three_shards, small_dataset, small_lerobot,
                                                                 tmp_path, case, message):
    folders = list(three_shards)
    if case == "missing":
        folders = folders[:2]
    elif case == "twice":
        folders = [folders[0], *folders[:2]]
    elif case == "other settings":
        message = _other_settings(folders, small_dataset)
    elif case == "moved slice":
        message = _moved_slice(folders, small_dataset)
    else:
        folders[2] = small_lerobot
    with pytest.raises(ShardError) as err:
        merge_shards(folders, tmp_path / "merged")
    assert message in str(err.value) and not (tmp_path / "merged").exists()


def test_merge_shards_names_a_bad_shard_in_one_line(three_shards, tmp_path):
    result = _pvae("merge-shards", "small", str(three_shards[0]), str(three_shards[2]), "--out",
                   str(tmp_path / "merged"))
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert result.stderr.strip() == "error: shard 1/3 is missing (1 of 3 missing)"


@pytest.mark.parametrize("shard, message", [("3/2", "shard '3/2': expected K/N with 0 <= K < N, e.g. 0/8"),
                                            ("7/9", "shard 7/9: 6 episodes make at most 6 shards")])
def test_a_shard_that_cannot_be_is_one_line(small_dataset, tmp_path, shard, message):
    result = _pvae("convert", "small", "--raw", str(small_dataset), "--shard", shard, "--out", str(tmp_path / "s"))
    assert result.returncode == 2 and result.stderr.strip() == f"error: {message}", result.stderr
    assert not (tmp_path / "s").exists()


@pytest.mark.slow
def test_ray_converts_the_same_bytes_on_a_local_instance(small_dataset, small_lerobot, tmp_path):
    convert_in_shards(small_dataset, tmp_path / "out", SMALL_FILES, 3, engine="ray", workers=2)
    same_folder(tmp_path / "out", small_lerobot)


@pytest.mark.slow
def test_ray_converts_the_same_bytes_when_a_node_dies_mid_run(small_dataset, small_lerobot, tmp_path):
    """A simulated cluster of a head and two worker nodes; one worker node is removed (its raylet and its
    workers killed) while it runs a shard, once another shard is done: that shard runs again elsewhere."""
    import threading
    import time

    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    doomed = cluster.add_node(num_cpus=1)
    cluster.add_node(num_cpus=1)
    raylet = doomed.all_processes["raylet"][0].process.pid
    removed = []

    def remove_the_node_mid_shard() -> None:
        deadline = time.monotonic() + 180
        while not removed and time.monotonic() < deadline:
            done = any((tmp_path / "out.shards").glob("shard-*/meta/info.json"))
            if done and any(parent_pid(pid) == raylet for pid in running_task_pids()):
                cluster.remove_node(doomed, allow_graceful=False)
                removed.append(doomed)
            time.sleep(0.02)

    remover = threading.Thread(target=remove_the_node_mid_shard)
    try:
        remover.start()
        convert_in_shards(small_dataset, tmp_path / "out", SMALL_FILES, 6, engine="ray", address=cluster.address)
    finally:
        remover.join()
        cluster.shutdown()
    assert removed, "the node never ran a shard while another was done"
    same_folder(tmp_path / "out", small_lerobot)



def test_a_corrupt_episode_in_one_shard_is_named_and_the_finished_shards_are_kept(small_dataset, tmp_path):
    from pipeline.formats.convert import ConversionError

    raw = tmp_path / "raw"
    shutil.copytree(small_dataset, raw)
    victim = raw / json.loads((raw / "manifest.json").read_text())["episodes"][4]["file"]
    good = victim.read_bytes()
    victim.write_bytes(good[: len(good) // 2])  # truncated: the last of three shards cannot be read
    with pytest.raises(ConversionError, match=str(victim)):
        convert_in_shards(raw, tmp_path / "out", SMALL_FILES, 3, workers=2)
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in (tmp_path / "out.shards").glob("*/")) == ["shard-00000-of-00003",
                                                                          "shard-00001-of-00003"]
    victim.write_bytes(good)
    seen = []
    convert_in_shards(raw, tmp_path / "out", SMALL_FILES, 3, workers=2, on_shard=seen.append)
    assert sorted(s.kept for s in seen) == [False, True, True]
    convert_dataset(raw, tmp_path / "one", SMALL_FILES)  # its meta/pvae.json names this copy as the source
    same_folder(tmp_path / "out", tmp_path / "one")

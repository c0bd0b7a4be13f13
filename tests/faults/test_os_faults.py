"""What the operating system refuses — a full disk, a read-only folder — on a real, small tmpfs: one line naming
the path and the cause, exit 2, no traceback, no temporary file left, and nothing finished touched."""

from __future__ import annotations

import hashlib

from tests.faults.common import assert_one_line_error, run_on_small_filesystem, tree_hashes

NO_SPACE = "no space left on the device; finished outputs are kept and no temporary file is left"
READ_ONLY = "the file system is read-only; finished outputs are kept"
SIMULATE = ["simulate", "small", "--objects", "red,green,blue", "--arrangement", "red+blue", "--speeds", "fast",
            "--repetitions", "1", "--seed", "7", "--workers", "2"]  # the conftest's small dataset, by the CLI


def test_convert_onto_a_full_disk(small_dataset, tmp_path):
    fs = tmp_path / "fs"
    result, left = run_on_small_filesystem(fs, "200k", ["convert", "small", "--raw", str(small_dataset), "--out",
                                                         str(fs / "out"), "--params", "params.yaml"])
    assert_one_line_error(result, 2, f"{fs / 'out'}: {NO_SPACE}")
    assert set(left) == {"out.lock"}  # no half dataset, no out.tmp


def test_convert_over_a_dataset_on_a_read_only_file_system_leaves_it_whole(small_dataset, small_lerobot, tmp_path):
    fs = tmp_path / "fs"
    result, left = run_on_small_filesystem(fs, "20m", ["convert", "small", "--raw", str(small_dataset), "--out",
                                                        str(fs / "out"), "--params", "params.yaml"],
                                           seed={"out": small_lerobot}, read_only=True)
    assert_one_line_error(result, 2, READ_ONLY, str(fs / "out.lock"))
    assert left == {f"out/{k}": v for k, v in tree_hashes(small_lerobot).items()}


def test_a_failed_swap_over_a_read_only_bind_mount_removes_its_new_copy(small_dataset, small_lerobot, tmp_path):
    """The new dataset is complete in ``<out>.tmp`` but the old one, a read-only mount of its own, cannot be moved
    aside: one line, the old dataset whole, and no ``.tmp`` copy left behind on any rerun."""
    fs = tmp_path / "fs"
    args = ["convert", "small", "--raw", str(small_dataset), "--out", str(fs / "out"), "--params", "params.yaml"]
    result, left = run_on_small_filesystem(fs, "20m", args, seed={"out": small_lerobot}, bind_read_only=("out",))
    assert_one_line_error(result, 2, f"{fs / 'out'}: ", "finished outputs are kept and no temporary file is left")
    assert left == {**{f"out/{k}": v for k, v in tree_hashes(small_lerobot).items()}, "out.lock": left["out.lock"]}


def test_simulate_onto_a_full_disk_keeps_the_episodes_it_finished(small_dataset, tmp_path):
    fs = tmp_path / "fs"
    (tmp_path / "none.yaml").write_text("# every field at its code default, as the fixture\n")
    result, left = run_on_small_filesystem(fs, "350k", [*SIMULATE, "--out", str(fs / "raw"), "--params",
                                                      str(tmp_path / "none.yaml")])
    assert_one_line_error(result, 2, f"{fs / 'raw'}/episode_0000", NO_SPACE)
    finished = {f"raw/{p.name}": hashlib.sha256(p.read_bytes()).hexdigest() for p in small_dataset.glob("*.mcap")}
    episodes = {k: v for k, v in left.items() if k.endswith(".mcap")}
    assert episodes and set(left) - set(episodes) <= {"raw.lock"}  # no .tmp, no manifest
    assert all(finished[k] == v for k, v in episodes.items())  # every file left is a whole, correct episode


def test_an_atomically_written_file_gets_a_plain_files_mode(tmp_path):
    """safetensors creates its file private (0600); the output gets the mode open() would give it."""
    import os

    import torch
    from safetensors.torch import save_file

    from pipeline.files import atomic_path

    plain = tmp_path / "plain"
    plain.write_text("x")
    with atomic_path(tmp_path / "weights.safetensors") as tmp:
        save_file({"w": torch.zeros(2)}, tmp)
    assert os.stat(tmp_path / "weights.safetensors").st_mode & 0o777 == os.stat(plain).st_mode & 0o777

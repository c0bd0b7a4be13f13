"""A stage replaces only what it wrote: a user's folder, a plain file, the stage's own input or a folder that
holds it is refused with one line and left byte-identical; a symlink is written through, never replaced;
the lock is the real path's, whatever the spelling. Run through the CLI, as a user runs it."""

from __future__ import annotations

import json
import shutil
import signal

import pytest

from pipeline.files import output_lock
from pipeline.outputs import DATASET, RAW, OutputRefused, check_owned
from pipeline.sim.dataset import check_settings
from tests.faults.common import assert_one_line_error, interrupt_when, run_pvae, tree_hashes

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

CONVERT = ["convert", "small", "--params", "params.yaml"]
SIMULATE = ["simulate", "small", "--objects", "red,green,blue", "--arrangement", "red+blue", "--speeds", "fast",
            "--repetitions", "1", "--seed", "7", "--workers", "1"]  # the conftest's small dataset, by the CLI


def _user_folder(folder):
    (folder / "sub").mkdir(parents=True)
    (folder / "thesis.txt").write_text("three years of work\n")
    (folder / "sub" / "y").write_bytes(b"\x00\x01")
    return folder


def _everything(folder):
    """{relative path: sha256} of every file below ``folder``, and the names beside it (no .old, no .tmp)."""
    return tree_hashes(folder), sorted(p.name for p in folder.parent.iterdir())


def test_convert_into_a_folder_of_user_files_is_refused_and_touches_nothing(small_dataset, tmp_path):
    out = _user_folder(tmp_path / "mine")
    before = _everything(out)
    result = run_pvae(*CONVERT, "--raw", str(small_dataset), "--out", str(out))
    assert_one_line_error(result, 2, f"--out {out}: holds files that are not a dataset of `pvae convert` (sub, "
                                     "thesis.txt); nothing was touched")
    assert result.stderr.startswith("error: ")  # the first thing it prints: no progress bar before it
    assert _everything(out) == (before[0], ["mine", "mine.lock"])


def test_convert_into_a_dataset_that_also_holds_user_files_is_refused(small_dataset, small_lerobot, tmp_path):
    out = tmp_path / "ds"
    shutil.copytree(small_lerobot, out)
    (out / "notes.md").write_text("mine\n")
    before = tree_hashes(out)
    result = run_pvae(*CONVERT, "--raw", str(small_dataset), "--out", str(out))
    assert_one_line_error(result, 2, "is a dataset of `pvae convert` but also holds notes.md, which it would delete")
    assert tree_hashes(out) == before


@pytest.mark.parametrize("where", ["raw", "parent", "inside"])
def test_convert_onto_its_own_input_is_refused_and_the_recording_is_untouched(small_dataset, tmp_path, where):
    raw = tmp_path / "work" / "raw"
    shutil.copytree(small_dataset, raw)
    (tmp_path / "work" / "notes.txt").write_text("mine\n")
    out = {"raw": raw, "parent": raw.parent, "inside": raw / "lerobot"}[where]
    before = tree_hashes(tmp_path / "work")
    result = run_pvae(*CONVERT, "--raw", str(raw), "--out", str(out))
    line = {"raw": "is the stage's own input", "parent": "holds the stage's input", "inside": "lies inside the stage's input"}
    assert_one_line_error(result, 2, f"--out {out}: {line[where]}")
    assert tree_hashes(tmp_path / "work") == before
    assert sorted(p.name for p in (tmp_path / "work").iterdir()) == ["notes.txt", "raw"]  # no lock, no .tmp, no .old


def test_convert_onto_a_plain_file_is_refused_and_the_file_stays(small_dataset, tmp_path):
    out = tmp_path / "report.pdf"
    out.write_bytes(b"%PDF-1.7 mine")
    result = run_pvae(*CONVERT, "--raw", str(small_dataset), "--out", str(out))
    assert_one_line_error(result, 2, f"--out {out}: is a file, not a dataset of `pvae convert`")
    assert out.read_bytes() == b"%PDF-1.7 mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.pdf", "report.pdf.lock"]


def test_convert_through_a_symlink_writes_its_target_and_keeps_the_link(small_dataset, tmp_path):
    target = tmp_path / "disk" / "ds"
    target.parent.mkdir()
    link = tmp_path / "ds"
    link.symlink_to(target, target_is_directory=True)
    for out in (tmp_path / "direct" / "ds", link):
        result = run_pvae(*CONVERT, "--raw", str(small_dataset), "--out", str(out))
        assert result.returncode == 0, result.stderr
    assert link.is_symlink() and link.resolve() == target.resolve()
    assert tree_hashes(target) == tree_hashes(tmp_path / "direct" / "ds")  # the bytes of a dataset written directly
    assert sorted(p.name for p in target.parent.iterdir()) == ["ds", "ds.lock"]  # the lock is the target's
    assert sorted(p.name for p in tmp_path.iterdir()) == ["direct", "disk", "ds"]  # no .old, no lock of the link


def test_convert_through_a_symlink_to_a_user_folder_is_refused(small_dataset, tmp_path):
    target = _user_folder(tmp_path / "mine")
    link = tmp_path / "link"
    link.symlink_to(target, target_is_directory=True)
    before = tree_hashes(target)
    result = run_pvae(*CONVERT, "--raw", str(small_dataset), "--out", str(link))
    assert_one_line_error(result, 2, f"--out {target.resolve()}: holds files that are not a dataset")
    assert tree_hashes(target) == before and link.is_symlink()


def test_two_spellings_of_one_folder_share_one_lock(tmp_path):
    """`simulate --out w/rs3` holds the lock; `simulate --out w/rs3link` (a link to it) is refused, naming it."""
    real = tmp_path / "w" / "rs3"
    real.mkdir(parents=True)
    link = tmp_path / "w" / "rs3link"
    link.symlink_to(real, target_is_directory=True)
    with output_lock(real):
        result = run_pvae(*SIMULATE, "--out", str(link))
    assert_one_line_error(result, 2, f"{real.resolve()}: another run is writing it (pid ")
    assert list(real.iterdir()) == []


def test_simulating_over_a_finished_recording_with_other_settings_needs_overwrite(small_dataset, tmp_path):
    raw = tmp_path / "raw"
    shutil.copytree(small_dataset, raw)
    before = tree_hashes(raw)
    result = run_pvae(*[a if a != "7" else "8" for a in SIMULATE], "--out", str(raw))  # another seed
    assert_one_line_error(result, 2, f"{raw}: holds a finished recording with other settings (6 episodes, seed 7",
                          "give --overwrite to delete it")
    assert result.stderr.startswith("error: ")  # refused before any progress is drawn
    assert tree_hashes(raw) == before
    manifest = json.loads((raw / "manifest.json").read_text())
    check_settings(raw, manifest["config_hash"])  # its own settings: a resume, not refused
    check_settings(raw, "0123456789abcdef", overwrite=True)  # said so: allowed


def test_an_unfinished_recording_with_other_settings_is_refused_too(small_dataset, tmp_path):
    raw = tmp_path / "raw"
    raw.mkdir()
    shutil.copy(small_dataset / "episode_000000.mcap", raw)
    with pytest.raises(OutputRefused, match="1 episode\\(s\\) of an unfinished recording with other settings"):
        check_settings(raw, "0123456789abcdef")


def test_each_output_kind_knows_what_it_wrote(small_dataset, small_lerobot, tmp_path):
    check_owned(small_lerobot, DATASET)
    check_owned(small_dataset, RAW)
    check_owned(tmp_path / "new", DATASET)  # nothing there yet
    (tmp_path / "empty").mkdir()
    check_owned(tmp_path / "empty", RAW)
    with pytest.raises(OutputRefused, match="not a recording of `pvae simulate`"):
        check_owned(small_lerobot, RAW)
    with pytest.raises(OutputRefused, match="not a dataset of `pvae convert`"):
        check_owned(small_dataset, DATASET)


def test_sigterm_is_one_line_exit_143_and_leaves_no_temporary_file(small_dataset, tmp_path):
    out = tmp_path / "lerobot"
    args = [*CONVERT, "--raw", str(small_dataset), "--out", str(out)]
    result = interrupt_when(args, lambda: out.with_name("lerobot.tmp").exists(), 0.3, signal.SIGTERM)
    if result.returncode == 0:
        pytest.fail("the conversion ended before the signal; the test needs it mid-way")
    assert_one_line_error(result, 143, "terminated (SIGTERM): finished outputs are kept")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lerobot.lock"]  # no .tmp, no .lock.owner

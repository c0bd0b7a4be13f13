import subprocess
import sys

import pytest
import yaml

from pipeline.formats.hub import PublishError, build_publish_folder, upload_folder
from pipeline.outputs import OutputRefused

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)


def _card(folder):
    text = (folder / "README.md").read_text()
    _, header, body = text.split("---\n", 2)
    return yaml.safe_load(header), body


def test_dry_run_folder_holds_the_dataset_and_its_card(small_lerobot, tmp_path):
    out = tmp_path / "publish"
    result = subprocess.run([sys.executable, "-m", "pipeline", "publish", str(small_lerobot),
                             "--repo-id", "someone/pvae-small", "--dry-run", "--out", str(out)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    names = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    expected = sorted(str(p.relative_to(small_lerobot)) for p in small_lerobot.rglob("*") if p.is_file())
    assert names == sorted(expected + [".pvae-publish"])  # the marker is not uploaded; the card is written anew
    header, body = _card(out)
    assert header["license"] and header["task_categories"] == ["robotics"]
    assert "LeRobot" in header["tags"]
    assert header["configs"][0]["data_files"][0]["path"] == "data/*/*.parquet"
    features = {f["name"]: f for f in header["dataset_info"]["features"]}
    assert features["observation.images.head"]["dtype"] == "image"
    assert features["observation.state"]["length"] == 5
    assert "@article{" in body and "someone/pvae-small" in body
    from pipeline.formats.validate import validate_dataset

    (out / ".pvae-publish").unlink()  # as uploaded: the marker stays behind
    assert validate_dataset(out) == []  # the copy is sealed again over its own card


def test_arrow_format_is_loadable_with_load_from_disk(small_lerobot, tmp_path):
    from datasets import load_from_disk

    files = build_publish_folder(small_lerobot, tmp_path / "arrow", "someone/pvae-small", fmt="arrow")
    assert any(f.suffix == ".arrow" for f in files)
    ds = load_from_disk(str(tmp_path / "arrow" / "data"))
    assert ds.num_rows == 300
    header, _ = _card(tmp_path / "arrow")
    assert header["configs"][0]["data_files"][0]["path"] == "data/*.arrow"


def test_bad_repo_id_and_missing_token_are_clear(small_lerobot, tmp_path, monkeypatch):
    with pytest.raises(PublishError, match="user/name"):
        build_publish_folder(small_lerobot, tmp_path / "x", "no-slash")
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    monkeypatch.delenv("HF_TOKEN", raising=False)
    with pytest.raises(PublishError, match="no Hugging Face token"):
        upload_folder(tmp_path, "someone/pvae-small")


def test_publish_never_deletes_a_folder_it_did_not_make(small_lerobot, tmp_path):
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    with pytest.raises(OutputRefused, match="holds files that are not a folder of `pvae publish` \\(thesis.tex\\)"):
        build_publish_folder(small_lerobot, precious, "someone/pvae-small")
    assert (precious / "thesis.tex").read_text() == "years of work"
    with pytest.raises(OutputRefused, match="holds the stage's input"):
        build_publish_folder(small_lerobot, small_lerobot.parent, "someone/pvae-small")
    with pytest.raises(PublishError, match="repo-id"):
        build_publish_folder(small_lerobot, tmp_path / "x", "someone/bad name")
    again = tmp_path / "again"
    build_publish_folder(small_lerobot, again, "someone/pvae-small")
    build_publish_folder(small_lerobot, again, "someone/pvae-small")  # an earlier publish folder is replaced


class _RecordingHub:
    """Stands in for ``huggingface_hub.HfApi``: records every call; the tag does not exist at first."""

    calls: list = []

    def __init__(self, *args, **kwargs):
        pass

    def __getattr__(self, name):
        def call(*args, **kwargs):
            _RecordingHub.calls.append((name, args, kwargs))
            if name == "delete_tag":
                from huggingface_hub.errors import RevisionNotFoundError

                error = RevisionNotFoundError.__new__(RevisionNotFoundError)  # its HTTP response is not needed here
                Exception.__init__(error, "no tag v3.0 yet")
                raise error
            if name == "upload_folder":
                from types import SimpleNamespace

                return SimpleNamespace(oid="abc123", commit_url="https://huggingface.co/datasets/someone/x/commit/abc123")
        return call


def test_upload_does_what_lerobots_push_to_hub_does(small_lerobot, tmp_path, monkeypatch):
    import huggingface_hub

    folder = tmp_path / "publish"
    build_publish_folder(small_lerobot, folder, "someone/pvae-small")
    _RecordingHub.calls = []
    monkeypatch.setattr(huggingface_hub, "HfApi", _RecordingHub)
    monkeypatch.setenv("HF_TOKEN", "hf_test_token_not_real")
    url = upload_folder(folder, "someone/pvae-small")
    assert url.endswith("abc123")
    names = [name for name, _, _ in _RecordingHub.calls]
    assert names == ["create_repo", "upload_folder", "delete_tag", "create_tag"]
    _, args, kwargs = _RecordingHub.calls[0]
    assert args == ("someone/pvae-small",) and kwargs["repo_type"] == "dataset" and kwargs["exist_ok"]
    _, _, kwargs = _RecordingHub.calls[1]
    assert kwargs["folder_path"] == str(folder) and kwargs["repo_type"] == "dataset"
    _, args, kwargs = _RecordingHub.calls[3]
    assert args == ("someone/pvae-small",) and kwargs == {"tag": "v3.0", "revision": "abc123", "repo_type": "dataset"}
    header, body = _card(folder)
    assert header["configs"][0]["data_files"][0]["path"] == "data/*/*.parquet" and "LeRobot" in header["tags"]
    assert '"codebase_version": "v3.0"' in body and "LeRobotDataset(\"someone/pvae-small\")" in body

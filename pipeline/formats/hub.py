"""Publish a converted dataset to the Hugging Face Hub, with a dataset card.

``build_publish_folder`` writes exactly the folder that would be uploaded (used by ``--dry-run``
and by the tests); ``upload_folder`` sends it with ``huggingface_hub`` using the token of the
usual login or ``HF_TOKEN`` (never printed), and does on the Hub what LeRobot's
``LeRobotDataset.push_to_hub`` does: the dataset repo, the files with their card, and the tag of
the codebase version (``v3.0``), which LeRobot's loader needs to find a compatible revision.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from pipeline import __version__
from pipeline.errors import PipelineError
from pipeline.files import atomic_folder
from pipeline.formats.card import DATA_FILES, PublishFormat, dataset_card
from pipeline.formats.checksums import sealed
from pipeline.formats.lerobot import CARD_PATH, CODEBASE_VERSION, PVAE_INFO_PATH, dataset_checksums, read_pvae_info
from pipeline.outputs import PUBLISH, check_owned, check_place


class PublishError(PipelineError):
    """The dataset cannot be published as asked (no dataset, no token, a bad repo id, ...)."""


def build_publish_folder(dataset_root: str | Path, out: str | Path, repo_id: str,
                         fmt: PublishFormat = "parquet") -> list[Path]:
    """Write the folder to upload into ``out`` (replaced whole); returns its files, sorted.

    ``out`` must be new, empty, or an earlier publish folder (it holds the marker file): a folder
    of anything else, or one that holds or lies inside the dataset, is refused, never deleted.
    """
    root, out = Path(dataset_root).resolve(), Path(out).resolve()
    _check_repo_id(repo_id)
    info_path = root / "meta" / "info.json"
    if not info_path.exists():
        raise PublishError(f"{root}: not a converted dataset (no meta/info.json); run `pvae convert` first")
    check_place(out, [root])
    check_owned(out, PUBLISH)
    info = json.loads(info_path.read_text())
    pvae = read_pvae_info(root) if (root / PVAE_INFO_PATH).exists() else {}
    if not pvae:
        raise PublishError(f"{root}: no {PVAE_INFO_PATH}; publish a dataset written by `pvae convert`")
    with atomic_folder(out) as tmp:
        shutil.copytree(root / "meta", tmp / "meta")
        if (root / "videos").is_dir():  # the camera as video (`pvae convert --video`)
            shutil.copytree(root / "videos", tmp / "videos")
        if fmt == "parquet":
            shutil.copytree(root / "data", tmp / "data")
            data_files = DATA_FILES
        else:
            _save_arrow(root, tmp / "data")
            data_files = "data/*.arrow"
        (tmp / CARD_PATH).write_text(dataset_card(info, pvae, repo_id, data_files, fmt))
        # the Hub's card replaces the folder's: the copy's record is sealed again over the files it holds
        (tmp / PVAE_INFO_PATH).write_text(json.dumps(sealed(pvae, dataset_checksums(tmp)), indent=4) + "\n")
        (tmp / MARKER).write_text("made by `pvae publish`; this folder is replaced whole by the next publish\n")
    return sorted(p for p in out.rglob("*") if p.is_file() and p.name != MARKER)


MARKER = PUBLISH.markers[0]


def _save_arrow(root: Path, target: Path) -> None:
    from datasets import Dataset

    files = sorted(str(p) for p in (root / "data").glob("chunk-*/file-*.parquet"))
    Dataset.from_parquet(files, keep_in_memory=False).save_to_disk(str(target))


def upload_folder(folder: str | Path, repo_id: str, private: bool = False) -> str:
    """Create the dataset repo if needed, upload ``folder`` and tag it with the codebase version; returns
    the commit URL. The tag moves to this upload, as ``LeRobotDataset.push_to_hub`` moves it."""
    from huggingface_hub import HfApi, get_token
    from huggingface_hub.errors import HfHubHTTPError, HFValidationError, RevisionNotFoundError

    _check_repo_id(repo_id)
    if not get_token():
        raise PublishError("no Hugging Face token: run `hf auth login` or set HF_TOKEN")
    api = HfApi()
    try:
        api.create_repo(repo_id, repo_type="dataset", private=private, exist_ok=True)
        commit = api.upload_folder(repo_id=repo_id, folder_path=str(folder), repo_type="dataset",
                                   commit_message=f"Upload with pvae {__version__}", ignore_patterns=[MARKER])
        try:
            api.delete_tag(repo_id, tag=CODEBASE_VERSION, repo_type="dataset")
        except RevisionNotFoundError:  # the first upload: no tag yet
            pass
        api.create_tag(repo_id, tag=CODEBASE_VERSION, revision=commit.oid, repo_type="dataset")
    except (HfHubHTTPError, HFValidationError, OSError) as err:  # HTTP, bad name, no network
        raise PublishError(f"upload to {repo_id} failed: {err}") from None
    return str(commit.commit_url)


def _check_repo_id(repo_id: str) -> None:
    from huggingface_hub.errors import HFValidationError
    from huggingface_hub.utils import validate_repo_id

    owner, sep, name = repo_id.partition("/")
    if not sep or not owner or not name or "/" in name:
        raise PublishError(f"--repo-id {repo_id!r} must look like 'user/name'")
    try:
        validate_repo_id(repo_id)
    except HFValidationError as err:
        raise PublishError(f"--repo-id {repo_id!r}: {err}") from None

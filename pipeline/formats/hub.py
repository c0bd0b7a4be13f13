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
from typing import Literal

import yaml

from pipeline import __version__
from pipeline.errors import PipelineError
from pipeline.files import atomic_folder
from pipeline.formats.lerobot import CODEBASE_VERSION, PVAE_INFO_PATH, frame_schema, read_pvae_info
from pipeline.outputs import PUBLISH, check_owned, check_place

PublishFormat = Literal["parquet", "arrow"]

CITATION = """@article{oezdemir2022pvaebert,
  title   = {Language Model-Based Paired Variational Autoencoders for Robotic Language Learning},
  author  = {{\\"O}zdemir, Ozan and Kerzel, Matthias and Weber, Cornelius and Lee, Jae Hee and Wermter, Stefan},
  journal = {IEEE Transactions on Cognitive and Developmental Systems},
  year    = {2022}
}"""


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
        if fmt == "parquet":
            shutil.copytree(root / "data", tmp / "data")
            data_files = "data/*/*.parquet"
        else:
            _save_arrow(root, tmp / "data")
            data_files = "data/*.arrow"
        (tmp / "README.md").write_text(dataset_card(info, pvae, repo_id, data_files, fmt))
        (tmp / MARKER).write_text("made by `pvae publish`; this folder is replaced whole by the next publish\n")
    return sorted(p for p in out.rglob("*") if p.is_file() and p.name != MARKER)


MARKER = PUBLISH.markers[0]


def _save_arrow(root: Path, target: Path) -> None:
    from datasets import Dataset

    files = sorted(str(p) for p in (root / "data").glob("chunk-*/file-*.parquet"))
    Dataset.from_parquet(files, keep_in_memory=False).save_to_disk(str(target))


def dataset_card(info: dict, pvae: dict, repo_id: str, data_files: str, fmt: PublishFormat) -> str:
    """README.md of the Hub dataset: YAML header (license, tags, configs, features) and a description,
    with ``meta/info.json`` in full under "Dataset structure", as LeRobot's own card has it."""
    from datasets import Features

    frames = info["total_frames"]
    header = {
        "license": "mit",
        "task_categories": ["robotics"],
        "language": ["en"],
        "tags": ["LeRobot", "pvae", "language-grounding", "nico"]
        + ([] if pvae.get("imported_corpus") else ["simulation", "pybullet"]),
        "pretty_name": f"PVAE tabletop: {pvae['dataset']}",
        "size_categories": [_size_category(frames)],
        "configs": [{"config_name": "default", "data_files": [{"split": "train", "path": data_files}]}],
        "dataset_info": {"features": Features.from_arrow_schema(frame_schema(info["features"]))._to_yaml_list()},
    }
    objects = ", ".join(pvae["objects"])
    camera = info["features"].get("observation.images.head")
    frame_columns = (f"`observation.images.head` (egocentric RGB, {'×'.join(map(str, camera['shape']))}), "
                     if camera else "no camera frames (imported corpus: visual features ship separately), ")
    env_line = (",\n  `observation.environment_state` (poses of the left and right object)"
                if "observation.environment_state" in info["features"] else "")
    body = f"""
# PVAE tabletop dataset: `{pvae['dataset']}`

A simulated NICO-like humanoid pushes, pulls and slides one of two objects on a table while its
egocentric head camera records, for language learning with paired variational autoencoders
(PVAE / PVAE-BERT). Objects ({pvae['named_by']}s): {objects}.

- {info['total_episodes']} episodes, {frames} frames at {info['fps']} fps, {info['total_tasks']} distinct descriptions
- per frame: {frame_columns}
  `observation.state` (5 left-arm joints, {pvae.get('state_units', 'rad')}), `action` ({pvae.get('action_is', '5 commanded joint targets')}){env_line}
- per episode: the task (the canonical description, `verb object speed`, in `meta/tasks.parquet`),
  per-episode statistics (`meta/episodes/`); and, as `pvae.*` columns of every frame, the
  arrangement, the action (e.g. PUSH-LEFT-SLOWLY), all 8 alternative descriptions with synonyms
  (`pvae.alternatives`, JSON) and the seed
- vocabulary (index order): {', '.join(pvae['vocabulary'])}

## Layout

LeRobot dataset format {info['codebase_version']} (`meta/info.json`, `meta/stats.json`,
`meta/tasks.parquet`, `meta/episodes/`), frames {'as Parquet in `data/chunk-*/`' if fmt == 'parquet' else 'as Arrow (`save_to_disk`) in `data/`'}.

```python
from lerobot.datasets import LeRobotDataset
dataset = LeRobotDataset("{repo_id}")   # dataset[i]["task"] is the description
from datasets import load_dataset
frames = load_dataset("{repo_id}", split="train")
```

## Dataset structure

[meta/info.json](meta/info.json):
```json
{json.dumps(info, indent=4)}
```

## How it was made

{_provenance(pvae)}

## Citation

The study this dataset regenerates:

```bibtex
{CITATION}
```
"""
    return "---\n" + yaml.safe_dump(header, sort_keys=False, allow_unicode=True) + "---\n" + body


def _provenance(pvae: dict) -> str:
    if pvae.get("imported_corpus"):
        return (f"Imported with the `pvae` pipeline {__version__} (`pvae import-corpus`) from the original study's "
                "text corpus: joint values min-max scaled to [0, 1]; its visual features ship as a separate feature file.")
    return (f"Generated with the `pvae` pipeline {__version__} (`pvae simulate {pvae['dataset']}` then `pvae convert "
            f"{pvae['dataset']}`): pybullet physics and TinyRenderer images, inverse-kinematics arm trajectories, every "
            "episode checked to move the target in the commanded direction. Simulation config hash "
            f"`{pvae['source_config_hash']}`; the same params and seed regenerate identical bytes.")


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


def _size_category(frames: int) -> str:
    for bound, label in ((1_000, "n<1K"), (10_000, "1K<n<10K"), (100_000, "10K<n<100K"), (1_000_000, "100K<n<1M")):
        if frames < bound:
            return label
    return "1M<n<10M"

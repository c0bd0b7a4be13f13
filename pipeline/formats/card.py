"""The dataset card (README.md): what Hugging Face shows for a dataset and what ``datasets.load_dataset``
reads its configuration from. ``pvae convert`` writes one into every dataset folder, so
``load_dataset(<folder>)`` reads the frames (and only them); ``pvae publish`` writes the Hub's."""

from __future__ import annotations

import json
from typing import Literal

import yaml

from pipeline import __version__
from pipeline.config import NUMBER_WORDS
from pipeline.formats.lerobot import EPISODE_PREFIX, frame_schema
from pipeline.schema import RANDOMISATION_FACTS

PublishFormat = Literal["parquet", "arrow"]
DATA_FILES = "data/*/*.parquet"  # the frames; meta/ holds Parquet files too, which are not frames

CITATION = """@article{oezdemir2022pvaebert,
  title   = {Language Model-Based Paired Variational Autoencoders for Robotic Language Learning},
  author  = {{\\"O}zdemir, Ozan and Kerzel, Matthias and Weber, Cornelius and Lee, Jae Hee and Wermter, Stefan},
  journal = {IEEE Transactions on Cognitive and Developmental Systems},
  year    = {2022}
}"""


def dataset_card(info: dict, pvae: dict, repo_id: str | None = None, data_files: str = DATA_FILES,
                 fmt: PublishFormat = "parquet") -> str:
    """README.md of the dataset: YAML header (license, tags, configs, features) and a description,
    with ``meta/info.json`` in full under "Dataset structure", as LeRobot's own card has it.

    ``repo_id`` None: the card of a local folder (``pvae convert`` writes it), whose examples load the
    folder itself; with a repo id, the Hub's (``pvae publish``)."""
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
    stored = " as AV1 video in `videos/`" if camera and camera["dtype"] == "video" else ""
    frame_columns = (f"`observation.images.head` (egocentric RGB, {'×'.join(map(str, camera['shape']))}{stored}), "
                     if camera else "no camera frames (imported corpus: visual features ship separately), ")
    environment = info["features"].get("observation.environment_state")
    count = environment["shape"][0] // 7 if environment else 2
    posed = "the left and right object" if count == 2 else f"the {NUMBER_WORDS[count]} objects of the row, left to right"
    env_line = f",\n  `observation.environment_state` (poses of {posed})" if environment else ""
    if "next.success" in info["features"]:
        env_line += (",\n  `next.success` (the recording's outcome check passes once the frame's command is carried "
                     "out), `next.reward` (1.0 there, else 0.0), `next.done` (the episode's last frame)")
    drawn = [key for key in info["features"] if key.removeprefix(EPISODE_PREFIX) in RANDOMISATION_FACTS]
    randomised = ("; in this randomised dataset also what each episode drew of the scene: "
                  + ", ".join(f"`{key}`" for key in drawn)) if drawn else ""
    body = f"""
# PVAE tabletop dataset: `{pvae['dataset']}`

A simulated NICO-like humanoid pushes, pulls and slides one of {NUMBER_WORDS[count]} objects on a table while its
egocentric head camera records, for language learning with paired variational autoencoders
(PVAE / PVAE-BERT). Objects ({pvae['named_by']}s): {objects}.

- {info['total_episodes']} episodes, {frames} frames at {info['fps']} fps, {info['total_tasks']} distinct descriptions
- per frame: {frame_columns}
  `observation.state` (5 left-arm joints, {pvae.get('state_units', 'rad')}), `action` ({pvae.get('action_is', '5 commanded joint targets')}){env_line}
- per episode: the task (the canonical description, `verb object speed`, in `meta/tasks.parquet`),
  per-episode statistics (`meta/episodes/`); and, as `pvae.*` columns of every frame, the
  arrangement, the action (e.g. PUSH-LEFT-SLOWLY), all 8 alternative descriptions with synonyms
  (`pvae.alternatives`, JSON) and the seed{randomised}
- vocabulary (index order): {', '.join(pvae['vocabulary'])}

## Layout

LeRobot dataset format {info['codebase_version']} (`meta/info.json`, `meta/stats.json`,
`meta/tasks.parquet`, `meta/episodes/`), frames {'as Parquet in `data/chunk-*/`' if fmt == 'parquet' else 'as Arrow (`save_to_disk`) in `data/`'}.

```python
{_loading(pvae, repo_id)}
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


def _loading(pvae: dict, repo_id: str | None) -> str:
    """How to open the dataset with LeRobot and with ``datasets``: from the Hub, or from this folder."""
    if repo_id:
        return (f'from lerobot.datasets import LeRobotDataset\ndataset = LeRobotDataset("{repo_id}")   '
                f'# dataset[i]["task"] is the description\nfrom datasets import load_dataset\n'
                f'frames = load_dataset("{repo_id}", split="train")')
    return (f'from lerobot.datasets import LeRobotDataset\ndataset = LeRobotDataset("pvae/{pvae["dataset"]}", '
            f'root="path/to/this/folder")\nfrom datasets import load_dataset\n'
            f'frames = load_dataset("path/to/this/folder", split="train")')


def _size_category(frames: int) -> str:
    for bound, label in ((1_000, "n<1K"), (10_000, "1K<n<10K"), (100_000, "10K<n<100K"), (1_000_000, "100K<n<1M")):
        if frames < bound:
            return label
    return "1M<n<10M"

"""Episodes of a converted dataset plus its feature files, as padded arrays for training.

Everything one run needs lives in an :class:`EpisodeSet`: joint angles (N, T, 5) in the dataset's
units, visual features per kind (N, T, D), lengths, the 8 alternatives of each description as
word indices (N, 8, L) and text, and the pattern table (L = 5: BOS, verb, object, speed, EOS; 6 where objects are
named by colour and shape). :class:`Normaliser` maps joints to
[-1, 1] (min-max, the study's scaling) and standardises vision — with statistics from the
training episodes' valid frames only, never from test episodes or padding.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from pipeline import language
from pipeline.errors import PipelineError
from pipeline.formats.features import read_features
from pipeline.formats.lerobot import data_files, read_episodes

STATE_KEY = "observation.state"


class DataError(PipelineError):
    """A dataset or feature file that cannot be used for training; the message names the file."""


@dataclass
class EpisodeSet:
    """The episodes of one dataset (or a subset of them), padded to the longest."""

    dataset: str
    vocabulary: list[str]
    joint_names: list[str]
    joints: np.ndarray  # (N, T, J) float32, zero past each length
    vision: dict[str, np.ndarray]  # kind -> (N, T, D) float32
    lengths: np.ndarray  # (N,) int64
    tokens: np.ndarray  # (N, 8, L) int64: BOS, verb, object (one word or two), speed, EOS of each alternative
    texts: list[list[str]]  # the 8 alternatives of each episode's description
    episode_index: np.ndarray  # (N,)
    pattern_index: np.ndarray  # (N,)
    meta: list[dict] = field(default_factory=list)  # per-episode metadata (arrangement, action, ...)
    named_by: language.NamedBy = "colour"  # how its descriptions name the objects

    def __len__(self) -> int:
        return len(self.lengths)

    def subset(self, rows: np.ndarray) -> EpisodeSet:
        """The episodes at positions ``rows``."""
        rows = np.asarray(rows)
        return EpisodeSet(self.dataset, self.vocabulary, self.joint_names, self.joints[rows],
                          {k: v[rows] for k, v in self.vision.items()}, self.lengths[rows], self.tokens[rows],
                          [self.texts[r] for r in rows], self.episode_index[rows], self.pattern_index[rows],
                          [self.meta[r] for r in rows], self.named_by)

    @property
    def mask(self) -> np.ndarray:
        """(N, T) bool: valid time steps."""
        return np.arange(self.joints.shape[1])[None] < self.lengths[:, None]


def load_episodes(root: str | Path, features: dict[str, str | Path]) -> EpisodeSet:
    """Read a converted dataset at ``root`` and the feature files ``features`` (kind -> path)."""
    root = Path(root)
    info, pvae = _read_info(root)
    meta = _read_episode_table(root)
    vocabulary = pvae["vocabulary"]
    lengths = np.array([m["length"] for m in meta], np.int64)
    steps = int(lengths.max())
    joints = _pad(_read_states(root), meta, steps)
    vision = {kind: _pad(read_features(path, root).features, meta, steps) for kind, path in features.items()}
    tokens = np.array([[encode(text, vocabulary, root) for text in m["alternatives"]] for m in meta], np.int64)
    return EpisodeSet(
        dataset=pvae.get("dataset", root.name), vocabulary=vocabulary,
        joint_names=list(info["features"][STATE_KEY]["names"]), joints=joints, vision=vision, lengths=lengths,
        tokens=tokens, texts=[list(m["alternatives"]) for m in meta],
        episode_index=np.array([m["episode_index"] for m in meta]),
        pattern_index=np.array([m["pattern_index"] for m in meta]), meta=meta, named_by=pvae.get("named_by", "colour"),
    )


def encode(text: str, vocabulary: list[str], where: str | Path = "description") -> list[int]:
    """Word indices of a description (verb, object of one word or two, speed), framed by BOS and EOS (index 0)."""
    words = text.split()
    index = {w: i for i, w in enumerate(vocabulary)}
    unknown = [w for w in words if w not in index]
    if unknown or language.parse(text) is None:
        problem = f"unknown word {unknown[0]!r}" if unknown else \
            f"needs a verb, an object (one word or two) and a speed, got {len(words)} words"
        raise DataError(f"{where}: description {text!r}: {problem}; the vocabulary is: {', '.join(vocabulary[1:])}")
    return [0, *(index[w] for w in words), 0]


def decode(tokens: np.ndarray | list[int], vocabulary: list[str]) -> str:
    """Words of generated indices (verb, object, speed, EOS), up to the first EOS."""
    words = []
    for t in tokens:
        if int(t) == 0:
            break
        words.append(vocabulary[int(t)])
    return " ".join(words)


class Normaliser:
    """Joints min-max to [-1, 1] and vision standardised, fitted on the training episodes only."""

    def __init__(self, joint_min: np.ndarray, joint_max: np.ndarray, vision_mean: np.ndarray,
                 vision_std: np.ndarray) -> None:
        self.joint_min, self.joint_max = np.asarray(joint_min, np.float32), np.asarray(joint_max, np.float32)
        self.vision_mean, self.vision_std = np.asarray(vision_mean, np.float32), np.asarray(vision_std, np.float32)

    @classmethod
    def fit(cls, episodes: EpisodeSet, kind: str) -> Normaliser:
        """Statistics of the valid frames of ``episodes`` (the training split)."""
        valid = episodes.mask
        joints, vision = episodes.joints[valid], episodes.vision[kind][valid]
        return cls(joints.min(0), joints.max(0), vision.mean(0), vision.std(0))

    def joints(self, joints: np.ndarray) -> np.ndarray:
        span = np.maximum(self.joint_max - self.joint_min, 1e-6)
        return (2 * (joints - self.joint_min) / span - 1).astype(np.float32)

    def joints_back(self, scaled: np.ndarray) -> np.ndarray:
        """Model output in [-1, 1] back to the dataset's joint units."""
        return ((scaled + 1) / 2 * (self.joint_max - self.joint_min) + self.joint_min).astype(np.float32)

    def vision(self, vision: np.ndarray) -> np.ndarray:
        return ((vision - self.vision_mean) / np.maximum(self.vision_std, 1e-6)).astype(np.float32)

    def to_dict(self) -> dict[str, list[float]]:
        return {k: getattr(self, k).tolist() for k in ("joint_min", "joint_max", "vision_mean", "vision_std")}

    @classmethod
    def from_dict(cls, data: dict[str, list[float]]) -> Normaliser:
        return cls(**{k: np.array(v, np.float32) for k, v in data.items()})


def _read_info(root: Path) -> tuple[dict, dict]:
    """``meta/info.json`` and our ``meta/pvae.json``."""
    out = []
    for path, what in ((root / "meta" / "info.json", "not a converted dataset"),
                       (root / "meta" / "pvae.json", "not written by `pvae convert` (or its vocabulary was dropped)")):
        try:
            out.append(json.loads(path.read_text()))
        except FileNotFoundError:
            raise DataError(f"{root}: {what}: no {path.relative_to(root)}; run `pvae convert` first") from None
        except json.JSONDecodeError as err:
            raise DataError(f"{path}: not valid JSON ({err})") from None
    if "vocabulary" not in out[1]:
        raise DataError(f"{root / 'meta' / 'pvae.json'}: no vocabulary; the dataset was not written by `pvae convert`")
    return out[0], out[1]


def _read_episode_table(root: Path) -> list[dict]:
    rows = read_episodes(root)  # a DatasetReadError names the file
    if not rows:
        raise DataError(f"{root}: meta/episodes lists no episodes")
    missing = [key for key in ("pattern_index", "alternatives", "arrangement", "action") if key not in rows[0]]
    if missing:
        raise DataError(f"{root}: the episodes have no {', '.join(missing)} (the pvae.* frame columns of `pvae convert`)")
    return rows


def _read_states(root: Path) -> np.ndarray:
    states = []
    for path in data_files(root):
        column = pq.read_table(path, columns=[STATE_KEY])[STATE_KEY].combine_chunks()
        states.append(column.flatten().to_numpy().reshape(len(column), -1))
    return np.concatenate(states).astype(np.float32)


def _pad(frames: np.ndarray, meta: list[dict], steps: int) -> np.ndarray:
    """Per-frame rows (in dataset order) -> (episodes, steps, D), zero-padded."""
    out = np.zeros((len(meta), steps, frames.shape[1]), np.float32)
    start = 0
    for i, m in enumerate(meta):
        out[i, :m["length"]] = frames[start:start + m["length"]]
        start += m["length"]
    if start != len(frames):
        raise DataError(f"{len(frames)} frames, but the episodes table accounts for {start}")
    return out

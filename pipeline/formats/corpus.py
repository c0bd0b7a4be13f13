"""Import the original study's corpus (text files) into our dataset and feature formats.

Layout (the original study's released corpus; docs/dataset.md)::

    <root>/{behavior,vision,language}_{train,test}/<recording>/targetNNNNNN.txt

whitespace-separated numbers, one time step (or token) per row: behaviour = 5 joint values
min-max scaled to [0, 1]; vision = 30 CAE features; language = the 8 alternatives stacked, 40
rows x vocabulary size, alternative k in rows 5k .. 5k+4. Recordings (named by date) are the
repetitions; within a split, the k-th target of a recording is the k-th pattern of that split in
the pattern table (``corpus_index/`` by default). Every language file is decoded and checked
against the pattern it is mapped to.

The result is a LeRobot dataset without camera frames (``observation.state`` holds the scaled
joints, ``action`` the next step's) plus ``data/features/<name>/original.parquet`` with the
original visual features, so every later stage reads it like one of ours.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

import numpy as np

from pipeline import language
from pipeline.config import ConvertConfig
from pipeline.errors import PipelineError
from pipeline.formats.features import FeatureTable, write_features
from pipeline.formats.lerobot import DatasetSpec, EpisodeRows
from pipeline.formats.writer import WriteSummary, write_dataset
from pipeline.schema import ActionSpec

MODALITIES = ("behavior", "vision", "language")
SPLITS = ("train", "test")
VISION_DIM = 30
TOKENS = 5  # BOS, verb, object, speed, EOS
_SIDE = {"L": "left", "R": "right"}
_SPEED = {"SLOW": "slow", "FAST": "fast"}


class CorpusError(PipelineError):
    """The corpus does not have the expected layout or content; the message names the file."""


@dataclass(frozen=True)
class Pattern:
    """One line of the pattern table: arrangement, action and the paper's split."""

    index: int
    left: str
    right: str
    action: ActionSpec
    split: str

    @property
    def target(self) -> str:
        """The object word of the object the action moves."""
        return self.left if self.action.side == "left" else self.right


def load_patterns(folder: str | Path | None = None) -> list[Pattern]:
    """The pattern table (``actions.txt`` + ``arrangements.txt``), by default the paper's."""
    base = Path(folder) if folder else Path(str(resources.files("pipeline.formats") / "corpus_index"))
    actions = _lines(base / "actions.txt")
    arrangements = _lines(base / "arrangements.txt")
    if len(actions) != len(arrangements):
        raise CorpusError(f"{base}: actions.txt has {len(actions)} patterns, arrangements.txt {len(arrangements)}")
    patterns = []
    for i, (action_line, arrangement) in enumerate(zip(actions, arrangements, strict=True)):
        try:
            action, split = action_line.split()
            verb, side, speed = action.split("-")
            left, right = arrangement.split("+")
            patterns.append(Pattern(i, left, right, ActionSpec(verb.lower(), _SIDE[side], _SPEED[speed]), split))
        except (ValueError, KeyError):
            raise CorpusError(f"{base}: pattern {i} ('{action_line}', '{arrangement}') is not understood") from None
    return patterns


def import_corpus(root: str | Path, out_dir: str | Path, features_path: str | Path, name: str,
                  named_by: language.NamedBy = "colour", config: ConvertConfig | None = None, fps: int = 20,
                  patterns_dir: str | Path | None = None, progress: Callable[[int], None] | None = None) -> WriteSummary:
    """Import the corpus at ``root`` as dataset ``name`` into ``out_dir`` and its features into ``features_path``."""
    root = Path(root)
    patterns = load_patterns(patterns_dir)
    if named_by == "shape":
        patterns = shape_patterns(patterns)
    vocabulary = list(language.PAPER_COLOUR_VOCABULARY if named_by == "colour" else language.PAPER_SHAPE_VOCABULARY)
    files = _discover(root, patterns)
    objects = list(dict.fromkeys(w for p in patterns for w in (p.left, p.right)))
    spec = DatasetSpec(name=name, named_by=named_by, objects=objects, vocabulary=vocabulary, fps=fps,
                       image_shape=None, environment=False, outcome=False,
                       extra={"source": str(root), "imported_corpus": True,
                              "state_units": "min-max scaled to [0, 1] per joint",
                              "action_is": "the next time step's state"})
    vision: list[np.ndarray] = []
    rows = _episodes(files, patterns, vocabulary, named_by, vision)
    summary = write_dataset(rows, out_dir, spec, config or ConvertConfig(), progress)
    lengths = [len(v) for v in vision]
    write_features(features_path, FeatureTable(
        episode_index=np.repeat(np.arange(len(vision)), lengths),
        frame_index=np.concatenate([np.arange(n) for n in lengths]),
        features=np.concatenate(vision).astype(np.float32), dataset=name, kind="original",
    ))
    return summary


# The shapes corpus reuses the colour corpus's pattern order with object words: the two vocabularies are
# aligned word for word (red -> house, green -> cup, blue -> car, yellow -> duck, cyan -> glass, violet -> lego).
COLOUR_TO_SHAPE = dict(zip(language.PAPER_COLOUR_VOCABULARY, language.PAPER_SHAPE_VOCABULARY, strict=True))


def shape_patterns(patterns: list[Pattern]) -> list[Pattern]:
    """A pattern table for the shapes corpus: a colour-worded table (the paper's) with each colour as its
    object; a table already worded by shape is kept."""
    if not all(p.left in COLOUR_TO_SHAPE and p.right in COLOUR_TO_SHAPE for p in patterns):
        return patterns
    return [replace(p, left=COLOUR_TO_SHAPE[p.left], right=COLOUR_TO_SHAPE[p.right]) for p in patterns]


def _discover(root: Path, patterns: list[Pattern]) -> dict[tuple[int, int], dict[str, Path]]:
    """(recording number, pattern index) -> the pattern's three files."""
    if not root.is_dir():
        raise CorpusError(f"{root}: corpus folder not found")
    out: dict[tuple[int, int], dict[str, Path]] = {}
    recordings: list[str] | None = None
    for split in SPLITS:
        split_patterns = [p for p in patterns if p.split == split]
        for modality in MODALITIES:
            folder = root / f"{modality}_{split}"
            if not folder.is_dir():
                raise CorpusError(f"{folder}: missing (expected {{behavior,vision,language}}_{{train,test}}/)")
            names = sorted(d.name for d in folder.iterdir() if d.is_dir())
            if recordings is None:
                recordings = names
            if names != recordings:
                raise CorpusError(f"{folder}: recordings {names} differ from {recordings}")
            for r, recording in enumerate(recordings):
                targets = sorted((folder / recording).glob("target*.txt"))
                if len(targets) != len(split_patterns):
                    raise CorpusError(f"{folder / recording}: {len(targets)} target files, "
                                      f"the pattern table has {len(split_patterns)} {split} patterns")
                for pattern, path in zip(split_patterns, targets, strict=True):
                    out.setdefault((r, pattern.index), {})[modality] = path
    if not recordings:
        raise CorpusError(f"{root}: no recordings")
    return out


def _episodes(files, patterns: list[Pattern], vocabulary: list[str], named_by: str,
              vision_out: list[np.ndarray]) -> Iterator[EpisodeRows]:
    recordings = sorted({r for r, _ in files})
    for r in recordings:
        for pattern in patterns:
            paths = files[(r, pattern.index)]
            behaviour = _matrix(paths["behavior"], columns=5)
            vision = _matrix(paths["vision"], columns=VISION_DIM)
            if len(vision) != len(behaviour):
                raise CorpusError(f"{paths['vision']}: {len(vision)} time steps, behaviour has {len(behaviour)}")
            alternatives = _decode_language(paths["language"], vocabulary)
            expected = language.description(pattern.action.verb, pattern.target, pattern.action.speed)
            if alternatives[0] != expected:
                raise CorpusError(f"{paths['language']}: describes '{alternatives[0]}', but pattern {pattern.index} "
                                  f"({pattern.action.name} on {pattern.left}+{pattern.right}) is '{expected}'")
            vision_out.append(vision)
            state = behaviour.astype(np.float32)
            yield EpisodeRows(
                episode_index=len(vision_out) - 1, state=state, action=np.concatenate([state[1:], state[-1:]]),
                metadata=_metadata(pattern, r, paths["behavior"].parent.name, alternatives, named_by),
            )


def _metadata(pattern: Pattern, repetition: int, recording: str, alternatives: list[str], named_by: str) -> dict:
    look = (lambda w: ("cube", w)) if named_by == "colour" else (lambda w: (w, "yellow"))
    (left_shape, left_colour), (right_shape, right_colour) = look(pattern.left), look(pattern.right)
    return {
        "pattern_index": pattern.index, "repetition": repetition, "arrangement": f"{pattern.left}+{pattern.right}",
        "left_object": pattern.left, "right_object": pattern.right, "left_shape": left_shape,
        "left_colour": left_colour, "right_shape": right_shape, "right_colour": right_colour,
        "action": pattern.action.name, "verb": pattern.action.verb, "side": pattern.action.side,
        "speed": pattern.action.speed,
        "description": alternatives[0], "alternatives": alternatives, "split": pattern.split, "recording": recording,
    }


def _decode_language(path: Path, vocabulary: list[str]) -> list[str]:
    """The 8 alternatives of a one-hot language file."""
    matrix = _matrix(path, columns=len(vocabulary))
    if matrix.shape[0] != 8 * TOKENS:
        raise CorpusError(f"{path}: {matrix.shape[0]} rows, expected {8 * TOKENS} (8 alternatives x {TOKENS} tokens)")
    words = [vocabulary[i] for i in matrix.argmax(1)]
    alternatives = []
    for k in range(8):
        sentence = words[TOKENS * k: TOKENS * (k + 1)]
        if sentence[0] != language.BOS_EOS or sentence[-1] != language.BOS_EOS:
            raise CorpusError(f"{path}: alternative {k} does not start and end with {language.BOS_EOS}")
        alternatives.append(" ".join(sentence[1:-1]))
    return alternatives


def _matrix(path: Path, columns: int) -> np.ndarray:
    try:
        matrix = np.loadtxt(path, ndmin=2)
    except ValueError as err:
        raise CorpusError(f"{path}: not a table of numbers ({err})") from None
    if matrix.shape[1] != columns:
        raise CorpusError(f"{path}: {matrix.shape[1]} columns, expected {columns}")
    return matrix


def _lines(path: Path) -> list[str]:
    try:
        return [line.strip() for line in path.read_text().splitlines() if line.strip()]
    except FileNotFoundError:
        raise CorpusError(f"{path}: pattern table file not found") from None

"""``pvae understand``: each run's refusal rule chosen on validation commands, then the free-form benchmark.

For a run, a quarter of the descriptions of its training patterns is held out of the reference set
(the latents its readings are measured against), so that validation positives, those descriptions
in the wordings of ``understanding.VALIDATION_FRAMES``, stand for combinations the reference does
not hold, as a test pattern's do. The measure and threshold that best tell them from the validation
negatives are the run's rule. Only then is the benchmark (pipeline/learn/freeform.py) read, in the
scenes of the run's test patterns: a positive counts as right when the model accepts it and the
words it decodes mean the command's action (synonyms allowed); a negative as refused when the rule
refuses it or the object it decodes is not on the table.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import language
from pipeline.errors import PipelineError
from pipeline.learn import freeform
from pipeline.learn.checkpoint import load_member
from pipeline.learn.data import EpisodeSet
from pipeline.learn.runs import Run
from pipeline.learn.understanding import Reading, Rule, choose_rule, latents, read, validation_commands

HELD_OUT_SHARE = 0.25  # of a run's training descriptions, out of the reference set: the validation positives
VALIDATION_COMMANDS = 200  # of each sign
PER_KIND, PER_REASON = 36, 72  # 360 benchmark commands of each sign (fewer negatives where the scenes hold fewer)
CURVE_POINTS = 41

def canonical(text: str) -> str:
    """A decoded description with every synonym replaced by its canonical word (the registry's words, a
    project's own included)."""
    words = {synonym: word for table in (language.VERBS, language.SPEEDS, language.COLOURS, language.SHAPES)
             for word, synonym in table.items()}
    return " ".join(words.get(w, w) for w in text.split())


class BenchmarkWordError(PipelineError):
    """A dataset word that is also a word of the free-form benchmark, which must be words no model read."""


def understand_run(weights: Path, run: Run, episodes: EpisodeSet, seed: int = 0) -> dict[str, Any]:
    """The run's rule (chosen on validation), its benchmark results and the trade-off over thresholds."""
    model, sidecar = load_member(weights)
    vocabulary = sidecar["vocabulary"]
    clash = sorted(set(vocabulary) & freeform.benchmark_words())
    if clash:
        raise BenchmarkWordError(f"{weights}: its vocabulary's {clash[0]!r} is a word of the free-form benchmark, "
                                 "whose words no model may read: declare that verb, colour or shape under another "
                                 "word (pipeline/learn/freeform.py lists them)")
    reference, rule, balanced = choose_run_rule(model, vocabulary, run, episodes, seed)
    scenes = sorted({episodes.meta[i]["arrangement"] for i in run.split.test})
    named_by = episodes.named_by
    if named_by == "both":  # names of two words: the dataset's objects as its rows name them
        objects = sorted({w for m in episodes.meta for w in m["arrangement"].split("+")})
    else:  # the dataset's, in its vocabulary's order
        objects = [w for w in vocabulary if w in language.object_synonyms(named_by)]
    recorded = tuple(dict.fromkeys(m["verb"] for m in episodes.meta))
    pos = freeform.positives(scenes, named_by, PER_KIND, seed, recorded)
    neg = freeform.negatives(scenes, objects, min(PER_REASON, freeform.capacity(scenes, objects)), seed)
    pos_readings = read(model, vocabulary, [c.text for c in pos], reference) if pos else []  # no built-in verb
    neg_readings = read(model, vocabulary, [c.text for c in neg], reference)
    return {
        "rule": {"measure": rule.measure, "threshold": rule.threshold, "validation_balanced_accuracy": balanced},
        "positives": _positives(pos, pos_readings, rule),
        "negatives": _negatives(neg, neg_readings, rule),
        "curve": _curve(pos, pos_readings, neg, neg_readings, rule.measure),
    }


def choose_run_rule(model, vocabulary: list[str], run: Run, episodes: EpisodeSet,
                    seed: int = 0) -> tuple[np.ndarray, Rule, float]:
    """The run's reference latents, and the rule chosen on its validation commands with its balanced accuracy."""
    kept, held = _reference_split(run, episodes, seed)
    reference = latents(model, vocabulary, sorted({t for i in kept for t in episodes.texts[i]}))
    positives, negatives = validation_commands(sorted({episodes.texts[i][0] for i in held}), VALIDATION_COMMANDS, seed)
    rule, balanced = choose_rule(read(model, vocabulary, positives, reference),
                                 read(model, vocabulary, negatives, reference))
    return reference, rule, balanced


def judge(command: freeform.Command, reading: Reading, rule: Rule) -> tuple[bool, bool]:
    """(accepted, right): accepted when the rule lets it through and the decoded object is on the table;
    right when accepted and it means the command's action."""
    accepted = refusal(reading, rule, command.scene) is None
    return accepted, accepted and canonical(reading.understood) == command.meaning


def refusal(reading: Reading, rule: Rule, scene: str) -> str | None:
    """Why a reading is refused in ``scene`` ('left+right', or a row's words left to right): by the rule, or
    because the object it decoded is not on the table; None when it is accepted."""
    refused = rule.refuses(reading)
    words = language.parse(canonical(reading.understood))
    if refused is None and (words is None or words[1] not in scene.split("+")):
        refused = f"'{reading.understood}' is not an action in scene {scene}"
    return refused


def _reference_split(run: Run, episodes: EpisodeSet, seed: int) -> tuple[list[int], list[int]]:
    """The run's training episodes whose descriptions make the reference set, and those of the held-out
    descriptions (every episode of a held-out description: the reference holds none of its wordings)."""
    train = [int(i) for i in run.split.train]
    described = sorted({episodes.texts[i][0] for i in train})
    order = np.random.default_rng([seed, run.fold, 3]).permutation(len(described))
    held = {described[k] for k in order[:max(1, round(HELD_OUT_SHARE * len(described)))]}
    return ([i for i in train if episodes.texts[i][0] not in held], [i for i in train if episodes.texts[i][0] in held])


def _positives(commands: list[freeform.Command], readings: list[Reading], rule: Rule) -> dict[str, dict[str, float]]:
    by: dict[str, list[tuple[bool, bool]]] = defaultdict(list)
    for command, reading in zip(commands, readings, strict=True):
        by[command.variation].append(judge(command, reading, rule))
    return {kind: {"right": float(np.mean([r for _, r in v])), "refused": float(np.mean([not a for a, _ in v])),
                   "commands": len(v)} for kind, v in by.items()}


def _negatives(commands: list[freeform.Command], readings: list[Reading], rule: Rule) -> dict[str, dict[str, float]]:
    by: dict[str, list[bool]] = defaultdict(list)
    for command, reading in zip(commands, readings, strict=True):
        by[command.variation].append(not judge(command, reading, rule)[0])
    return {reason: {"refused": float(np.mean(v)), "commands": len(v)} for reason, v in by.items()}


def _curve(pos: list[freeform.Command], pos_readings: list[Reading], neg: list[freeform.Command],
           neg_readings: list[Reading], measure: str) -> list[dict[str, float]]:
    """Right positives and refused negatives as the threshold of ``measure`` moves (the benchmark's trade-off)."""
    values = np.array([r.measure(measure) for r in [*pos_readings, *neg_readings]])
    finite = values[np.isfinite(values)]
    if not len(finite) or not pos:  # no positives (no built-in verb recorded): no trade-off to draw
        return []
    out = []
    for threshold in np.unique(np.quantile(finite, np.linspace(0, 1, CURVE_POINTS))):
        rule = Rule(measure, float(threshold))
        right = np.mean([judge(c, r, rule)[1] for c, r in zip(pos, pos_readings, strict=True)])
        refused = np.mean([not judge(c, r, rule)[0] for c, r in zip(neg, neg_readings, strict=True)])
        out.append({"threshold": float(threshold), "positives_right": float(right), "negatives_refused": float(refused)})
    return out


@dataclass(frozen=True)
class Verdict:
    """A typed command as a run reads it, and whether it refuses it (why)."""

    reading: Reading
    rule: Rule
    rule_from: str  # where the rule came from: the stored record, or chosen now on validation commands
    refused: str | None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (``pvae translate --json``)."""
        r = self.reading
        finite = lambda v: v if math.isfinite(v) else None  # noqa: E731
        return {"text": r.text, "understood": r.understood, "accepted": self.refused is None, "refused": self.refused,
                "rule": {"measure": self.rule.measure, "threshold": self.rule.threshold, "from": self.rule_from},
                "distance": finite(r.distance), "drift": finite(r.drift), "doubt": finite(r.doubt)}


@dataclass(frozen=True)
class Judge:
    """A run's model with its reference latents and refusal rule: what judges any command it is given."""

    model: Any
    vocabulary: list[str]
    reference: np.ndarray
    rule: Rule
    rule_from: str  # the stored record, or chosen now on validation commands

    @classmethod
    def load(cls, weights: Path, run: Run, episodes: EpisodeSet, record: Path | None = None) -> Judge:
        """The run's judge: its rule from ``record`` (``pvae understand``'s output) when it holds this run, else
        chosen now, as that stage chooses it."""
        model, sidecar = load_member(weights)
        return cls.of(model, sidecar["vocabulary"], run, episodes, record)

    @classmethod
    def of(cls, model, vocabulary: list[str], run: Run, episodes: EpisodeSet, record: Path | None = None) -> Judge:
        """:meth:`load` for a model already loaded."""
        stored = _stored_rule(record, run)
        if stored is None:
            reference, rule, _ = choose_run_rule(model, vocabulary, run, episodes)
            return cls(model, vocabulary, reference, rule, "chosen now on validation commands "
                                                           "(run `pvae understand` to keep it)")
        kept, _ = _reference_split(run, episodes, 0)
        reference = latents(model, vocabulary, sorted({t for i in kept for t in episodes.texts[i]}))
        return cls(model, vocabulary, reference, stored, str(record))

    def verdicts(self, texts: list[str], scenes: list[str]) -> list[Verdict]:
        """Each command read and judged by the rule and by its scene (its words left to right): a command whose decoded
        object is not on the table is refused too."""
        readings = read(self.model, self.vocabulary, texts, self.reference)
        return [Verdict(r, self.rule, self.rule_from, refusal(r, self.rule, scene))
                for r, scene in zip(readings, scenes, strict=True)]


def _stored_rule(record: Path | None, run: Run) -> Rule | None:
    if record is None or not record.is_file():
        return None
    try:
        entry = json.loads(record.read_text())["methods"][run.method]["folds"][f"fold-{run.fold}"]["rule"]
        return Rule(entry["measure"], float(entry["threshold"]))
    except (KeyError, TypeError, ValueError):
        return None

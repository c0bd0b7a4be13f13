"""How sure a trained model is of a command it read, and the right to say no.

Three measures of one reading, each larger when the model understood less:

- ``distance``: how far the command's language latent lies from the nearest latent of a training
  description (every alternative of every training pattern, as the model reads them);
- ``drift``: how far the latent moves when the words the model decoded are read back in;
- ``doubt``: one minus the decoder's mean probability of the words it decoded.

A model refuses a command when the measure chosen on validation commands passes the threshold
chosen with it (:func:`choose_rule`), or when it cannot read a word at all (the LSTM encoder knows
its vocabulary only). Validation commands are the training patterns' descriptions in wordings of
this module's own lists, and negatives of its own lists: neither shares a word with the free-form
benchmark (pipeline/learn/freeform.py), which is read once, for the report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from pipeline import language
from pipeline.learn.data import decode, encode
from pipeline.nets.pvae import PairedAutoencoders

MEASURES: tuple[str, ...] = ("distance", "drift", "doubt")


@dataclass(frozen=True)
class Reading:
    """What a model made of one command."""

    text: str
    understood: str  # the latent decoded to words ("" when it could not read the command)
    unreadable: str | None  # why the LSTM encoder cannot read it at all, e.g. "the word 'kindly'" (None: read)
    distance: float
    drift: float
    doubt: float

    def measure(self, name: str) -> float:
        """One of :data:`MEASURES` (infinite for a command that could not be read)."""
        return float("inf") if self.unreadable else float(getattr(self, name))


@dataclass(frozen=True)
class Rule:
    """Refuse a reading whose ``measure`` exceeds ``threshold``."""

    measure: str
    threshold: float

    def refuses(self, reading: Reading) -> str | None:
        """Why ``reading`` is refused, or None."""
        if reading.unreadable:
            return f"{reading.unreadable} is not what the model can read"
        value = reading.measure(self.measure)
        if value > self.threshold:
            return f"not understood: {self.measure} {value:.3f} above the threshold {self.threshold:.3f}"
        return None


def read(model: PairedAutoencoders, vocabulary: list[str], texts: list[str], reference: np.ndarray) -> list[Reading]:
    """Read ``texts`` with ``model``; ``reference``: latents of the training descriptions (:func:`latents`)."""
    why = [_unreadable(model, text, vocabulary) for text in texts]
    readable = [t for t, w in zip(texts, why, strict=True) if w is None]
    readings = dict(zip(readable, _read_readable(model, vocabulary, readable, reference), strict=True))
    return [Reading(t, "", w, math.inf, math.inf, 1.0) if w else readings[t] for t, w in zip(texts, why, strict=True)]


def _read_readable(model: PairedAutoencoders, vocabulary: list[str], texts: list[str],
                   reference: np.ndarray) -> list[Reading]:
    if not texts:
        return []
    with torch.no_grad():
        mean, _ = model.language_encoder(tokens(model, texts, vocabulary))
        probs = model.language_decoder(mean).softmax(-1)[0]
    z = mean[0].numpy()
    top = probs.max(-1).values.numpy()
    understood = [decode(words, vocabulary) for words in probs.argmax(-1).numpy()]
    # words that are no description (not verb object speed) cannot be read back: no place to return to
    back = np.full_like(z, np.inf)
    well_formed = [i for i, u in enumerate(understood) if u and _unreadable(model, u, vocabulary) is None]
    if well_formed:
        back[well_formed] = latents(model, vocabulary, [understood[i] for i in well_formed])
    distance = np.sqrt(((z[:, None] - reference[None]) ** 2).sum(-1)).min(1)
    out = []
    for i, text in enumerate(texts):
        length = min(len(understood[i].split()) + 1, top.shape[1])  # the words and the end of sentence
        out.append(Reading(text, understood[i], None, float(distance[i]), float(np.linalg.norm(back[i] - z[i])),
                           1.0 - float(top[i, :length].mean())))
    return out


def latents(model: PairedAutoencoders, vocabulary: list[str], texts: list[str]) -> np.ndarray:
    """Language latent means (N, Z) of readable ``texts``."""
    with torch.no_grad():
        mean, _ = model.language_encoder(tokens(model, texts, vocabulary))
    return mean[0].numpy()


def choose_rule(positives: list[Reading], negatives: list[Reading]) -> tuple[Rule, float]:
    """The measure and threshold that best tell validation positives from negatives (the mean of the share of
    positives accepted and the share of negatives refused), and that balanced accuracy; of a measure's equally
    good thresholds the largest, of equally good measures the first of :data:`MEASURES`."""
    best: tuple[float, Rule] | None = None
    for name in MEASURES:
        pos = np.array([r.measure(name) for r in positives])
        neg = np.array([r.measure(name) for r in negatives])
        finite = np.unique(np.concatenate([pos, neg])[np.isfinite(np.concatenate([pos, neg]))])
        for threshold in finite:
            score = 0.5 * float((pos <= threshold).mean() + (neg > threshold).mean())
            if best is None or score > best[0] or (score == best[0] and name == best[1].measure):
                # of equally good thresholds, the largest: refuse no more than validation asks
                best = (score, Rule(name, float(threshold)))
    if best is None:
        raise ValueError("no readable validation command to choose a threshold on")
    return best[1], best[0]


def _unreadable(model: PairedAutoencoders, text: str, vocabulary: list[str]) -> str | None:
    """Why the LSTM word encoder cannot read ``text`` (a word outside its vocabulary, or not as many words as its
    descriptions: verb, object, speed, with an object named by colour and shape in two)."""
    if hasattr(model.language_encoder, "tokenize"):
        return None  # BERT's word pieces read any text
    words = text.lower().split()
    unknown = next((w for w in words if w not in vocabulary), None)
    if unknown:
        return f"the word {unknown!r}"
    expected = model.config.words - 2
    if len(words) == expected:
        return None
    said = "verb, object, speed" if expected == 3 else f"the model reads {expected}: verb, colour, shape, speed"
    return f"a command of {len(words)} words ({'not ' if expected == 3 else ''}{said})"


def tokens(model: PairedAutoencoders, texts: list[str], vocabulary: list[str]):
    """The language encoder's input for ``texts``: BERT's word pieces, or the word indices of the vocabulary."""
    if hasattr(model.language_encoder, "tokenize"):
        return model.language_encoder.tokenize(texts)
    rows = [encode(t.lower().strip(), vocabulary, "the command") for t in texts]
    return torch.tensor([rows])


# --- Validation commands: their own words, none of the benchmark's (tests/learn/test_freeform.py). ---
VALIDATION_FRAMES: tuple[str, ...] = ("{c}", "{c} immediately", "alright, {c}", "{C}", "{c}!", "hey robot {c}")
VALIDATION_UNKNOWN: tuple[str, ...] = ("chair", "bottle", "pencil", "hammer", "apple", "candle")
VALIDATION_TASKS: tuple[str, ...] = ("bake a cake", "read the news", "play some music", "fold the laundry",
                                     "drive me home", "feed the cat")
VALIDATION_NEGATIONS: tuple[str, ...] = ("refrain from touching {o}", "no {v} {o}", "avoid {o}")
VALIDATION_SYLLABLES: tuple[str, ...] = ("ka", "mo", "tel", "ruk", "shi", "ban", "dro", "ep")


def validation_commands(descriptions: list[str], count: int, seed: int = 0) -> tuple[list[str], list[str]]:
    """``count`` validation positives (``descriptions`` in this module's wordings) and ``count`` negatives
    (unknown objects, other tasks, negations, pseudo-words, of this module's lists). An object absent from the
    scene needs no threshold: the scene check refuses it."""
    rng = np.random.default_rng([seed, 2])
    positives = []
    for i in range(count):
        text = descriptions[i % len(descriptions)]
        frame = VALIDATION_FRAMES[int(rng.integers(len(VALIDATION_FRAMES)))]
        positives.append(frame.replace("{C}", text.upper()).replace("{c}", text))
    negatives = []
    for i in range(count):
        verb, obj, adverb = language.parse(descriptions[int(rng.integers(len(descriptions)))])
        kind = i % 4
        if kind == 0:
            negatives.append(f"{verb} the {rng.choice(VALIDATION_UNKNOWN)} {adverb}")
        elif kind == 1:
            negatives.append(str(rng.choice(VALIDATION_TASKS)))
        elif kind == 2:
            negatives.append(str(rng.choice(VALIDATION_NEGATIONS)).format(v=verb, o=obj))
        else:
            negatives.append(" ".join("".join(rng.choice(VALIDATION_SYLLABLES, 2)) for _ in range(3)))
    return positives, negatives

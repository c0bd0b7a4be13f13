"""The study's language: words, synonyms, descriptions and vocabularies.

A description is ``verb object speed`` (e.g. ``push red slowly``). The object is named by its colour, by its
shape, or by both (``push red cup fast``: a dataset whose objects differ in colour and in shape, where either word
alone could name two of them). Each word has one synonym, and an object named by both takes both synonyms at
once, so every description has 2**3 = 8 alternatives. Alternative ``k`` takes the synonym of the verb when bit 0
of ``k`` is set, of the object for bit 1 and of the speed for bit 2, the order of the original corpus
(alternative 0 is the canonical description).

The words themselves are the registry's (``pipeline.registry``: built-in, and a project's own); the vocabulary
order is defined here and nowhere else, and datasets export it.
"""

from __future__ import annotations

from typing import Literal

from pipeline import registry
from pipeline.errors import PipelineError

NamedBy = Literal["colour", "shape", "both"]

BOS_EOS = "<BOS/EOS>"
"""Begin and end of sentence share one token, index 0."""

VERBS: dict[str, str] = registry.SYNONYMS["verbs"]
"""Action verb -> its synonym: the built-in PUSH, PULL, SLIDE, then the project's (``pipeline.registry``)."""

SPEEDS: dict[str, str] = registry.SPEEDS
"""Speed adverb -> its synonym."""

COLOURS: dict[str, str] = registry.SYNONYMS["colours"]
"""Colour word -> its synonym, for datasets whose objects are named by colour (the paper's six first)."""

SHAPES: dict[str, str] = registry.SYNONYMS["shapes"]
"""Shape word -> its synonym, for datasets whose objects are named by shape (the paper's six toys first)."""

PAPER_COLOUR_VOCABULARY: tuple[str, ...] = (
    BOS_EOS, "azure", "blonde", "blue", "cyan", "fast", "green", "greenish-blue", "harlequin",
    "move-down", "move-sideways", "move-up", "pull", "purple", "push", "quickly", "red",
    "scarlet", "slide", "slowly", "unhurriedly", "violet", "yellow",
)  # fmt: skip
"""The colour corpus's 23 tokens in its index order (alphabetical after BOS/EOS)."""

PAPER_SHAPE_VOCABULARY: tuple[str, ...] = (
    BOS_EOS, "automobile", "waterbird", "car", "glass", "fast", "cup", "drinking-container",
    "mug", "move-down", "move-sideways", "move-up", "pull", "brick", "push", "quickly", "house",
    "home", "slide", "slowly", "unhurriedly", "lego", "duck",
)  # fmt: skip
"""The shape corpus's 23 tokens: each shape word sits in a colour word's slot of the colour order."""

SPEED_OF: dict[str, str] = {"slow": "slowly", "fast": "fast"}
"""Action speed (as in PUSH-LEFT-SLOWLY / the params) -> the adverb that describes it."""


class UnknownWordError(PipelineError):
    """A word that the vocabulary of the study does not know."""


def object_synonyms(named_by: NamedBy) -> dict[str, str]:
    """The object names (and their synonyms) for objects named by colour, by shape, or by both (``red cup`` ->
    ``scarlet mug``: every colour with every shape)."""
    if named_by == "both":
        return {f"{c} {s}": f"{COLOURS[c]} {SHAPES[s]}" for c in COLOURS for s in SHAPES}
    return COLOURS if named_by == "colour" else SHAPES


def object_parts(name: str, named_by: NamedBy, shape: str = "cube", colour: str = "yellow") -> tuple[str, str]:
    """(colour, shape) of the object a name stands for: ``red`` -> a red ``shape``, ``duck`` -> a ``colour``
    duck, ``red cup`` -> a red cup."""
    if named_by == "both":
        colour, _, shape = name.partition(" ")
        return colour, shape
    return (name, shape) if named_by == "colour" else (colour, name)


def parse(text: str) -> tuple[str, str, str] | None:
    """(verb, object, adverb) of a description of three words or four (an object named by colour and shape);
    None for any other length."""
    words = text.split()
    if len(words) not in (3, 4):
        return None
    return words[0], " ".join(words[1:-1]), words[-1]


def synonym(word: str) -> str:
    """The synonym of any verb, object name (of one word or two) or speed adverb."""
    if " " in word:
        return " ".join(synonym(w) for w in word.split())
    for table in (VERBS, COLOURS, SHAPES, SPEEDS):
        if word in table:
            return table[word]
    raise UnknownWordError(f"no synonym is known for the word {word!r}")


def description(verb: str, object_word: str, speed: str) -> str:
    """The canonical description, e.g. ``description("push", "red", "slow") == "push red slowly"``."""
    return " ".join(_words(verb, object_word, speed))


def alternatives(verb: str, object_word: str, speed: str) -> list[str]:
    """All 8 descriptions of one action, alternative k as in the original corpus (see module doc)."""
    words = _words(verb, object_word, speed)
    out = []
    for k in range(8):
        out.append(" ".join(synonym(w) if k >> bit & 1 else w for bit, w in enumerate(words)))
    return out


def vocabulary(object_words: list[str], named_by: NamedBy, verbs: list[str] | None = None) -> list[str]:
    """The token list (index order) of a dataset whose objects are ``object_words`` (names of one word or two) and
    whose actions use ``verbs``
    (besides the built-in three, which every vocabulary holds).

    A dataset that uses only the paper's colours (shapes) and verbs gets the paper's 23-token vocabulary
    verbatim, so its one-hot indices match the original corpus; any other gets ``<BOS/EOS>`` and
    then all of its words sorted.
    """
    paper = PAPER_COLOUR_VOCABULARY if named_by == "colour" else PAPER_SHAPE_VOCABULARY
    table = object_synonyms(named_by)
    for word in object_words:
        if word not in table:
            raise UnknownWordError(
                f"unknown {named_by} {word!r}; known {named_by}s: {', '.join(sorted(table))}"
            )
    verbs = [v for v in dict.fromkeys(verbs or []) if not registry.is_built_in("verbs", v)]
    for verb in verbs:
        if verb not in VERBS:
            raise UnknownWordError(f"unknown verb {verb!r}; known: {', '.join(VERBS)}")
    if set(object_words) <= set(paper) and not verbs:
        return list(paper)
    words = {*SPEEDS, *SPEEDS.values()}
    words |= {word for v in VERBS if registry.is_built_in("verbs", v) or v in verbs for word in (v, VERBS[v])}
    words |= {w for name in object_words for w in (*name.split(), *table[name].split())}
    return [BOS_EOS, *sorted(words)]


def _words(verb: str, object_word: str, speed: str) -> tuple[str, str, str]:
    if verb not in VERBS:
        raise UnknownWordError(f"unknown verb {verb!r}; known: {', '.join(VERBS)}")
    if not all(w in COLOURS or w in SHAPES for w in object_word.split()) or len(object_word.split()) not in (1, 2):
        raise UnknownWordError(f"unknown object word {object_word!r}")
    adverb = SPEED_OF.get(speed, speed)
    if adverb not in SPEEDS:
        raise UnknownWordError(f"unknown speed {speed!r}; known: {', '.join(SPEED_OF)}")
    return verb, object_word, adverb

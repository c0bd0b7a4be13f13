"""The 7 kinds of description of the paper's Table 5, made from any 3-word description.

Kind 1 is the study's grammar (``push blue slowly``); the others change the word order, make a
full command (``push the blue cube slowly``), add "please", or ask politely. The words come from
the description they are made from, so evaluating each episode with its own alternative
alternates the synonyms as the paper did (``move-up the azure cube quickly``).

Objects named by colour get their shape as the noun ("the blue cube"); objects named by shape
are their own noun ("the duck"). Words outside a model's vocabulary are fine for PVAE-BERT; the
LSTM encoder can read only the kinds made of vocabulary words (:func:`readable`).
"""

from __future__ import annotations

from pipeline import language
from pipeline.errors import PipelineError


class VariantError(PipelineError):
    """An unknown description kind, or a description it cannot be applied to."""


KINDS: dict[str, str] = {
    "standard": "{verb} {object} {speed}",
    "changed_word_order": "{speed} {verb} {object}",
    "full_command": "{verb} the {noun} {speed}",
    "please_full_command": "please {verb} the {noun} {speed}",
    "full_command_please": "{verb} the {noun} {speed} please",
    "changed_order_full_command_please": "{speed} {verb} the {noun} please",
    "polite_request": "could you please {verb} the {noun} {speed}?",
}
"""Kind name -> template, in the order of the paper's Table 5."""

TITLES: dict[str, str] = {
    "standard": "Standard", "changed_word_order": "Changed word order", "full_command": "Full command",
    "please_full_command": "'please' + full command", "full_command_please": "Full command + 'please'",
    "changed_order_full_command_please": "Ch. word order + full command + 'please'",
    "polite_request": "Polite request",
}
"""Kind name -> the row title of Table 5."""


FILLER_PREFIXES: tuple[str, ...] = ("now", "okay", "robot,", "go ahead and", "next,", "then", "try to", "now go and")
FILLER_SUFFIXES: tuple[str, ...] = ("now", "thanks", "again", "for me", "okay", ".")
"""Words PVAE-BERT may be trained with around its descriptions (``bert.fillers``). None of them is
a word of a Table 5 template, so every Table 5 kind stays a wording the model never read."""


def with_fillers(description: str, prefix: str | None, suffix: str | None) -> str:
    """``description`` with an optional filler before and after it (``prefix`` / ``suffix`` None: none)."""
    return " ".join(part for part in (prefix, description, suffix) if part)


def template_words() -> set[str]:
    """Every word of the Table 5 templates other than the description's own (verb, object, speed, noun)."""
    words = set()
    for template in KINDS.values():
        plain = template.replace("?", " ? ").replace(",", " , ")
        words |= {w for w in plain.split() if not w.startswith("{")}
    return words


def phrase(kind: str, description: str, shape: str | None = None) -> str:
    """``description`` (verb object speed) said as ``kind``; ``shape`` is the noun for colour words (None where the
    object's name holds it)."""
    try:
        template = KINDS[kind]
    except KeyError:
        raise VariantError(f"unknown description kind {kind!r}; known: {', '.join(KINDS)}") from None
    words = language.parse(description)
    if words is None:
        raise VariantError(f"description {description!r}: needs a verb, an object (one word or two) and a speed")
    verb, obj, speed = words
    noun = f"{obj} {shape}" if shape else obj
    return template.format(verb=verb, object=obj, speed=speed, noun=noun)


def readable(kind: str) -> bool:
    """Whether the kind uses only the study's vocabulary (so the LSTM word encoder can read it)."""
    return "{noun}" not in KINDS[kind]

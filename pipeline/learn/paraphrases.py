"""Paraphrases PVAE-BERT may be trained with (``bert.paraphrases``): the description's verb said as another
verb phrase, its speed as another speed phrase, and a frame around it, from this module's own lists.

The decoder still reconstructs the description in the study's words; only what the encoder reads
changes. None of these words is a word of the free-form benchmark (pipeline/learn/freeform.py), of
the refusal's validation commands (pipeline/learn/understanding.py) or of a Table 5 template
(tests/learn/test_freeform.py checks), so what those measure stays a wording no model read.
Whether to train with them is chosen on validation (``pvae select``, candidate ``paraphrases``).
"""

from __future__ import annotations

from pipeline import language

VERB_PHRASES: dict[str, tuple[str, ...]] = {  # "{o}": the description's object word
    "push": ("move {o} ahead", "propel {o}", "advance {o}", "thrust {o} ahead"),
    "pull": ("haul {o} inward", "retract {o}", "reel {o} inward", "withdraw {o}"),
    "slide": ("glide {o} sideways", "move {o} sideways", "displace {o} sideways", "sweep {o} sideways"),
}
SPEED_PHRASES: dict[str, tuple[str, ...]] = {
    "slowly": ("calmly", "steadily", "softly", "at a stroll"),
    "fast": ("speedily", "hastily", "promptly", "at a gallop"),
}
FRAMES: tuple[str, ...] = ("proceed to {c}", "your task: {c}", "i need you to {c}", "go on, {c}", "let us {c}",
                           "{c} as asked", "{c}, thank you", "{c} when ready")
CHOICES = 4  # phrases of each verb and speed (every list above has this many)

_CANONICAL = {w: c for table in (language.VERBS, language.SPEEDS) for c, s in table.items() for w in (c, s)}


def paraphrase(description: str, verb: int | None, speed: int | None, frame: int | None) -> str:
    """``description`` (verb object speed, in the study's words or their synonyms) with its verb said as phrase
    ``verb`` of :data:`VERB_PHRASES`, its speed as phrase ``speed`` of :data:`SPEED_PHRASES` and inside frame
    ``frame`` of :data:`FRAMES`; None keeps that part as it is, and so does a verb with no phrases here (a
    project's own, ``pipeline.registry``)."""
    v, o, s = language.parse(description)
    phrases = VERB_PHRASES.get(_CANONICAL.get(v, v))
    head = phrases[verb].format(o=o) if verb is not None and phrases else f"{v} {o}"
    said = f"{head} {SPEED_PHRASES[_CANONICAL[s]][speed] if speed is not None else s}"
    return FRAMES[frame].format(c=said) if frame is not None else said


def words() -> set[str]:
    """Every word of the lists (for the disjointness test)."""
    texts = [*FRAMES, *(p for table in (VERB_PHRASES, SPEED_PHRASES) for ps in table.values() for p in ps)]
    return {w.strip(",.:") for t in texts for w in t.split() if not w.startswith("{")}

"""A benchmark of free-form commands: how far a model's language reaches past the study's grammar.

Commands are made by rules from word lists kept in this module alone: no training, selection or
augmentation reads them (``tests/learn/test_freeform.py`` checks the lists against every word the
study trains and chooses with, and that no training module imports this one). Each **positive**
command has a meaning, the canonical description of the action it asks for in its scene (``push red
slowly`` in ``red+blue``), and one kind of variation from the study's ``verb object speed``:

    new_verb        a verb phrase outside the study's words      "shove red away slowly"
    new_adverb      a speed phrase outside them                  "push red in a hurry"
    by_position     the object named by where it stands          "push the one on the left slowly"
                    (the far left or far right one: in a row of three or four the commands name those two)
    colour_shape    the object by colour and shape               "push the red cube slowly"
    politeness      a polite frame outside the Table 5 ones      "would you kindly push red slowly"
    word_order      the words in another order                   "red: push it, slowly"
    case            upper or title case                          "PUSH RED SLOWLY"
    punctuation     marks around and between the words          "push red, slowly!"
    typo            one letter dropped, doubled or swapped       "psuh red slowly"
    combined        new verb, new adverb and position at once    "drag the one on the right towards you gently"

Each **negative** command asks for nothing the robot can do in its scene, for one reason:

    unknown_object  an object no dataset has                     "push the banana fast"
    absent_object   a known object that is not on the table      "push green slowly" in red+blue
    negation        a command not to act                         "don't push red"
    other_task      a task of another kind                       "make me a sandwich"
    nonsense        no language at all                           "blorp fizzle quickly"

"Left" and "right" are the robot's (the objects of an arrangement ``left+right`` as it sees them).
The sets are made from a seed and the scenes given, so the same arguments give the same commands.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from itertools import cycle, product
from typing import Any

import numpy as np

from pipeline import language
from pipeline.schema import SIDE_ORDER, SPEED_ORDER, VERB_ORDER

POSITIVE_KINDS: tuple[str, ...] = ("new_verb", "new_adverb", "by_position", "colour_shape", "politeness",
                                   "word_order", "case", "punctuation", "typo", "combined")
NEGATIVE_REASONS: tuple[str, ...] = ("unknown_object", "absent_object", "negation", "other_task", "nonsense")

# --- The benchmark's own words: nothing that trains or chooses a model reads them. ---
NEW_VERBS: dict[str, tuple[str, ...]] = {  # "{o}" is the object reference
    "push": ("shove {o} away", "nudge {o} forward", "send {o} away from you", "press {o} forward"),
    "pull": ("drag {o} towards you", "bring {o} closer", "draw {o} back to you", "tug {o} toward yourself"),
    "slide": ("nudge {o} to the side", "shift {o} laterally", "set {o} aside", "scoot {o} outwards"),
}
NEW_ADVERBS: dict[str, tuple[str, ...]] = {
    "slow": ("gently", "carefully", "at a crawl", "without rushing", "leisurely"),
    "fast": ("in a hurry", "rapidly", "swiftly", "at full speed", "briskly"),
}
POSITION_PHRASES: dict[str, tuple[str, ...]] = {
    "left": ("the one on the left", "the left one", "the object on your left", "the leftmost object"),
    "right": ("the one on the right", "the right one", "the object on your right", "the rightmost object"),
}
POLITE_FRAMES: tuple[str, ...] = ("would you kindly {c}", "i'd like you to {c}", "be so kind as to {c}",
                                  "kindly {c}", "{c}, if you would", "would you mind if you {c}")
WORD_ORDERS: tuple[str, ...] = ("{o}: {v} it, {s}", "{s}, {v} {o}", "{o}, {v} it {s}", "{v} {s} {o}")
PUNCTUATION: tuple[str, ...] = ("{v} {o}, {s}!", "{v} {o} {s}.", "{v} {o} {s}!!", "{v}... {o} {s}", "'{v} {o} {s}'")
UNKNOWN_OBJECTS: tuple[str, ...] = ("banana", "teapot", "phone", "ball", "shoe", "book", "spoon", "lamp", "sock",
                                     "wallet", "kettle", "umbrella")
NEGATIONS: tuple[str, ...] = ("don't {v} {o}", "do not {v} {o} {s}", "never {v} {o}", "stop, don't {v} {o}",
                              "don't {v} {o} {s}", "leave {o} where it is", "do not touch {o}", "never {v} {o} {s}")
OTHER_TASKS: tuple[str, ...] = ("make me a sandwich", "open the door", "what time is it", "turn off the lights",
                                "sing a song", "lift {o} and throw it", "wave at me", "stack {o} on the other one",
                                "clean the table", "tell me a joke", "paint stripes on {o}", "hide {o}", "count {o}",
                                "give {o} to me", "spin {o} around", "knock {o} over", "fetch my keys",
                                "water the plants", "look at {o}", "call my mother")
SYLLABLES: tuple[str, ...] = ("blo", "rp", "fiz", "zle", "zim", "wug", "snor", "gla", "pli", "xo", "vek", "trum",
                              "nib", "quo", "dax", "fep")
NONSENSE: tuple[str, ...] = ("{n} {n} {s}", "{n} {n} {n}", "{o} {o} {o}", "{n} {o} {n}", "the {n} of {n}", "{n}")
FUNCTION_WORDS: frozenset[str] = frozenset({
    "the", "a", "it", "one", "on", "of", "to", "you", "your", "yourself", "if", "as", "so", "be", "would", "i'd",
    "like", "at", "is", "and", "where", "other", "me", "from", "back", "object", "do", "not", "don't",
})
"""Words of the lists above that English cannot do without; the disjointness test leaves them out."""


@dataclass(frozen=True)
class Command:
    """One command of the benchmark in its scene: a meaning (positives) or a reason it has none (negatives)."""

    text: str
    scene: str  # "left+right" object words
    variation: str  # a POSITIVE_KINDS or NEGATIVE_REASONS entry
    meaning: str | None = None  # the canonical description it asks for; None: nothing to do

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return asdict(self)


def benchmark_words() -> set[str]:
    """Every word of the benchmark's own lists, but the function words and placeholders."""
    texts = [*(p for phrases in NEW_VERBS.values() for p in phrases), *(p for ps in NEW_ADVERBS.values() for p in ps),
             *(p for ps in POSITION_PHRASES.values() for p in ps), *POLITE_FRAMES, *UNKNOWN_OBJECTS, *NEGATIONS,
             *OTHER_TASKS, *NONSENSE, *SYLLABLES]
    words = {w.strip(",.:!'?") for text in texts for w in text.replace("{", " {").split()}
    return {w for w in words if w and not w.startswith("{") and w not in FUNCTION_WORDS}


def positives(scenes: list[str], named_by: language.NamedBy, per_kind: int, seed: int = 0,
              verbs: tuple[str, ...] = VERB_ORDER) -> list[Command]:
    """``per_kind`` commands of each variation kind, over the scenes and the actions of ``verbs`` (built-in ones:
    the benchmark's word lists are theirs; all three, the 12 actions) in turn."""
    rng = np.random.default_rng([seed, 0])
    actions = list(product([v for v in VERB_ORDER if v in verbs], SIDE_ORDER, SPEED_ORDER))
    out: list[Command] = []
    if not actions:  # a dataset of a project's own verbs alone: the benchmark's phrases are of none of them
        return out
    for kind in POSITIVE_KINDS:
        pairs = cycle(product(scenes, actions))
        for _ in range(per_kind):
            scene, (verb, side, speed) = next(pairs)
            obj = scene.split("+")[0 if side == "left" else -1]  # the far left or far right object of its row
            meaning = language.description(verb, obj, speed)
            out.append(Command(_positive(kind, verb, side, speed, obj, named_by, rng), scene, kind, meaning))
    return out


def negatives(scenes: list[str], objects: list[str], per_reason: int, seed: int = 0) -> list[Command]:
    """``per_reason`` distinct commands of each reason, drawn without repeats from every command of that reason
    in every scene; ``objects``: the dataset's object words (the absent ones are those not in the scene)."""
    rng = np.random.default_rng([seed, 1])
    out = []
    for reason in NEGATIVE_REASONS:
        if reason == "nonsense":  # pseudo-words: drawn until enough are distinct
            found: dict[tuple[str, str], None] = {}
            while len(found) < per_reason:
                scene = scenes[int(rng.integers(len(scenes)))]
                found[(_fill(str(rng.choice(NONSENSE)), _words(scene, rng), rng), scene)] = None
            pool = list(found)
        else:
            every = [(text, scene) for scene in scenes for text in _negatives(reason, scene, objects)]
            if len(every) < per_reason:
                raise ValueError(f"{reason}: {len(every)} distinct commands in these scenes, {per_reason} asked for")
            pool = [every[i] for i in rng.permutation(len(every))[:per_reason]]
        out += [Command(text, scene, reason) for text, scene in pool]
    return out


def capacity(scenes: list[str], objects: list[str]) -> int:
    """The most distinct negatives of every reason these scenes hold (nonsense has no bound)."""
    return min(len([t for scene in scenes for t in _negatives(reason, scene, objects)])
               for reason in NEGATIVE_REASONS if reason != "nonsense")


def _negatives(reason: str, scene: str, objects: list[str]) -> list[str]:
    """Every command of ``reason`` in ``scene`` (but nonsense), in a fixed order."""
    present = scene.split("+")
    adverbs = [language.SPEED_OF[s] for s in SPEED_ORDER]
    if reason == "unknown_object":
        return [f"{v} the {o} {s}" for v, o, s in product(VERB_ORDER, UNKNOWN_OBJECTS, adverbs)]
    if reason == "absent_object":
        return [f"{v} {o} {s}" for v, o, s in product(VERB_ORDER, [o for o in objects if o not in present], adverbs)]
    templates = NEGATIONS if reason == "negation" else OTHER_TASKS
    return list(dict.fromkeys(t.format(v=v, o=o, s=s) for t, v, o, s in product(templates, VERB_ORDER, present,
                                                                                 adverbs)))


def _words(scene: str, rng: np.random.Generator) -> dict[str, str]:
    return {"v": str(rng.choice(VERB_ORDER)), "s": language.SPEED_OF[str(rng.choice(SPEED_ORDER))],
            "o": str(rng.choice(scene.split("+")))}


def _fill(template: str, words: dict[str, str], rng: np.random.Generator) -> str:
    """``template`` with its words, each ``{n}`` a pseudo-word of two or three syllables drawn anew."""
    while "{n}" in template:
        template = template.replace("{n}", "".join(rng.choice(SYLLABLES, int(rng.integers(2, 4)))), 1)
    return template.format(**words)


def _positive(kind: str, verb: str, side: str, speed: str, obj: str, named_by: language.NamedBy,
              rng: np.random.Generator) -> str:
    adverb = language.SPEED_OF[speed]
    pick = lambda options: str(options[rng.integers(len(options))])  # noqa: E731
    plain = f"{verb} {obj} {adverb}"
    if kind == "new_verb":
        return f"{pick(NEW_VERBS[verb]).format(o=obj)} {adverb}"
    if kind == "new_adverb":
        return f"{verb} {obj} {pick(NEW_ADVERBS[speed])}"
    if kind == "by_position":
        return f"{verb} {pick(POSITION_PHRASES[side])} {adverb}"
    if kind == "colour_shape":  # an object named by colour and shape is said with its article
        noun = {"colour": " cube", "shape": " toy"}.get(named_by, "")
        return f"{verb} the {obj}{noun} {adverb}"
    if kind == "politeness":
        return pick(POLITE_FRAMES).format(c=plain)
    if kind == "word_order":
        return pick(WORD_ORDERS).format(v=verb, o=obj, s=adverb)
    if kind == "case":
        return plain.upper() if rng.integers(2) else plain.title()
    if kind == "punctuation":
        return pick(PUNCTUATION).format(v=verb, o=obj, s=adverb)
    if kind == "typo":
        return _with_typo(plain, rng)
    return f"{pick(NEW_VERBS[verb]).format(o=pick(POSITION_PHRASES[side]))} {pick(NEW_ADVERBS[speed])}"


def _with_typo(text: str, rng: np.random.Generator) -> str:
    """``text`` with one letter of its verb or its adverb dropped, doubled or swapped with the next."""
    words = text.split()
    which = 0 if rng.integers(2) else len(words) - 1
    words[which] = _typo(words[which], rng)
    return " ".join(words)


def _typo(word: str, rng: np.random.Generator) -> str:
    """One edit past the first letter that changes the word (swapping two equal letters would not)."""
    while True:
        i, edit = int(rng.integers(1, len(word) - 1)), int(rng.integers(3))
        typed = (word[:i] + word[i + 1:], word[:i] + word[i] + word[i:], word[:i] + word[i + 1] + word[i] + word[i + 2:])
        if typed[edit] != word:
            return typed[edit]

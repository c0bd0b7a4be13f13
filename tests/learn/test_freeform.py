"""The free-form command benchmark: its words kept apart from everything that trains or chooses a model."""

import subprocess
import sys

import pytest

from pipeline import language
from pipeline.learn import freeform
from pipeline.learn.variants import FILLER_PREFIXES, FILLER_SUFFIXES, KINDS

SCENES = ["red+blue", "green+yellow", "cyan+violet"]
OBJECTS = ["red", "green", "blue", "yellow", "cyan", "violet"]


def _words(texts) -> set[str]:
    """Words as the LSTM reads them and as BERT's word pieces would split them (``move-up``: move, up)."""
    return {part for text in texts for word in text.replace("{", " {").split() for part in word.strip(",.?").split("-")
            if part and not part.startswith("{")}


def test_the_benchmark_words_are_none_that_training_or_selection_reads():
    trained = _words([*language.VERBS, *language.VERBS.values(), *language.SPEEDS, *language.SPEEDS.values(),
                      *language.COLOURS, *language.COLOURS.values(), *language.SHAPES, *language.SHAPES.values(),
                      *FILLER_PREFIXES, *FILLER_SUFFIXES])
    table5 = _words(KINDS.values())  # read once, for the report: not a source of the benchmark either
    assert freeform.benchmark_words() & trained == set()
    assert freeform.benchmark_words() & table5 == set()
    assert not set(freeform.UNKNOWN_OBJECTS) & trained  # an unknown object is unknown to every dataset


def test_the_training_paraphrases_share_no_word_with_the_benchmark_its_validation_or_table_5():
    from pipeline.learn import paraphrases
    from pipeline.learn import understanding as u

    said = paraphrases.words() - freeform.FUNCTION_WORDS
    validation = _words([*u.VALIDATION_FRAMES, *u.VALIDATION_UNKNOWN, *u.VALIDATION_TASKS, *u.VALIDATION_NEGATIONS])
    assert said & freeform.benchmark_words() == set()
    assert said & validation == set()
    assert said & _words(KINDS.values()) == set()
    assert all(len(p) == paraphrases.CHOICES for t in (paraphrases.VERB_PHRASES, paraphrases.SPEED_PHRASES)
               for p in t.values())


def test_no_module_that_trains_or_selects_imports_the_benchmark():
    code = ("import sys; import pipeline.learn.train, pipeline.learn.select, pipeline.learn.data, pipeline.learn.runs; "
            "print('pipeline.learn.freeform' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"


@pytest.fixture(scope="module")
def sets():
    return freeform.positives(SCENES, "colour", 36), freeform.negatives(SCENES, OBJECTS, 72)


def test_at_least_300_distinct_commands_each_with_its_meaning_or_reason(sets):
    pos, neg = sets
    assert len(pos) == len(neg) == 360
    assert len({(c.text, c.scene) for c in pos}) == len(pos) and len({(c.text, c.scene) for c in neg}) == len(neg)
    assert {c.variation for c in pos} == set(freeform.POSITIVE_KINDS)
    assert {c.variation for c in neg} == set(freeform.NEGATIVE_REASONS)
    for c in pos:
        verb, obj, adverb = c.meaning.split()
        assert verb in language.VERBS and adverb in language.SPEEDS and obj in c.scene.split("+")
        assert c.text.lower() != c.meaning or c.variation == "case"  # every positive varies the grammar
    assert all(c.meaning is None for c in neg)


def test_each_variation_does_what_it_says(sets):
    pos, neg = sets
    by = lambda kind, cs: [c for c in cs if c.variation == kind]  # noqa: E731
    for c in by("by_position", pos):
        assert not set(c.text.split()) & set(OBJECTS)  # the object is named by where it stands alone
    for c in by("new_verb", pos):
        assert c.text.split()[0] not in language.VERBS and c.meaning.split()[1] in c.text
    for c in by("typo", pos):
        assert c.text != c.meaning and len(c.text.split()) == 3
    for c in by("absent_object", neg):
        assert c.text.split()[1] in OBJECTS and c.text.split()[1] not in c.scene.split("+")
    for c in by("unknown_object", neg):
        assert c.text.split()[2] in freeform.UNKNOWN_OBJECTS


def test_the_same_seed_gives_the_same_sets_and_another_seed_others(sets):
    assert freeform.positives(SCENES, "colour", 36) == sets[0]
    assert freeform.negatives(SCENES, OBJECTS, 72) == sets[1]
    assert freeform.positives(SCENES, "colour", 36, seed=1) != sets[0]


def test_more_negatives_than_the_scenes_hold_is_one_clear_error():
    with pytest.raises(ValueError, match="absent_object: 24 distinct commands in these scenes, 30 asked for"):
        freeform.negatives(["red+blue"], OBJECTS, 30)


def test_the_validation_commands_that_choose_the_refusal_share_no_word_with_the_benchmark():
    from pipeline.learn import understanding as u

    own = _words([*u.VALIDATION_FRAMES, *u.VALIDATION_UNKNOWN, *u.VALIDATION_TASKS, *u.VALIDATION_NEGATIONS,
                  *u.VALIDATION_SYLLABLES]) - freeform.FUNCTION_WORDS
    assert own & freeform.benchmark_words() == set()
    positives, negatives = u.validation_commands(["push red slowly", "pull blue fast"], 20)
    assert len(positives) == len(negatives) == 20
    assert all(("push red slowly" in p.lower()) or ("pull blue fast" in p.lower()) for p in positives)

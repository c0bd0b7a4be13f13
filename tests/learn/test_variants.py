"""The 7 kinds of description of the paper's Table 5."""

from __future__ import annotations

import pytest

from pipeline.learn.variants import (
    FILLER_PREFIXES,
    FILLER_SUFFIXES,
    KINDS,
    VariantError,
    phrase,
    readable,
    template_words,
    with_fillers,
)


def test_every_kind_of_a_colour_description_with_its_synonyms():
    said = {kind: phrase(kind, "move-up azure quickly", "cube") for kind in KINDS}
    assert said == {
        "standard": "move-up azure quickly",
        "changed_word_order": "quickly move-up azure",
        "full_command": "move-up the azure cube quickly",
        "please_full_command": "please move-up the azure cube quickly",
        "full_command_please": "move-up the azure cube quickly please",
        "changed_order_full_command_please": "quickly move-up the azure cube please",
        "polite_request": "could you please move-up the azure cube quickly?",
    }


def test_an_object_named_by_shape_is_its_own_noun():
    assert phrase("full_command", "pull duck slowly") == "pull the duck slowly"


def test_only_vocabulary_kinds_are_readable_by_the_word_encoder():
    assert [k for k in KINDS if readable(k)] == ["standard", "changed_word_order"]


def test_bad_input_names_the_problem():
    with pytest.raises(VariantError, match="unknown description kind 'shouted'; known: standard"):
        phrase("shouted", "push red fast")
    with pytest.raises(VariantError, match="'push red': needs a verb, an object"):
        phrase("standard", "push red")


def test_training_fillers_are_no_word_of_any_table_5_kind():
    assert template_words() == {"the", "please", "could", "you", "?"}
    fillers = {word for filler in FILLER_PREFIXES + FILLER_SUFFIXES for word in filler.replace(",", " ").split()}
    assert fillers and not fillers & template_words()
    assert with_fillers("push red fast", "go ahead and", None) == "go ahead and push red fast"
    assert with_fillers("push red fast", "now", "thanks") == "now push red fast thanks"

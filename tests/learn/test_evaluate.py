"""Sentence scoring of the evaluation: the any-alternative criterion and the wrong-word breakdown."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from pipeline.learn.evaluate import sentence_correct, wrong_words

# one episode, words: 1 push / 2 move-up, 3 red / 4 scarlet, 5 slowly / 6 unhurriedly, 0 EOS
ALTERNATIVES = np.array([[[0, v, o, s, 0] for s in (5, 6) for o in (3, 4) for v in (1, 2)]])


def test_any_alternative_is_correct_and_wrong_words_count_against_the_nearest():
    episodes = SimpleNamespace(tokens=np.repeat(ALTERNATIVES, 4, 0))
    generated = np.array([[2, 4, 5, 0],    # an alternative: correct
                          [1, 9, 6, 0],    # object wrong
                          [9, 3, 9, 0],    # verb and speed wrong
                          [1, 3, 5, 5]])   # no EOS
    assert sentence_correct(generated, episodes).tolist() == [True, False, False, False]
    assert wrong_words(generated, episodes) == {"verb": 1, "object": 1, "speed": 1, "eos": 1}


def test_a_synonym_mix_is_judged_against_the_closest_alternative():
    episodes = SimpleNamespace(tokens=ALTERNATIVES)
    # "move-up scarlet" + a wrong speed word: closest alternatives agree on verb and object
    assert wrong_words(np.array([[2, 4, 3, 0]]), episodes) == {"verb": 0, "object": 0, "speed": 1, "eos": 0}


def test_the_sentences_alone_are_those_of_every_direction(trained):
    """read_sentences, what choosing on validation reads, is translate without the motion: the same sentences,
    from the evaluation alternatives and from the phrases of a description kind."""
    from pipeline.learn.checkpoint import load_member
    from pipeline.learn.evaluate import episode_descriptions, read_sentences, translate

    run = trained.run("pvae", 0)
    model, _ = load_member(run.weights_path(trained.models))
    episodes = trained.episodes.subset(run.split.test)
    for texts in (None, episode_descriptions(episodes, "changed_word_order")):
        full = translate(model, episodes, run.normaliser, run.config.features, texts)
        from_action, from_language = read_sentences(model, episodes, run.normaliser, run.config.features, texts)
        assert np.array_equal(from_action, full.from_action) and np.array_equal(from_language, full.from_language)

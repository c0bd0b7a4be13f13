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
    from pipeline.learn.evaluate import episode_descriptions, read_descriptions, read_sentences, translate

    run = trained.run("pvae", 0)
    model, _ = load_member(run.weights_path(trained.models))
    episodes = trained.episodes.subset(run.split.test)
    for texts in (None, episode_descriptions(episodes, "changed_word_order")):
        full = translate(model, episodes, run.normaliser, run.config.features, texts)
        from_action, from_language = read_sentences(model, episodes, run.normaliser, run.config.features, texts)
        assert np.array_equal(from_action, full.from_action) and np.array_equal(from_language, full.from_language)
    said = episode_descriptions(episodes, "standard")
    assert np.array_equal(read_descriptions(model, episodes, said),
                          translate(model, episodes, run.normaliser, run.config.features, said).from_language)


def test_the_decoded_speed_sets_the_length_and_an_unknown_word_the_longest():
    from pipeline.learn.evaluate import decoded_lengths, speed_lengths

    # speed words 5 / 6 last 100 steps, 7 / 8 last 50 (each episode's alternatives hold one speed's synonyms)
    slow = ALTERNATIVES[0]
    fast = np.where(np.isin(slow, (5, 6)), slow + 2, slow)
    episodes = SimpleNamespace(tokens=np.stack([slow, fast]), lengths=np.array([100, 50]))
    lengths = speed_lengths(episodes)
    assert lengths == {5: 100, 6: 100, 7: 50, 8: 50}
    words = np.array([[1, 3, 7, 0], [1, 3, 6, 0], [1, 3, 3, 0]])  # fast, unhurriedly, an object word
    assert decoded_lengths(words, lengths, 120).tolist() == [50, 100, 100]
    assert decoded_lengths(words, lengths, 60).tolist() == [50, 60, 60]


def test_after_its_own_length_the_arm_holds_its_last_pose():
    from pipeline.learn.evaluate import held_after

    joints = np.arange(2 * 5 * 1, dtype=np.float32).reshape(2, 5, 1)
    held = held_after(joints, np.array([2, 5]))
    assert held[0, :, 0].tolist() == [0, 1, 1, 1, 1] and held[1, :, 0].tolist() == [5, 6, 7, 8, 9]


def test_the_first_frame_protocol_reads_no_frame_of_the_motion(trained):
    """Language→action from the first frame depends on the scene before the motion alone: frames after it
    replaced by noise leave its motion as it was, while the replay fed the recorded frames changes."""
    from pipeline.learn.checkpoint import load_member
    from pipeline.learn.evaluate import translate

    run = trained.run("pvae", 0)
    model, _ = load_member(run.weights_path(trained.models))
    episodes = trained.episodes.subset(run.split.test)
    kind = run.config.features
    before = translate(model, episodes, run.normaliser, kind)
    noisy = episodes.subset(np.arange(len(episodes)))
    frames = noisy.vision[kind].copy()
    frames[:, 1:] = np.random.default_rng(0).normal(size=frames[:, 1:].shape).astype(frames.dtype) * 5
    noisy.vision = {**noisy.vision, kind: frames}
    after = translate(model, noisy, run.normaliser, kind)
    assert np.array_equal(after.joints_first_frame, before.joints_first_frame)
    assert np.array_equal(after.lengths_first_frame, before.lengths_first_frame)
    assert not np.allclose(after.joints_from_language, before.joints_from_language)
    held = before.lengths_first_frame
    assert all(np.all(before.joints_first_frame[i, held[i]:] == before.joints_first_frame[i, held[i] - 1])
               for i in range(len(held)))


def test_an_object_named_by_colour_and_shape_is_one_slot_wrong_when_either_word_is():
    # 3 red / 4 scarlet, 7 cup / 8 mug: the object's two words take their synonyms together
    named = np.array([[[0, v, c, h, s, 0] for s in (5, 6) for c, h in ((3, 7), (4, 8)) for v in (1, 2)]])
    episodes = SimpleNamespace(tokens=np.repeat(named, 3, 0))
    generated = np.array([[1, 4, 8, 5, 0],   # push scarlet mug slowly: correct
                          [1, 3, 9, 5, 0],   # the shape wrong
                          [1, 9, 9, 6, 0]])  # both object words wrong
    assert sentence_correct(generated, episodes).tolist() == [True, False, False]
    assert wrong_words(generated, episodes) == {"verb": 0, "object": 2, "speed": 0, "eos": 0}

from pathlib import Path

import numpy as np
import pytest

from pipeline import language
from pipeline.config import DatasetConfig
from pipeline.sim.dataset import plan

PAPER = Path(__file__).resolve().parents[1] / "pipeline" / "formats" / "corpus_index"


def _lines(name: str) -> list[str]:
    return [line.strip() for line in (PAPER / name).read_text().splitlines() if line.strip()]


def test_alternatives_follow_the_corpus_bit_order():
    alts = language.alternatives("push", "red", "slow")
    assert len(alts) == len(set(alts)) == 8
    assert alts[0] == "push red slowly"
    assert alts[1] == "move-up red slowly"  # bit 0: verb synonym
    assert alts[2] == "push scarlet slowly"  # bit 1: object synonym
    assert alts[4] == "push red unhurriedly"  # bit 2: speed synonym
    assert alts[7] == "move-up scarlet unhurriedly"


def test_paper_vocabularies_match_the_original_corpus():
    colours = ["red", "green", "blue", "yellow", "cyan", "violet"]
    assert language.vocabulary(colours, "colour") == _lines("vocabulary.txt")
    shapes = ["car", "duck", "cup", "glass", "house", "lego"]
    assert language.vocabulary(shapes, "shape") == _lines("vocabularyobj.txt")


def test_new_words_get_a_sorted_vocabulary_with_their_synonyms():
    vocab = language.vocabulary(["orange", "red"], "colour")
    assert vocab[0] == language.BOS_EOS
    assert vocab[1:] == sorted(vocab[1:])
    assert {"orange", "amber", "red", "scarlet", "push", "move-up", "quickly"} <= set(vocab)
    assert "blue" not in vocab


def test_unknown_words_are_named():
    with pytest.raises(language.UnknownWordError, match="'purpel'"):
        language.vocabulary(["purpel"], "colour")
    with pytest.raises(language.UnknownWordError, match="'shove'"):
        language.description("shove", "red", "slow")


def test_six_colour_patterns_match_the_original_corpus_order():
    dataset = DatasetConfig(named_by="colour", groups=[["red", "green", "blue"], ["yellow", "cyan", "violet"]])
    specs = plan("colours", dataset)
    assert len(specs) == 864
    patterns = specs[:144]
    assert [s.arrangement.name for s in patterns] == _lines("arrangements.txt")
    short = lambda name: name.replace("LEFT", "L").replace("RIGHT", "R").replace("SLOWLY", "SLOW")  # noqa: E731
    assert [short(s.action.name) for s in patterns] == [line.split()[0] for line in _lines("actions.txt")]
    descriptions = _lines("descriptions.txt")
    for k in range(8):
        assert [s.alternatives[k] for s in patterns] == descriptions[144 * k: 144 * (k + 1)]
    # Repetition r repeats the 144 patterns (episode i is pattern i % 144).
    assert [s.pattern_index for s in specs[144:288]] == list(range(144))
    assert {s.repetition for s in specs[720:]} == {5}


def test_every_object_word_can_be_built_in_the_simulator():
    """Every colour and shape word of the registry is an object the simulator makes, as large as its box says."""
    from pipeline import registry
    from pipeline.sim.bullet import pybullet as p
    from pipeline.sim.objects import ObjectSpec, spawn

    assert list(language.COLOURS) == list(registry.COLOUR_SPECS) and list(language.SHAPES) == list(registry.SHAPE_SPECS)
    client = p.connect(p.DIRECT)
    try:
        for shape, colour in zip(registry.SHAPE_SPECS, [*registry.COLOUR_SPECS] * 2, strict=False):
            spec = ObjectSpec(shape, shape, colour)
            body = spawn(client, spec, (0.2, 0.0), 0.0, 0.0, mass=0.05, friction=0.5)
            low, high = p.getAABB(body, physicsClientId=client)
            assert np.allclose([(h - lo) / 2 for lo, h in zip(low, high, strict=True)], spec.half_extents, atol=2e-3)
    finally:
        p.disconnect(client)



def test_an_object_named_by_colour_and_shape_takes_both_synonyms_at_once():
    alts = language.alternatives("push", "red cup", "fast")
    assert len(set(alts)) == 8 and alts[0] == "push red cup fast"
    assert alts[2] == "push scarlet mug fast" and alts[7] == "move-up scarlet mug quickly"
    assert language.parse(alts[3]) == ("move-up", "scarlet mug", "fast")
    assert language.parse("push red fast") == ("push", "red", "fast") and language.parse("push red") is None
    vocab = language.vocabulary(["red cup", "blue car"], "both")
    assert {"red", "scarlet", "cup", "mug", "blue", "azure", "car", "automobile"} <= set(vocab)
    assert "red cup" not in vocab and vocab[1:] == sorted(vocab[1:])


def test_a_dataset_named_by_both_records_each_object_in_its_colour_and_shape():
    dataset = DatasetConfig(named_by="both", groups=[["red cup", "red car", "blue cup"]], speeds=["fast"],
                            repetitions=1)
    specs = plan("mixed", dataset)
    assert len(specs) == 6 * 6  # 6 ordered pairs, 3 verbs x 2 sides
    objects = {o.word: (o.colour, o.shape) for s in specs for o in s.arrangement.objects}
    assert objects == {"red cup": ("red", "cup"), "red car": ("red", "car"), "blue cup": ("blue", "cup")}
    pulled = next(s for s in specs if s.arrangement.name == "red cup+red car" and s.action.name == "PULL-RIGHT-FAST")
    assert pulled.description == "pull red car fast"  # "red" alone would name both


@pytest.mark.parametrize("group, word", [(["red", "blue cup"], "'red'"), (["red teapot", "blue cup"], "'red teapot'"),
                                         (["red cup cup", "blue cup"], "'red cup cup'")])
def test_an_object_named_by_both_must_be_a_colour_and_a_shape(group, word):
    with pytest.raises(ValueError, match=f"unknown object {word}: named by both, an object is a colour and a shape"):
        DatasetConfig(named_by="both", groups=[group])


@pytest.mark.parametrize("objects, named_by", [(["red,blue"], "colour"), (["car,duck"], "shape"),
                                               (["red cup,red car"], "both")])
def test_simulate_infers_how_objects_are_named_from_their_names(objects, named_by):
    from pipeline.sim.cli import _dataset_overrides

    overrides = _dataset_overrides("x", objects, None, None, None, None, None, None, None, None, False)
    assert overrides["datasets.x.named_by"] == named_by

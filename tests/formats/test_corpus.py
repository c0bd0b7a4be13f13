"""Import of the original corpus's text layout, on a fixture built in that exact layout."""

from pathlib import Path

import numpy as np
import pytest

from pipeline import language
from pipeline.formats.corpus import COLOUR_TO_SHAPE, CorpusError, import_corpus, load_patterns
from pipeline.formats.features import FeatureFileError, read_features
from pipeline.formats.validate import validate_dataset

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

VOCAB = list(language.PAPER_COLOUR_VOCABULARY)


def _one_hot(sentences: list[str], vocabulary: list[str] = VOCAB) -> np.ndarray:
    rows = []
    for sentence in sentences:
        for word in [language.BOS_EOS, *sentence.split(), language.BOS_EOS]:
            row = np.zeros(len(vocabulary))
            row[vocabulary.index(word)] = 1
            rows.append(row)
    return np.array(rows)


def make_corpus(root: Path, patterns_dir: Path, recordings=("201207", "201208"), n_patterns: int = 12,
                named_by: str = "colour") -> dict:
    """A corpus of the first ``n_patterns`` paper patterns; returns the values written, by file. Named by
    shape, it is worded as the authors' shapes corpus: the colour table's patterns with object words."""
    index = Path(__file__).resolve().parents[2] / "pipeline" / "formats" / "corpus_index"
    patterns_dir.mkdir(parents=True)
    for name in ("actions.txt", "arrangements.txt"):
        (patterns_dir / name).write_text("\n".join((index / name).read_text().splitlines()[:n_patterns]) + "\n")
    patterns = load_patterns(patterns_dir)
    rng = np.random.default_rng(0)
    written = {}
    for r, recording in enumerate(recordings):
        counters = {"train": 0, "test": 0}
        for p in patterns:
            k = counters[p.split]
            counters[p.split] += 1
            steps = 100 if p.action.speed == "slow" else 50
            target, vocabulary = p.target, VOCAB
            if named_by == "shape":
                target, vocabulary = COLOUR_TO_SHAPE[p.target], list(language.PAPER_SHAPE_VOCABULARY)
            values = {"behavior": rng.random((steps, 5)), "vision": rng.random((steps, 30)),
                      "language": _one_hot(language.alternatives(p.action.verb, target, p.action.speed), vocabulary)}
            for modality, matrix in values.items():
                folder = root / f"{modality}_{p.split}" / recording
                folder.mkdir(parents=True, exist_ok=True)
                fmt = "%d" if modality == "language" else "%.6f"
                np.savetxt(folder / f"target{k:06d}.txt", matrix, fmt=fmt)
            written[(r, p.index)] = values
    return written


@pytest.fixture()
def corpus(tmp_path):
    written = make_corpus(tmp_path / "corpus", tmp_path / "patterns")
    out, features = tmp_path / "lerobot" / "original", tmp_path / "features" / "original.parquet"
    summary = import_corpus(tmp_path / "corpus", out, features, "original", patterns_dir=tmp_path / "patterns")
    return summary, out, features, written


def test_the_paper_pattern_table_is_packaged():
    patterns = load_patterns()
    assert len(patterns) == 144
    assert sum(p.split == "test" for p in patterns) == 36
    assert patterns[2].action.name == "SLIDE-LEFT-SLOWLY" and patterns[2].split == "test"


def test_import_gives_our_dataset_and_feature_formats(corpus):
    summary, out, features, written = corpus
    assert summary.episodes == 24  # 2 recordings x 12 patterns, repetition-major like ours
    frames = import_frames(out)
    table = read_features(features, dataset_root=out)  # aligned one-to-one with the dataset's frames
    assert table.features.shape == (len(frames["episode_index"]), 30)
    episode = 12 + 3  # recording 1, pattern 3 (PUSH-RIGHT-SLOWLY on red+blue)
    rows = frames["episode_index"] == episode
    np.testing.assert_allclose(frames["state"][rows], written[(1, 3)]["behavior"], atol=1e-6)
    np.testing.assert_allclose(table.features[table.episode_index == episode], written[(1, 3)]["vision"], atol=1e-6)
    assert validate_dataset(out) == []


def test_episode_metadata_comes_from_the_language_files(corpus):
    from pipeline.formats.lerobot import read_episodes

    _, out, _, _ = corpus
    episodes = read_episodes(out)
    assert episodes[3]["description"] == "push blue slowly" and episodes[3]["action"] == "PUSH-RIGHT-SLOWLY"
    assert episodes[3]["alternatives"][7] == "move-up azure unhurriedly"
    assert episodes[2]["split"] == "test" and episodes[14]["recording"] == "201208"


def test_the_shapes_corpus_imports_with_the_colour_pattern_table(tmp_path):
    from pipeline.formats.lerobot import read_episodes

    make_corpus(tmp_path / "corpus", tmp_path / "patterns", named_by="shape")
    out = tmp_path / "lerobot" / "shapes"
    summary = import_corpus(tmp_path / "corpus", out, tmp_path / "f.parquet", "shapes", named_by="shape",
                            patterns_dir=tmp_path / "patterns")
    episodes = read_episodes(out)
    assert summary.episodes == 24 and validate_dataset(out) == []
    assert episodes[3]["description"] == "push car slowly" and episodes[3]["arrangement"] == "house+car"
    assert episodes[3]["alternatives"][7] == "move-up automobile unhurriedly" and episodes[3]["left_colour"] == "yellow"


def test_a_mismatched_language_file_is_named(tmp_path):
    make_corpus(tmp_path / "corpus", tmp_path / "patterns")
    victim = tmp_path / "corpus" / "language_train" / "201207" / "target000001.txt"
    np.savetxt(victim, _one_hot(language.alternatives("slide", "green", "fast")), fmt="%d")
    with pytest.raises(CorpusError, match=r"target000001.txt: describes 'slide green fast'"):
        import_corpus(tmp_path / "corpus", tmp_path / "out", tmp_path / "f.parquet", "x", patterns_dir=tmp_path / "patterns")
    assert not (tmp_path / "out").exists()


def test_layout_problems_are_named(tmp_path):
    make_corpus(tmp_path / "corpus", tmp_path / "patterns")
    (tmp_path / "corpus" / "vision_test" / "201208" / "target000000.txt").unlink()
    with pytest.raises(CorpusError, match=r"vision_test/201208: 2 target files"):
        import_corpus(tmp_path / "corpus", tmp_path / "out", tmp_path / "f.parquet", "x", patterns_dir=tmp_path / "patterns")
    with pytest.raises(CorpusError, match="corpus folder not found"):
        import_corpus(tmp_path / "nothing", tmp_path / "out", tmp_path / "f.parquet", "x")


def test_a_feature_file_of_another_dataset_is_refused(corpus, small_lerobot):
    _, _, features, _ = corpus
    with pytest.raises(FeatureFileError, match="features of dataset 'original'"):
        read_features(features, dataset_root=small_lerobot)


def import_frames(root: Path) -> dict[str, np.ndarray]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipeline.formats.lerobot import data_files

    table = pa.concat_tables([pq.read_table(f) for f in data_files(root)])
    return {"episode_index": table["episode_index"].to_numpy(),
            "state": np.array(table["observation.state"].to_pylist())}


def test_an_imported_corpus_can_be_published(corpus, tmp_path):
    from pipeline.formats.hub import build_publish_folder

    _, out, _, _ = corpus
    files = build_publish_folder(out, tmp_path / "card", "someone/original")
    card = (tmp_path / "card" / "README.md").read_text()
    assert "no camera frames" in card and "import-corpus" in card and any(f.suffix == ".parquet" for f in files)


def test_an_imported_corpus_loads_for_training_but_cannot_be_executed(corpus):
    from pipeline.learn.data import DataError, load_episodes
    from pipeline.learn.execute import scene_task

    _, out, features, _ = corpus
    episodes = load_episodes(out, {"original": features})
    assert len(episodes) == 24 and episodes.vision["original"].shape[-1] == 30
    assert "seed" not in episodes.meta[0]  # no recorded scene: the original corpus has no simulator seeds
    with pytest.raises(DataError, match="no recorded scene .* not an imported corpus"):
        scene_task(episodes.meta[0], episodes.joints[0])

"""MCAP -> LeRobot v3.0 conversion, validation, and loading with Hugging Face datasets."""

import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline.config import ConvertConfig
from pipeline.formats.convert import ConversionError, convert_dataset
from pipeline.formats.lerobot import data_files, decode_png, episodes_table_path
from pipeline.formats.mcap_episode import read_episode
from pipeline.formats.validate import validate_dataset


def _frames(root):
    return pa.concat_tables([pq.read_table(f) for f in data_files(root)])


def test_layout_and_info(small_lerobot):
    for name in ("meta/info.json", "meta/stats.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet",
                 "data/chunk-000/file-000.parquet"):
        assert (small_lerobot / name).is_file(), name
    info = json.loads((small_lerobot / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert (info["total_episodes"], info["total_frames"], info["fps"]) == (6, 300, 20)
    assert info["features"]["observation.images.head"]["shape"] == [120, 160, 3]
    assert info["features"]["observation.state"]["names"][0] == "l_shoulder_z"
    assert info["pvae"]["vocabulary"][0] == "<BOS/EOS>"
    assert info["pvae"]["data_files"] == len(data_files(small_lerobot)) > 1  # rolled over at 0.2 MB
    tasks = pq.read_table(small_lerobot / "meta" / "tasks.parquet").to_pylist()
    assert [t["task_index"] for t in tasks] == list(range(6))
    episodes = pq.read_table(episodes_table_path(small_lerobot)).to_pylist()
    assert episodes[0]["tasks"] == [episodes[0]["description"]] and len(episodes[0]["alternatives"]) == 8
    assert episodes[3]["dataset_from_index"] == 150 and episodes[3]["length"] == 50


def test_every_frame_equals_its_mcap_source(small_dataset, small_lerobot):
    frames = _frames(small_lerobot)
    assert frames.num_rows == 300
    assert frames["index"].to_pylist() == list(range(300))
    for path in sorted(small_dataset.glob("episode_*.mcap")):
        episode = read_episode(path)
        rows = frames.filter(pa.compute.equal(frames["episode_index"], episode.record.episode_index))
        images = np.stack([decode_png(c["bytes"]) for c in rows["observation.images.head"].to_pylist()])
        assert np.array_equal(images, episode.images)  # PNG is lossless
        state = np.array(rows["observation.state"].to_pylist())
        np.testing.assert_array_equal(state, episode.joint_positions.astype(np.float32))
        np.testing.assert_array_equal(np.array(rows["action"].to_pylist()), episode.joint_commands.astype(np.float32))
        assert rows["frame_index"].to_pylist() == list(range(episode.num_frames))


def test_stats_match_the_data(small_lerobot):
    stats = json.loads((small_lerobot / "meta" / "stats.json").read_text())
    state = np.array(_frames(small_lerobot)["observation.state"].to_pylist(), np.float64)
    np.testing.assert_allclose(stats["observation.state"]["mean"], state.mean(0), rtol=1e-6)
    np.testing.assert_allclose(stats["observation.state"]["std"], state.std(0), rtol=1e-5)
    assert np.array(stats["observation.images.head"]["mean"]).shape == (3, 1, 1)


def test_conversion_is_deterministic_and_worker_independent(small_dataset, small_lerobot, tmp_path):
    convert_dataset(small_dataset, tmp_path / "again", ConvertConfig(data_file_size_mb=0.2), workers=2)
    ours = sorted(p.relative_to(small_lerobot) for p in small_lerobot.rglob("*") if p.is_file())
    assert ours == sorted(p.relative_to(tmp_path / "again") for p in (tmp_path / "again").rglob("*") if p.is_file())
    for rel in ours:
        assert (tmp_path / "again" / rel).read_bytes() == (small_lerobot / rel).read_bytes(), rel


def test_validate_accepts_a_good_dataset(small_lerobot):
    assert validate_dataset(small_lerobot) == []


def test_validate_catches_a_deleted_frame(small_lerobot, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(small_lerobot, broken)
    path = data_files(broken)[0]
    table = pq.read_table(path)
    pq.write_table(pa.concat_tables([table.slice(0, 10), table.slice(11)]), path)
    problems = validate_dataset(broken)
    assert any("index is not continuous" in p for p in problems), problems
    assert any("frames" in p for p in problems)


def test_validate_catches_a_corrupt_file(small_lerobot, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(small_lerobot, broken)
    path = data_files(broken)[-1]
    path.write_bytes(path.read_bytes()[:200])
    problems = validate_dataset(broken)
    assert any(path.name in p and "cannot be read" in p for p in problems), problems


def test_validate_catches_tampered_stats(small_lerobot, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(small_lerobot, broken)
    stats = json.loads((broken / "meta" / "stats.json").read_text())
    stats["action"]["mean"][0] += 0.5
    (broken / "meta" / "stats.json").write_text(json.dumps(stats))
    assert validate_dataset(broken) == ["meta/stats.json: action mean does not match the data"]


def test_corrupt_mcap_input_is_named_and_leaves_no_dataset(small_dataset, tmp_path):
    raw = tmp_path / "raw"
    shutil.copytree(small_dataset, raw)
    victim = raw / "episode_000003.mcap"
    victim.write_bytes(victim.read_bytes()[:5000])
    out = tmp_path / "out"
    with pytest.raises(ConversionError, match="episode_000003.mcap"):
        convert_dataset(raw, out, ConvertConfig(), workers=1)
    assert not out.exists() and not (tmp_path / "out.tmp").exists()


def test_a_corrupt_first_episode_is_named_too(small_dataset, tmp_path):
    raw = tmp_path / "raw"
    shutil.copytree(small_dataset, raw)
    (raw / "episode_000000.mcap").write_bytes(b"garbage")
    with pytest.raises(ConversionError, match="episode_000000.mcap"):
        convert_dataset(raw, tmp_path / "out", ConvertConfig(), workers=1)


def test_failed_conversion_keeps_the_previous_dataset(small_dataset, small_lerobot, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(small_lerobot, out)
    raw = tmp_path / "raw"
    shutil.copytree(small_dataset, raw)
    (raw / "episode_000005.mcap").unlink()
    with pytest.raises(ConversionError, match="missing"):
        convert_dataset(raw, out, ConvertConfig(), workers=2)
    assert validate_dataset(out, raw_dir=small_dataset) == []


def test_hugging_face_datasets_loads_it_with_features(small_lerobot):
    import datasets
    import torch

    files = [str(p) for p in data_files(small_lerobot)]
    ds = datasets.load_dataset("parquet", data_files=files, split="train")
    assert isinstance(ds.features["observation.images.head"], datasets.Image)
    assert ds.features["observation.state"] == datasets.List(datasets.Value("float32"), length=5)
    assert ds.num_rows == 300
    assert ds[0]["observation.images.head"].size == (160, 120)
    batch = ds.with_format("torch")[:4]
    assert batch["observation.images.head"].shape == (4, 3, 120, 160)
    assert batch["observation.state"].dtype == torch.float32 and batch["observation.state"].shape == (4, 5)
    also = datasets.Dataset.from_parquet(files)
    assert also.features == ds.features


def test_validate_reports_missing_metadata_keys(small_lerobot, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(small_lerobot, broken)
    info = json.loads((broken / "meta" / "info.json").read_text())
    del info["total_frames"]
    (broken / "meta" / "info.json").write_text(json.dumps(info))
    assert validate_dataset(broken) == ["a required key is missing from the metadata: 'total_frames'"]

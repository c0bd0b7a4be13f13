"""MCAP -> LeRobot v3.0 conversion, validation, and loading with Hugging Face datasets."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline.config import CheckConfig, ConvertConfig
from pipeline.formats.checksums import sealed
from pipeline.formats.convert import ConversionError, convert_dataset
from pipeline.formats.lerobot import data_files, dataset_checksums, episode_files, read_episodes
from pipeline.formats.mcap_episode import read_episode
from pipeline.formats.png import decode_png
from pipeline.formats.validate import validate_dataset
from pipeline.outcome import check_outcome
from pipeline.schema import ActionSpec

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

REPO = Path(__file__).resolve().parents[2]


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
    assert "pvae" not in info  # LeRobot's DatasetInfo fields only; ours are in meta/pvae.json
    pvae = json.loads((small_lerobot / "meta" / "pvae.json").read_text())
    assert pvae["vocabulary"][0] == "<BOS/EOS>"
    assert pvae["data_files"] == len(data_files(small_lerobot)) > 1  # rolled over at 0.2 MB
    assert info["features"]["pvae.action"] == {"dtype": "string", "shape": [1], "names": None}
    assert info["features"]["pvae.seed"]["dtype"] == "int64"
    episodes = read_episodes(small_lerobot)
    assert episodes[0]["tasks"] == [episodes[0]["description"]] and len(episodes[0]["alternatives"]) == 8
    assert episodes[3]["dataset_from_index"] == 150 and episodes[3]["length"] == 50
    assert episodes[3]["action"] == "PUSH-RIGHT-FAST" and episodes[3]["arrangement"] == "red+blue"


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


def test_outcome_columns_are_the_recorders_check_frame_by_frame(small_dataset, small_lerobot):
    """next.success is the check on the poses after each frame's command: false at the start, true at the end."""
    manifest = json.loads((small_dataset / "manifest.json").read_text())
    check = CheckConfig(**manifest["check"])
    frames = _frames(small_lerobot)
    info = json.loads((small_lerobot / "meta" / "info.json").read_text())
    assert info["features"]["next.success"] == {"dtype": "bool", "shape": [1], "names": None}
    assert info["features"]["next.reward"]["dtype"] == "float32"
    for path in sorted(small_dataset.glob("episode_*.mcap")):
        episode = read_episode(path)
        record = episode.record
        rows = frames.filter(pa.compute.equal(frames["episode_index"], record.episode_index))
        success = np.array(rows["next.success"].to_pylist())
        poses = episode.object_poses
        action = ActionSpec(record.verb, record.side, record.speed)
        assert [check_outcome(action, poses[0], poses[t + 1], check).passed for t in range(len(poses) - 1)] \
            == success[:-1].tolist()
        assert not success[0] and success[-1]  # nothing has moved after one frame; every recording passes
        assert rows["next.done"].to_pylist() == [False] * (len(success) - 1) + [True]
        assert rows["next.reward"].to_pylist() == success.astype(float).tolist()


def test_validate_catches_done_before_the_last_frame(small_lerobot, tmp_path):
    broken = _broken(small_lerobot, tmp_path)
    def done_at_frame_3(table):
        values = table["next.done"].to_pylist()
        values[3] = True
        return _set_column(table, "next.done", values)

    _rewrite(data_files(broken)[0], done_at_frame_3)
    assert "data/chunk-000/file-000.parquet: episode 0 next.done is not true on its last frame alone" \
        in validate_dataset(broken)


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
    assert all(p.startswith("data/") for p in problems), problems  # the data file is to blame, not the statistics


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


def test_hugging_face_datasets_loads_the_folder_by_its_card(small_lerobot):
    """The card's configuration names the frame files: meta/'s Parquet files are not read as frames."""
    import datasets

    card = (small_lerobot / "README.md").read_text()
    assert card.startswith("---\n") and 'root="path/to/this/folder"' in card and "next.success" in card
    ds = datasets.load_dataset(str(small_lerobot), split="train")
    assert ds.num_rows == 300 and ds.features == datasets.Dataset.from_parquet(
        [str(p) for p in data_files(small_lerobot)]).features


def test_validate_reports_missing_metadata_keys(small_lerobot, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(small_lerobot, broken)
    info = json.loads((broken / "meta" / "info.json").read_text())
    del info["total_frames"]
    (broken / "meta" / "info.json").write_text(json.dumps(info))
    assert validate_dataset(broken) == ["meta/info.json: total_frames: missing"]


def test_tasks_are_the_pandas_index_lerobot_reads(small_lerobot):
    import pandas as pd

    tasks = pd.read_parquet(small_lerobot / "meta" / "tasks.parquet")
    assert tasks.index.name == "task" and list(tasks.columns) == ["task_index"]
    first = read_episodes(small_lerobot)[0]
    assert tasks.loc[first["description"], "task_index"] == 0


def test_per_episode_stats_and_quantiles_are_those_of_the_frames(small_lerobot):
    frames = _frames(small_lerobot)
    row = pq.read_table(episode_files(small_lerobot)[0]).to_pylist()[2]
    state = np.array(frames.filter(pa.compute.equal(frames["episode_index"], 2))["observation.state"].to_pylist(),
                     np.float64)
    np.testing.assert_allclose(row["stats/observation.state/q90"], np.quantile(state, 0.9, axis=0, method="inverted_cdf"), rtol=1e-12)
    np.testing.assert_allclose(row["stats/observation.state/std"], state.std(0), rtol=1e-9)
    assert row["stats/observation.images.head/count"] == [50]  # LeRobot samples every frame of a short episode
    assert np.array(row["stats/observation.images.head/q50"]).shape == (3, 1, 1)
    assert "stats/pvae.action/min" not in row and "stats/pvae.seed/min" in row  # no statistics of strings


def test_dataset_quantiles_aggregate_the_episodes(small_lerobot):
    stats = json.loads((small_lerobot / "meta" / "stats.json").read_text())
    rows = pq.read_table(episode_files(small_lerobot)[0]).to_pylist()
    counts = np.array([r["stats/action/count"][0] for r in rows], np.float64)
    q99 = np.array([r["stats/action/q99"] for r in rows])
    np.testing.assert_allclose(stats["action"]["q99"], (q99 * counts[:, None]).sum(0) / counts.sum(), rtol=1e-12)
    assert set(stats["observation.images.head"]) == {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}


def _broken(small_lerobot, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(small_lerobot, broken)
    return broken


def _rewrite(path, change):
    """Rewrite the Parquet file ``path`` as ``change(table)``."""
    pq.write_table(change(pq.read_table(path)), path)


def _set_column(table, name, values):
    """``table`` with column ``name`` replaced by ``values`` (of the column's type)."""
    index = table.column_names.index(name)
    return table.set_column(index, name, pa.array(values, table.schema.field(index).type))


def test_validate_catches_tasks_stored_as_a_plain_column(small_lerobot, tmp_path):
    broken = _broken(small_lerobot, tmp_path)
    _rewrite(broken / "meta" / "tasks.parquet", lambda t: pa.table({"task_index": t["task_index"], "task": t["task"]}))
    assert validate_dataset(broken) == ["meta/tasks.parquet: the task text is not its pandas index 'task' "
                                        "(LeRobot would read integers as the tasks)"]


def test_validate_catches_missing_per_episode_stats_and_quantiles(small_lerobot, tmp_path):
    broken = _broken(small_lerobot, tmp_path)
    _rewrite(episode_files(broken)[0], lambda t: t.drop_columns([c for c in t.column_names if c.startswith("stats/")]))
    (problem,) = validate_dataset(broken)
    assert problem.startswith("meta/episodes: no column stats/observation.images.head/min") and "statistics" in problem
    broken = _broken(small_lerobot, tmp_path / "2")
    stats = json.loads((broken / "meta" / "stats.json").read_text())
    del stats["observation.state"]["q01"]
    (broken / "meta" / "stats.json").write_text(json.dumps(stats))
    assert validate_dataset(broken) == ["meta/stats.json: observation.state has no q01 (LeRobot's QUANTILES "
                                        "normalisation needs q01..q99)"]


def test_validate_catches_per_episode_stats_that_do_not_match(small_lerobot, tmp_path):
    broken = _broken(small_lerobot, tmp_path)
    def shift_episode_4(table):
        column = table["stats/action/q50"].to_pylist()
        column[4] = [v + 1 for v in column[4]]
        return _set_column(table, "stats/action/q50", column)

    _rewrite(episode_files(broken)[0], shift_episode_4)
    assert validate_dataset(broken) == ["meta/episodes: episode 4 stats/action/q50 does not match its frames"]


def test_validate_catches_an_episode_fact_that_changes_within_the_episode(small_lerobot, tmp_path):
    broken = _broken(small_lerobot, tmp_path)
    def change_frame_3(table):
        values = table["pvae.action"].to_pylist()
        values[3] = "PULL-LEFT-SLOWLY"
        return _set_column(table, "pvae.action", values)

    _rewrite(data_files(broken)[0], change_frame_3)
    assert "data/chunk-000/file-000.parquet: episode 0 pvae.action is not one value throughout" in validate_dataset(broken)


def _reseal(root):
    """Record the checksums of the files as they are now in meta/pvae.json."""
    record = json.loads((root / "meta" / "pvae.json").read_text())
    record["data_files"] = len(data_files(root))
    (root / "meta" / "pvae.json").write_text(json.dumps(sealed(record, dataset_checksums(root))))


def test_validate_reads_row_groups_of_several_episodes(small_lerobot, tmp_path):
    """LeRobot's edit tools write a whole data file as one row group: the validator walks it episode by episode."""
    broken = _broken(small_lerobot, tmp_path)
    whole = _frames(broken)
    for path in data_files(broken):
        path.unlink()
    pq.write_table(whole, broken / "data" / "chunk-000" / "file-000.parquet", row_group_size=whole.num_rows)
    assert pq.ParquetFile(data_files(broken)[0]).num_row_groups == 1
    _rewrite(episode_files(broken)[0], lambda t: _set_column(t, "data/file_index", [0] * t.num_rows))
    assert validate_dataset(broken) == [
        "data/chunk-000/file-000.parquet: content differs from the checksum recorded when it was written (a byte "
        "changed since)", "meta/episodes/chunk-000/file-000.parquet: content differs from the checksum recorded when "
        "it was written (a byte changed since)",
        *(f"{p}: missing (meta/pvae.json records its checksum)" for p in sorted(
            set(json.loads((small_lerobot / "meta" / "pvae.json").read_text())["checksums"]) - set(
                dataset_checksums(broken))))]
    _reseal(broken)  # as a writer of the layout would, recording what it wrote
    assert validate_dataset(broken) == []


@pytest.mark.parametrize(("content", "message"), [
    ("{}", "'dataset' is missing"), ("[]", "a JSON list, expected an object"),
    ('{"dataset": "x", "named_by": "colour", "objects": [], "vocabulary": [], "config_hash": "h", "num_episodes": 1,'
     ' "check": {}, "episodes": [{"file": "e.mcap"}]}', "episodes[0] has no 'num_frames'"),
])
def test_a_manifest_of_the_wrong_shape_is_one_clear_line(small_dataset, tmp_path, content, message):
    raw = tmp_path / "raw"
    shutil.copytree(small_dataset, raw)
    (raw / "manifest.json").write_text(content)
    result = subprocess.run([sys.executable, "-m", "pipeline", "convert", "small", "--raw", str(raw),
                             "--out", str(tmp_path / "out"), "--params", str(REPO / "params.yaml")],
                            capture_output=True, text=True)
    assert result.returncode == 2 and message in result.stderr and "manifest.json" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr + result.stdout and not (tmp_path / "out").exists()


@pytest.mark.parametrize(("check", "message"), [
    (None, "has no 'check' (written by an older `pvae simulate`)"),
    ({"min_displacement": -1, "max_other_displacement": 0.005}, "check.min_displacement: Input should be greater than 0"),
    ({"min_displacement": 0.02, "max_other": 0.005}, "check.max_other: Extra inputs are not permitted"),
])
def test_a_manifest_without_its_check_thresholds_is_one_clear_line(small_dataset, tmp_path, check, message):
    raw = tmp_path / "raw"
    shutil.copytree(small_dataset, raw)
    manifest = json.loads((raw / "manifest.json").read_text())
    manifest.pop("check") if check is None else manifest.update(check=check)
    (raw / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ConversionError, match="manifest.json: ") as err:
        convert_dataset(raw, tmp_path / "out", ConvertConfig())
    assert message in str(err.value) and not (tmp_path / "out").exists()


def test_validate_names_a_deleted_data_file_once(small_lerobot, tmp_path):
    broken = _broken(small_lerobot, tmp_path)
    victim = data_files(broken)[0]
    victim.unlink()
    problems = validate_dataset(broken)
    assert problems[0].startswith(f"data/chunk-000/{victim.name}: missing (meta/episodes puts episodes 0-"), problems
    assert sum("not continuous" in p for p in problems) <= 1, problems


def test_a_foreign_or_unlisted_episode_is_named(small_dataset, tmp_path):
    from pipeline.config import SimulateConfig
    from pipeline.sim.dataset import simulate_dataset
    from tests.conftest import small_dataset_config

    other = tmp_path / "other"
    simulate_dataset("small", small_dataset_config(seed=8, sides=["left"], verbs=["push"]), SimulateConfig(), other)
    raw = tmp_path / "raw"
    shutil.copytree(small_dataset, raw)
    shutil.copy(other / "episode_000000.mcap", raw / "episode_000000.mcap")  # same name, other settings
    with pytest.raises(ConversionError, match=r"episode_000000.mcap: made with other settings"):
        convert_dataset(raw, tmp_path / "out", ConvertConfig())
    shutil.copy(small_dataset / "episode_000000.mcap", raw / "episode_000000.mcap")
    shutil.copy(small_dataset / "episode_000001.mcap", raw / "episode_000099.mcap")
    with pytest.raises(ConversionError, match=r"episode_000099.mcap: not listed in .*manifest.json"):
        convert_dataset(raw, tmp_path / "out", ConvertConfig())
    assert not (tmp_path / "out").exists()


def test_validate_raw_reads_every_mcap_with_its_crcs(small_dataset, small_lerobot, tmp_path):
    raw = tmp_path / "raw"
    shutil.copytree(small_dataset, raw)
    assert validate_dataset(small_lerobot, raw) == []
    victim = raw / "episode_000004.mcap"
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0x01
    victim.write_bytes(bytes(data))
    shutil.copy(raw / "episode_000001.mcap", raw / "episode_000042.mcap")
    problems = validate_dataset(small_lerobot, raw)
    assert any(p.startswith(f"{raw / 'episode_000042.mcap'}: not listed") for p in problems), problems
    assert any(p.startswith(f"{victim}: damaged") for p in problems), problems


def test_convert_refuses_an_output_folder_another_run_writes(small_dataset, tmp_path):
    from pipeline.files import output_lock

    with output_lock(tmp_path / "out"):
        result = subprocess.run([sys.executable, "-m", "pipeline", "convert", "small", "--raw", str(small_dataset),
                                 "--out", str(tmp_path / "out"), "--params", str(REPO / "params.yaml")],
                                capture_output=True, text=True)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "another run is writing it (pid" in result.stderr and not (tmp_path / "out").exists()

"""Rerun: our recordings and our MCAP files, read back headlessly."""

import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
import rerun.chunk as rrc

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

ARM = ["l_shoulder_z", "l_shoulder_y", "l_arm_x", "l_elbow_y", "l_wrist_z"]


def _rows_per_entity(path: Path) -> Counter:
    reader = rrc.RrdReader(path)
    store = reader.store(store=reader.recordings()[0])
    rows: Counter = Counter()
    for chunk in store.stream().to_chunks():
        rows[chunk.entity_path] += 0 if chunk.is_static else chunk.num_rows
        rows.setdefault(chunk.entity_path, 0)
    return rows


def _view(target: str, tmp_path: Path, *extra: str) -> Path:
    out = tmp_path / "episode.rrd"
    result = subprocess.run([sys.executable, "-m", "pipeline", "view", target, "--save", str(out), *extra],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return out


def _assert_full_view(rows: Counter, frames: int) -> None:
    assert rows["/camera/head"] == frames
    for joint in ARM:
        assert rows[f"/joints/{joint}"] == frames and rows[f"/joints/{joint}/command"] == frames
    assert rows["/transforms"] == 5 * frames  # the five arm joints animate the URDF
    assert rows["/world/objects"] == frames
    assert "/description" in rows and "/robot/nico" in rows
    assert any(path.startswith("/robot/nico/visual_geometries/l_hand") for path in rows)


def test_view_a_raw_mcap_episode(small_dataset, tmp_path):
    rows = _rows_per_entity(_view(str(small_dataset / "episode_000001.mcap"), tmp_path))
    _assert_full_view(rows, 50)


def test_view_an_episode_of_a_converted_dataset(small_lerobot, tmp_path):
    rows = _rows_per_entity(_view(str(small_lerobot), tmp_path, "--episode", "4"))
    _assert_full_view(rows, 50)


def test_view_reports_a_missing_episode(small_lerobot, tmp_path):
    result = subprocess.run([sys.executable, "-m", "pipeline", "view", str(small_lerobot), "--episode", "99",
                             "--save", str(tmp_path / "x.rrd")], capture_output=True, text=True)
    assert result.returncode == 2 and "no episode 99" in result.stderr and "Traceback" not in result.stderr


def test_rerun_decodes_our_mcap_files(small_dataset, tmp_path):
    """Rerun's own MCAP loader (foxglove + urdf decoders) reads the camera, transforms and robot."""
    rerun = Path(sys.executable).with_name("rerun")
    out = tmp_path / "converted.rrd"
    result = subprocess.run([str(rerun), "mcap", "convert", str(small_dataset / "episode_000000.mcap"), "-o", str(out)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    reader = rrc.RrdReader(out)
    store = reader.store(store=reader.recordings()[0])
    images = [c for c in store.stream().to_chunks() if c.entity_path == "/camera/head/image"]
    columns = {name for chunk in images for name in chunk.to_record_batch().schema.names}
    assert sum(c.num_rows for c in images if not c.is_static) == 50
    assert any("Image:buffer" in name for name in columns), columns
    entities = set(store.schema().entity_paths())
    assert "/tf" in entities and any(path.startswith("/nico") for path in entities)


def test_view_names_a_deleted_data_file_and_checks_source(small_lerobot, tmp_path):
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(small_lerobot, broken)
    victim = sorted((broken / "data").rglob("*.parquet"))[0]
    victim.unlink()
    result = subprocess.run([sys.executable, "-m", "pipeline", "view", str(broken), "--episode", "0",
                             "--save", str(tmp_path / "x.rrd")], capture_output=True, text=True)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert victim.name in result.stderr and "None" not in result.stderr, result.stderr
    result = subprocess.run([sys.executable, "-m", "pipeline", "view", "colours", "--source", "foo"],
                            capture_output=True, text=True)
    assert result.returncode == 2 and "--source 'foo': expected 'dataset'" in result.stderr, result.stderr

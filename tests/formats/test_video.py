"""The camera as video (``convert.video``): LeRobot's codec and layout, the same bytes everywhere, the statistics kept."""

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import av
import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline.config import ConvertConfig
from pipeline.formats.convert import convert_dataset
from pipeline.formats.lerobot import IMAGE_KEY, data_files, episode_files
from pipeline.formats.mcap_episode import read_episode
from pipeline.formats.validate import validate_dataset
from pipeline.formats.video import VideoWriter, rgb_to_yuv420p, video_files, video_info

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def small_video(small_dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("video") / "small"
    convert_dataset(small_dataset, out, ConvertConfig(video=True), workers=2)
    return out


def _digest(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_yuv_is_bt601_limited_range_with_each_blocks_mean_chroma():
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (2, 4, 6, 3), dtype=np.uint8)
    yuv = rgb_to_yuv420p(frames)
    assert yuv.shape == (2, 6, 6) and yuv.dtype == np.uint8
    rgb = frames.astype(np.float64)
    y = 16 + (65.738 * rgb[..., 0] + 129.057 * rgb[..., 1] + 25.064 * rgb[..., 2]) / 256
    block = rgb.reshape(2, 2, 2, 3, 2, 3).mean((2, 4))
    u = 128 + (-37.945 * block[..., 0] - 74.494 * block[..., 1] + 112.439 * block[..., 2]) / 256
    assert np.abs(yuv[:, :4].astype(float) - y).max() <= 1
    assert np.abs(yuv[:, 4:5].reshape(2, 2, 3).astype(float) - u).max() <= 1
    assert rgb_to_yuv420p(np.zeros((1, 4, 4, 3), np.uint8)).ravel().tolist() == [16] * 16 + [128] * 8


def test_the_encoder_gives_the_same_bytes_with_its_c_code_and_one_thread(tmp_path):
    """What makes the video bytes independent of the CPU: SVT-AV1's SIMD kernels equal its C code."""
    rng = np.random.default_rng(1)
    frames = rgb_to_yuv420p(np.clip(rng.normal(128, 40, (12, 120, 160, 3)), 0, 255).astype(np.uint8))
    files = []
    for name, extra in (("default", ""), ("c", "asm=c:lp=1")):
        writer = VideoWriter(tmp_path / name, IMAGE_KEY, 20, 1000, extra_params=extra)
        writer.write(frames[:5])
        writer.write(frames[5:])
        writer.close()
        files += video_files(tmp_path / name)
    assert files[0].read_bytes() == files[1].read_bytes()


def test_the_encoder_leaves_the_writing_threads_scheduling_as_it_was(tmp_path):
    """SVT-AV1 makes the thread that starts it real-time where it may (as root, as here and in CI)."""
    import os

    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    frames = rgb_to_yuv420p(np.zeros((3, 64, 64, 3), np.uint8))
    writer = VideoWriter(tmp_path, IMAGE_KEY, 20, 1000)
    writer.write(frames)
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before
    writer.close()
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before == (os.SCHED_OTHER, 0)


def test_a_video_dataset_is_lerobots_layout_and_validates(small_dataset, small_video, small_lerobot):
    info = json.loads((small_video / "meta" / "info.json").read_text())
    camera = info["features"][IMAGE_KEY]
    assert camera["dtype"] == "video" and camera["info"] == video_info(120, 160, 20)
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    assert [p.relative_to(small_video).as_posix() for p in video_files(small_video)] == [
        "videos/observation.images.head/chunk-000/file-000.mp4"]
    assert IMAGE_KEY not in pq.read_schema(data_files(small_video)[0]).names  # frames only in the video
    episodes = pq.read_table(episode_files(small_video)[0]).to_pylist()
    prefix = f"videos/{IMAGE_KEY}/"
    assert [e[prefix + "from_timestamp"] for e in episodes] == [sum(x["length"] for x in episodes[:i]) / 20
                                                                 for i in range(len(episodes))]
    assert validate_dataset(small_video, raw_dir=small_dataset) == []
    # The camera's statistics are those of the frames, as in the PNG dataset: LeRobot normalises by them.
    stats = [json.loads((root / "meta" / "stats.json").read_text())[IMAGE_KEY] for root in (small_video, small_lerobot)]
    assert stats[0] == stats[1]


def test_video_frames_decode_to_the_recorded_frames_within_the_codecs_loss(small_dataset, small_video):
    recorded = np.concatenate([read_episode(p).images for p in sorted(small_dataset.glob("episode_*.mcap"))])
    with av.open(str(video_files(small_video)[0])) as container:
        decoded = np.stack([frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)])
    assert decoded.shape == recorded.shape
    error = np.abs(decoded.astype(np.int16) - recorded).mean(axis=(1, 2, 3))
    assert error.max() < 4  # levels of 255, AV1 at CRF 30 (LeRobot's default)


def test_a_video_dataset_is_the_same_bytes_for_any_worker_count(small_dataset, small_video, tmp_path):
    again = tmp_path / "again"
    convert_dataset(small_dataset, again, ConvertConfig(video=True), workers=1)
    assert _digest(again) == _digest(small_video)


def test_validate_names_a_video_file_that_lost_frames_or_is_gone(small_dataset, small_video, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(small_video, broken)
    path = video_files(broken)[0]
    short = VideoWriter(tmp_path / "short", IMAGE_KEY, 20, 1000)  # the same file without its last episode
    for mcap in sorted(small_dataset.glob("episode_*.mcap"))[:-1]:
        short.write(rgb_to_yuv420p(read_episode(mcap).images))
    short.close()
    shutil.copy(video_files(tmp_path / "short")[0], path)
    name = "videos/observation.images.head/chunk-000/file-000.mp4"
    problems = validate_dataset(broken)
    assert [p for p in problems if p.startswith(name)] == [f"{name}: 250 frames, meta/episodes puts 300 in it"]
    path.unlink()
    assert f"{name}: missing (meta/episodes puts episodes of {IMAGE_KEY} in it)" in validate_dataset(broken)


def test_video_with_shards_is_one_clear_line(small_dataset, tmp_path):
    result = subprocess.run([sys.executable, "-m", "pipeline", "convert", "small", "--raw", str(small_dataset),
                             "--out", str(tmp_path / "out"), "--video", "--shards", "2", "--params",
                             str(REPO / "params.yaml")], capture_output=True, text=True)
    assert result.returncode == 2 and "video: a dataset of videos is written in one pass" in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "out").exists()


def test_hugging_face_datasets_loads_a_video_datasets_frame_rows_by_its_card(small_video):
    import datasets

    ds = datasets.load_dataset(str(small_video), split="train")
    assert ds.num_rows == 300 and IMAGE_KEY not in ds.features and "next.success" in ds.features

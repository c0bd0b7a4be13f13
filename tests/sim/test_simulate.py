"""The simulate stage end to end on a small real dataset."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from pipeline.config import CheckConfig, SimulateConfig
from pipeline.formats.mcap_episode import (
    IMAGE_TOPIC,
    JOINT_COMMANDS_TOPIC,
    JOINT_STATES_TOPIC,
    read_episode,
)
from pipeline.outputs import OutputRefused
from pipeline.schema import ActionSpec
from pipeline.sim.dataset import SimulationError, simulate_dataset
from tests.conftest import small_dataset_config

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

REPO = Path(__file__).resolve().parents[2]


def _episodes(folder: Path) -> list[Path]:
    return sorted(folder.glob("episode_*.mcap"))


def test_manifest_lists_every_episode(small_dataset):
    manifest = json.loads((small_dataset / "manifest.json").read_text())
    assert manifest["num_episodes"] == 6 == len(_episodes(small_dataset))
    assert manifest["num_frames"] == 6 * 50
    assert [e["file"] for e in manifest["episodes"]] == [p.name for p in _episodes(small_dataset)]
    assert {e["action"] for e in manifest["episodes"]} == {
        f"{v}-{s}-FAST" for v in ("PUSH", "PULL", "SLIDE") for s in ("LEFT", "RIGHT")
    }
    assert manifest["vocabulary"][0] == "<BOS/EOS>"
    assert all(isinstance(e["seed"], int) and e["redraws"] >= 0 for e in manifest["episodes"])


def test_mcap_topics_frames_and_shapes(small_dataset):
    for path in _episodes(small_dataset):
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
            schemas = {summary.channels[cid].topic: summary.schemas[summary.channels[cid].schema_id].name
                       for cid in summary.channels}
        assert counts == {IMAGE_TOPIC: 50, JOINT_STATES_TOPIC: 50, JOINT_COMMANDS_TOPIC: 50, "/tf": 50,
                          "/robot_description": 1, "/episode": 1}
        assert schemas[IMAGE_TOPIC] == "foxglove.RawImage"
        assert schemas["/tf"] == "foxglove.FrameTransforms"
        assert schemas["/robot_description"] == "std_msgs/msg/String"
        episode = read_episode(path)
        assert episode.images.shape == (50, 120, 160, 3) and episode.images.dtype == np.uint8
        assert episode.joint_positions.shape == episode.joint_commands.shape == (50, 5)
        assert episode.joint_names == ["l_shoulder_z", "l_shoulder_y", "l_arm_x", "l_elbow_y", "l_wrist_z"]
        assert np.all(np.diff(episode.times_ns) == 50_000_000)  # 20 fps simulation time
        assert episode.images.std() > 10  # a real rendered scene, not a blank frame
        assert "<robot" in episode.urdf


def test_generic_protobuf_decoding_reads_our_images(small_dataset):
    """What Foxglove does: decode with the schema embedded in the file, not our classes."""
    from mcap_protobuf.decoder import DecoderFactory

    with open(_episodes(small_dataset)[0], "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        _, _, _, image = next(reader.iter_decoded_messages(topics=[IMAGE_TOPIC]))
    assert (image.width, image.height, image.encoding) == (160, 120, "rgb8")
    assert len(image.data) == 160 * 120 * 3


def test_objects_move_as_commanded(small_dataset):
    for path in _episodes(small_dataset):
        episode = read_episode(path)
        record = episode.record
        action = ActionSpec(record.verb, record.side, record.speed)
        target = 0 if record.side == "left" else 1
        moved = episode.object_poses[-1, :, :2] - episode.object_poses[0, :, :2]
        along = moved[target] @ action.direction
        across = abs(moved[target] @ np.array([-action.direction[1], action.direction[0]]))
        assert along > 0.015, (record.action, moved)
        assert across < along, record.action
        assert np.linalg.norm(moved[1 - target]) < 0.005, record.action
        assert record.target_displacement >= 0.02 and record.other_displacement <= 0.005


def test_arm_follows_its_commands(small_dataset):
    episode = read_episode(_episodes(small_dataset)[0])
    assert np.abs(episode.joint_positions[1:] - episode.joint_commands[:-1]).mean() < 0.1
    assert np.ptp(episode.joint_positions, axis=0).max() > 0.3  # the arm really moves


def test_regeneration_is_byte_identical_with_any_worker_count(small_dataset, tmp_path):
    simulate_dataset("small", small_dataset_config(), SimulateConfig(), tmp_path / "again", workers=2)
    for path in _episodes(small_dataset) + [small_dataset / "manifest.json"]:
        assert (tmp_path / "again" / path.name).read_bytes() == path.read_bytes(), path.name


def test_resume_after_a_killed_run(small_dataset, tmp_path):
    out = tmp_path / "killed"
    (tmp_path / "none.yaml").write_text("# an empty params file: every field at its code default, as the fixture\n")
    cmd = [sys.executable, "-m", "pipeline", "simulate", "small", "--objects", "red,green,blue",
           "--arrangement", "red+blue", "--speeds", "fast", "--repetitions", "1", "--seed", "7",
           "--workers", "1", "--out", str(out), "--params", str(tmp_path / "none.yaml")]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 120
    while len(_episodes(out)) < 2 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 2 <= len(_episodes(out)) < 6
    assert not (out / "manifest.json").exists()  # an interrupted run never looks complete
    for path in _episodes(out):  # whatever was left is complete: renamed only after writing
        read_episode(path)
    finished = len(_episodes(out))
    result = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert f"{finished} kept from an earlier run" in result.stderr
    assert not list(out.glob("*.tmp"))
    for path in _episodes(small_dataset) + [small_dataset / "manifest.json"]:
        assert (out / path.name).read_bytes() == path.read_bytes(), path.name


def test_stale_episodes_are_regenerated_when_params_change(small_dataset, tmp_path):
    out = tmp_path / "stale"
    out.mkdir()
    first = _episodes(small_dataset)[0]
    (out / first.name).write_bytes(first.read_bytes())
    (out / "episode_000099.mcap").write_bytes(b"not an mcap file")
    config = small_dataset_config(seed=8, sides=["left"], verbs=["push"])
    with pytest.raises(OutputRefused, match="holds 1 episode\\(s\\) of an unfinished recording with other settings"):
        simulate_dataset("small", config, SimulateConfig(), out, workers=1)  # the user did not say --overwrite
    summary = simulate_dataset("small", config, SimulateConfig(), out, workers=1, overwrite=True)
    assert summary.recorded == 1 and summary.skipped == 0
    assert [p.name for p in _episodes(out)] == ["episode_000000.mcap"]
    assert read_episode(out / "episode_000000.mcap").record.seed != read_episode(first).record.seed


def test_an_episode_that_keeps_failing_its_check_is_a_clear_error(tmp_path):
    sim = SimulateConfig(check=CheckConfig(min_displacement=1.0, max_redraws=1))
    (tmp_path / "manifest.json").write_text("{}")  # from an earlier, complete run
    config = small_dataset_config(sides=["left"], verbs=["push"])
    with pytest.raises(OutputRefused, match="manifest.json is not one of `pvae simulate`"):
        simulate_dataset("small", config, sim, tmp_path, workers=1)
    with pytest.raises(SimulationError, match=r"PUSH-LEFT-FAST on red\+blue\) failed its check 2 times"):
        simulate_dataset("small", config, sim, tmp_path, workers=1, overwrite=True)
    assert not _episodes(tmp_path)
    assert not (tmp_path / "manifest.json").exists()  # an unfinished re-run never looks complete


def test_shapes_are_simulated_too(tmp_path):
    config = small_dataset_config(named_by="shape", groups=[["duck", "car", "lego"]], arrangements=["duck+lego"],
                                  verbs=["slide"])
    simulate_dataset("toys", config, SimulateConfig(), tmp_path, workers=1)
    episodes = [read_episode(p) for p in _episodes(tmp_path)]
    assert [e.record.description for e in episodes] == ["slide duck fast", "slide lego fast"]
    assert episodes[0].record.objects["left"] == {"word": "duck", "shape": "duck", "colour": "yellow"}


def test_resume_records_a_byte_flipped_episode_again(small_dataset, tmp_path):
    out = tmp_path / "flipped"
    shutil.copytree(small_dataset, out)
    victim = out / "episode_000002.mcap"
    data = bytearray(victim.read_bytes())
    data[len(data) // 3] ^= 0x01  # one bit inside a chunk: metadata still parses, the chunk CRC does not match
    victim.write_bytes(bytes(data))
    summary = simulate_dataset("small", small_dataset_config(), SimulateConfig(), out, workers=1)
    assert (summary.recorded, summary.skipped) == (1, 5)
    for path in _episodes(small_dataset) + [small_dataset / "manifest.json"]:
        assert (out / path.name).read_bytes() == path.read_bytes(), path.name


def test_a_second_writer_of_the_same_folder_is_refused_and_nothing_is_lost(small_dataset, tmp_path):
    out = tmp_path / "shared"
    (tmp_path / "none.yaml").write_text("# an empty params file: every field at its code default, as the fixture\n")
    cmd = [sys.executable, "-m", "pipeline", "simulate", "small", "--objects", "red,green,blue",
           "--arrangement", "red+blue", "--speeds", "fast", "--repetitions", "1", "--workers", "1",
           "--out", str(out), "--params", str(tmp_path / "none.yaml")]
    first = subprocess.Popen([*cmd, "--seed", "7"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (tmp_path / "shared.lock.owner").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    second = subprocess.run([*cmd, "--seed", "8"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert second.returncode == 2 and "Traceback" not in second.stderr, second.stderr
    assert f"another run is writing it (pid {first.pid} on host" in second.stderr, second.stderr
    assert first.wait(timeout=300) == 0, first.stderr.read()
    for path in _episodes(small_dataset) + [small_dataset / "manifest.json"]:  # the first run's output, whole
        assert (out / path.name).read_bytes() == path.read_bytes(), path.name


def test_the_lock_of_a_killed_run_is_taken_over(tmp_path):
    from pipeline.files import output_lock

    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom pathlib import Path\n"
                               "from pipeline.files import output_lock\n"
                               "with output_lock(Path(sys.argv[1])):\n    print('held', flush=True); time.sleep(60)",
                               str(tmp_path / "out")], cwd=REPO, stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    holder.kill()
    holder.wait()
    with output_lock(tmp_path / "out"):  # the operating system released the dead process's lock
        assert "on host" in (tmp_path / "out.lock.owner").read_text()
    assert not (tmp_path / "out.lock.owner").exists()

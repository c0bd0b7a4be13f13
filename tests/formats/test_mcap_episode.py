import numpy as np
import pytest

from pipeline.formats.mcap_episode import EpisodeFileError, read_episode, read_record, write_episode

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)


def test_round_trip_is_exact(small_dataset, tmp_path):
    source = sorted(small_dataset.glob("episode_*.mcap"))[0]
    episode = read_episode(source)
    copy = tmp_path / source.name
    write_episode(episode, copy)
    again = read_episode(copy)
    for field in ("times_ns", "images", "joint_positions", "joint_velocities", "joint_commands", "object_poses"):
        assert np.array_equal(getattr(again, field), getattr(episode, field)), field
    np.testing.assert_allclose(again.link_poses, episode.link_poses, atol=1e-12)
    assert again.record == episode.record == read_record(copy)


def test_truncated_and_corrupt_files_name_the_file(small_dataset, tmp_path):
    data = sorted(small_dataset.glob("episode_*.mcap"))[0].read_bytes()
    truncated = tmp_path / "episode_000000.mcap"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(EpisodeFileError, match="episode_000000.mcap"):
        read_episode(truncated)
    garbage = tmp_path / "episode_000001.mcap"
    garbage.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    with pytest.raises(EpisodeFileError, match="episode_000001.mcap"):
        read_record(garbage)
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF
    bad = tmp_path / "episode_000002.mcap"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(EpisodeFileError, match="episode_000002.mcap"):
        read_episode(bad)

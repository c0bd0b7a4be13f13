"""Damaged or mixed-up episode files, met by ``pvae convert`` as a user runs it: one line naming the file,
exit 2, no traceback, and no dataset written."""

from __future__ import annotations

import shutil

import pytest

from pipeline.config import SimulateConfig
from pipeline.sim.dataset import simulate_dataset
from tests.conftest import small_dataset_config
from tests.faults.common import assert_one_line_error, run_pvae


def _corrupt(raw, other):
    victim = raw / "episode_000003.mcap"
    data = bytearray(victim.read_bytes())
    data[len(data) // 3] ^= 0x01
    victim.write_bytes(bytes(data))


def _truncate(raw, other):
    victim = raw / "episode_000003.mcap"
    victim.write_bytes(victim.read_bytes()[:5000])


def _foreign(raw, other):
    shutil.copy(other / "episode_000000.mcap", raw / "episode_000003.mcap")


def _unlisted(raw, other):
    shutil.copy(raw / "episode_000001.mcap", raw / "episode_000099.mcap")


@pytest.fixture(scope="module")
def other_settings(tmp_path_factory):
    out = tmp_path_factory.mktemp("other") / "raw"
    simulate_dataset("small", small_dataset_config(seed=8, sides=["left"], verbs=["push"]), SimulateConfig(), out)
    return out


@pytest.mark.parametrize(("damage", "message"), [
    (_corrupt, "episode_000003.mcap: "), (_truncate, "episode_000003.mcap: "),
    (_foreign, "episode_000003.mcap: made with other settings"), (_unlisted, "episode_000099.mcap: not listed in"),
])
def test_a_bad_episode_file_is_named_in_one_line(small_dataset, other_settings, tmp_path, damage, message):
    raw = tmp_path / "raw"
    shutil.copytree(small_dataset, raw)
    damage(raw, other_settings)
    result = run_pvae("convert", "small", "--raw", str(raw), "--out", str(tmp_path / "out"), "--params", "params.yaml")
    assert_one_line_error(result, 2, message)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.lock", "raw"]

"""The CAEs of Table 1: shapes, parameter counts, branch independence, training, files, features."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.config import CAETrainConfig
from pipeline.formats.features import FeatureFileError, FeatureTable, read_features, write_features
from pipeline.vision.cae import ChannelSeparatedCAE, ConvAutoencoder, RegularCAE
from pipeline.vision.extract import extract_features
from pipeline.vision.probe import object_probe, object_signal
from pipeline.vision.train import load_cae, save_cae, train_cae


def _count(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def test_layer_shapes_follow_table_1():
    x = torch.rand(2, 3, 120, 160)
    for model, features in ((ChannelSeparatedCAE(), 30), (RegularCAE(), 30)):
        branch = model.branches[0]
        channels = 1 if len(model.branches) == 3 else 3
        conv = branch.encoder_conv(x[:, :channels])
        assert conv.shape == (2, 64, 3, 4) and conv.flatten(1).shape[1] == 768  # after conv 4
        assert branch.encode(x[:, :channels]).shape == (2, 10 if channels == 1 else 30)  # FC 3
        assert model.encode(x).shape == (2, features)
        assert model(x).shape == (2, 3, 120, 160)
        assert 0 <= model(x).min() and model(x).max() <= 1


def test_parameter_counts():
    cs, regular, single = ChannelSeparatedCAE(), RegularCAE(), ConvAutoencoder(1, 10)
    assert _count(cs) == 3 * _count(single)  # three independent per-channel autoencoders
    assert 2.9 < _count(cs) / _count(regular) < 3.0  # ~3x the regular CAE of the same plan
    assert {id(p) for p in cs.branches[0].parameters()}.isdisjoint(id(p) for p in cs.branches[1].parameters())


def test_each_branch_learns_exactly_as_a_separate_single_channel_model():
    torch.manual_seed(0)
    cs = ChannelSeparatedCAE()
    single = ConvAutoencoder(1, 10).to(memory_format=torch.channels_last)
    single.load_state_dict(cs.branches[1].state_dict())
    images = torch.rand(4, 3, 120, 160)
    cs.loss(images).backward()
    single.loss(images[:, 1:2].contiguous(memory_format=torch.channels_last)).backward()
    for (name, a), b in zip(cs.branches[1].named_parameters(), single.parameters(), strict=True):
        torch.testing.assert_close(a.grad, b.grad, rtol=1e-5, atol=1e-7, msg=name)
    # The green branch never sees the red and blue channels.
    before = [p.grad.clone() for p in cs.branches[1].parameters()]
    cs.zero_grad()
    other = images.clone()
    other[:, [0, 2]] = torch.rand(4, 2, 120, 160)
    cs.loss(other).backward()
    for a, b in zip(cs.branches[1].parameters(), before, strict=True):
        torch.testing.assert_close(a.grad, b, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("kind", ["regular", "channel-separated"])
def test_short_training_lowers_the_loss_and_round_trips(small_lerobot, tmp_path, kind):
    config = CAETrainConfig(iterations=40, batch_size=16, frames_per_episode=10, log_every=10)
    weights = tmp_path / "cae.safetensors"
    result = train_cae(small_lerobot, kind, config, weights, tmp_path / "loss.csv", tmp_path / "recon.png")
    curve = np.loadtxt(tmp_path / "loss.csv", delimiter=",", skiprows=1, usecols=(0, 1))  # no held-out columns
    assert curve.shape == (4, 2) and curve[-1, 1] < curve[0, 1]
    assert result.frames == 60 and (tmp_path / "recon.png").stat().st_size > 1000
    model = load_cae(weights)
    sidecar = json.loads(weights.with_suffix(".json").read_text())
    assert sidecar["model"]["kind"] == kind.replace("-", "_") and sidecar["training"]["iterations"] == 40
    assert weights.read_bytes()[8:9] == b"{"  # a safetensors JSON header, not a pickle
    again = tmp_path / "again.safetensors"
    save_cae(model, again, sidecar["training"])
    x = torch.rand(3, 3, 120, 160)
    with torch.no_grad():
        torch.testing.assert_close(load_cae(again).encode(x), model.encode(x))


def test_training_is_deterministic(small_lerobot, tmp_path):
    config = CAETrainConfig(iterations=5, batch_size=8, frames_per_episode=4, log_every=5)
    for name in ("a", "b"):
        train_cae(small_lerobot, "regular", config, tmp_path / f"{name}.safetensors", tmp_path / f"{name}.csv",
                  tmp_path / f"{name}.png")
    assert (tmp_path / "a.safetensors").read_bytes() == (tmp_path / "b.safetensors").read_bytes()


def test_features_are_aligned_with_the_dataset_and_probed(small_lerobot, tmp_path):
    weights = tmp_path / "cae.safetensors"
    save_cae(ChannelSeparatedCAE(), weights, {})
    out = tmp_path / "features.parquet"
    table = extract_features(small_lerobot, weights, out, batch=64)
    assert table.features.shape == (300, 30) and table.features.dtype == np.float32
    back = read_features(out, dataset_root=small_lerobot)
    np.testing.assert_array_equal(back.features, table.features)
    probe = object_probe(back, small_lerobot, folds=2)
    assert 0 <= probe["left_accuracy"] <= 1 and probe["episodes"] == 6
    assert 0 < probe["first_frame_variance"] < 1 and 0 <= probe["arrangement_share"] <= 1
    shifted = back
    shifted.frame_index = np.roll(shifted.frame_index, 1)
    write_features(tmp_path / "bad.parquet", shifted)
    with pytest.raises(FeatureFileError, match="row 0 is episode 0 frame 49"):
        read_features(tmp_path / "bad.parquet", dataset_root=small_lerobot)


def _scene_and_arm(offsets: list[float], frames: int = 10) -> FeatureTable:
    """Every episode the same arm motion over time plus its own constant scene offset."""
    arm = np.sin(np.arange(frames))
    values = np.concatenate([arm + offset for offset in offsets])[:, None].repeat(2, 1)
    return FeatureTable(np.repeat(np.arange(len(offsets)), frames), np.tile(np.arange(frames), len(offsets)),
                        values.astype(np.float32), "toy", "regular")


def test_the_object_signal_is_the_scenes_share_of_the_models_input():
    a, arm_variance = 0.1, np.var(np.sin(np.arange(10)))
    by_arrangement = object_signal(_scene_and_arm([a, a, -a, -a]), np.array(["x", "x", "y", "y"]))
    assert by_arrangement["first_frame_variance"] == pytest.approx(a ** 2 / (arm_variance + a ** 2), rel=1e-3)
    assert by_arrangement["arrangement_share"] == 1.0
    within = object_signal(_scene_and_arm([a, -a, a, -a]), np.array(["x", "x", "y", "y"]))
    assert within["arrangement_share"] == 0.0  # each arrangement's two episodes differ, the arrangements do not


def test_cli_rejects_an_unknown_kind(tmp_path):
    result = subprocess.run([sys.executable, "-m", "pipeline", "cae", "train", "colours", "--kind", "fancy"],
                            capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 2 and "unknown CAE kind 'fancy'" in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize(("args", "message"), [
    (["--fold", "exp1c"], "--fold 'exp1c': expected EXPERIMENT:K, e.g. exp1c:0"),
    (["--fold", "nope:0"], "experiments.nope: no such experiment"),
    (["colours", "--fold", "exp1c:0"], "--fold exp1c:0: experiment exp1c is on dataset shapes, not colours"),
    (["--fold", "exp1c:9"], "--fold exp1c:9: experiment exp1c has folds 0..3"),
    ([], "missing argument DATASET (or --fold EXPERIMENT:K, whose experiment names it)"),
])
def test_a_folds_cae_is_named_by_an_experiment_and_fold_of_its_dataset(args, message, tmp_path):
    """`pvae cae train --fold EXPERIMENT:K`: a bad fold is one line naming it, before anything is trained."""
    import shutil

    from typer.testing import CliRunner

    from pipeline.cli import app

    shutil.copy(Path(__file__).resolve().parents[2] / "params.yaml", tmp_path / "params.yaml")
    for dataset in ("colours", "shapes"):  # a converted dataset's marker: the fold is checked next
        (tmp_path / "data" / "lerobot" / dataset / "meta").mkdir(parents=True)
        (tmp_path / "data" / "lerobot" / dataset / "meta" / "info.json").write_text("{}")
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(tmp_path)
        result = CliRunner().invoke(app, ["cae", "train", *args])
    assert result.exit_code == 2, result.output
    assert message in " ".join(result.output.split()) and "Traceback" not in result.output
    assert not (tmp_path / "models").exists()

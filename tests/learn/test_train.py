"""Training on the small real dataset: learning, exact resumption, ensembles, PRAE, files on disk.

The small dataset has one arrangement and 6 actions; the split code always keeps a test side (at
least 2 folds, never an empty side), so every run here trains on the 3 training patterns of one of
2 folds. With hidden 32, latent 16, all 3 episodes per batch and a constant lr of 0.03, every
PVAE and PRAE run (train.seed 0..7) had learnt action→language on its training episodes after 100
steps (seeds 0..5 already after 80; 40–60 steps were not always enough); the fixture trains 100.
"""

from __future__ import annotations

import json
import shutil
import struct

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from pipeline.formats.features import read_features, write_features
from pipeline.learn import train as train_module
from pipeline.learn.checkpoint import CheckpointError, load_member, save_member, sidecar_path
from pipeline.learn.evaluate import evaluate_run
from pipeline.learn.runs import load_experiment_data, plan_runs
from pipeline.learn.train import EnsembleTrainer, group_runs, train_group, warn_emulated_bfloat16
from tests.learn.common import EXPERIMENT, make_params


def _tensors_equal(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_pvae_learns_action_to_language_on_its_training_episodes(trained):
    for run in trained.runs:
        metrics, latents = evaluate_run(run.weights_path(trained.models), trained.episodes)
        train = metrics["train"]["action_to_language"]
        assert train == {"accuracy": 1.0, "true": 3, "false": 0,
                         "wrong_words": {"verb": 0, "object": 0, "speed": 0, "eos": 0}}, run.key
        assert metrics["test"]["action_to_language"]["true"] + metrics["test"]["action_to_language"]["false"] == 3
        assert latents["language"].shape == (3, 16) and list(latents["episode_index"]) == list(run.split.test)
    (result,) = trained.results
    assert sorted(result.runs) == sorted(r.key for r in trained.runs) and result.steps == 100
    for terms in result.final.values():
        assert all(np.isfinite(v) for v in terms.values())


def test_evaluate_returns_the_action_latents_of_the_test_episodes(trained):
    run = trained.run("pvae", 0)
    _, latents = evaluate_run(run.weights_path(trained.models), trained.episodes)
    assert latents["language"].shape == (3, 16)
    assert latents["action"].shape == (3, 16) and latents["action"].dtype == np.float32


def test_prae_is_deterministic_and_has_no_kl(trained):
    (result,) = trained.results
    for run in trained.runs:
        sidecar = json.loads(sidecar_path(run.weights_path(trained.models)).read_text())
        prae = run.method == "prae"
        assert sidecar["model_kind"] == run.method and sidecar["variational"] is (not prae)
        curve = sidecar["training"]["curve"]
        assert [row["step"] for row in curve] == list(range(10, 101, 10))
        if prae:
            assert result.final[run.key]["kl"] == 0 and all(row["kl"] == 0 for row in curve)
        else:
            assert result.final[run.key]["kl"] > 0 and all(row["kl"] > 0 for row in curve)
        model, _ = load_member(run.weights_path(trained.models))
        assert model.variational.tolist() == [not prae]


def test_weights_are_safetensors_with_a_json_sidecar_and_round_trip(trained, tmp_path):
    run = trained.run("pvae", 1)
    path = run.weights_path(trained.models)
    assert path == trained.models / EXPERIMENT / "pvae" / "fold-1.safetensors"
    raw = path.read_bytes()
    (header_size,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + header_size])  # a safetensors header: plain JSON, nothing to unpickle
    assert "language_encoder.lstm.cells.0.weight" in header
    sidecar = json.loads(sidecar_path(path).read_text())
    assert sidecar["fold"] == 1 and sidecar["method"] == "pvae" and sidecar["features"] == "poses"
    assert sidecar["train_episodes"] == run.split.train.tolist() and sidecar["test_episodes"] == run.split.test.tolist()
    assert sidecar["vocabulary"] == trained.episodes.vocabulary and sidecar["model"]["hidden"] == 32
    assert sidecar["training"]["ensemble_members"] == 4 and sidecar["training"]["iterations"] == 100

    model, loaded = load_member(path)
    assert loaded == sidecar and not model.training and model.members == 1
    assert _tensors_equal(model.state_dict(), load_file(path))
    copy = tmp_path / "copy.safetensors"
    save_member(model, 0, copy, loaded)
    assert copy.read_bytes() == raw and json.loads(sidecar_path(copy).read_text()) == sidecar


def test_a_missing_model_says_to_train_first(trained, tmp_path):
    with pytest.raises(CheckpointError, match=r"trained model not found; run `pvae train` first"):
        load_member(tmp_path / "fold-0.safetensors")
    # a sidecar without its weights
    source = trained.run("prae", 0).weights_path(trained.models)
    shutil.copy(sidecar_path(source), tmp_path / "fold-0.json")
    with pytest.raises(CheckpointError, match=r"fold-0\.safetensors: trained model not found; run `pvae train`"):
        load_member(tmp_path / "fold-0.safetensors")


def test_a_hand_edited_sidecar_with_an_unknown_setting_is_named(trained, tmp_path):
    source = trained.run("prae", 0).weights_path(trained.models)
    shutil.copy(source, tmp_path / "fold-0.safetensors")
    sidecar = json.loads(sidecar_path(source).read_text())
    sidecar["model"]["encoder_state"] = "first_layer"
    sidecar_path(tmp_path / "fold-0.safetensors").write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match=r"fold-0\.json: the sidecar's model settings are not valid "
                                              r"\(model\.encoder_state: input should be 'last_output' or 'all_layers' "
                                              r"\(got 'first_layer'\)"):
        load_member(tmp_path / "fold-0.safetensors")


RESUME = {"train.iterations": 12, "train.checkpoint_every": 4, "train.log_every": 2, "train.warmup": 3,
          "train.lr_schedule": "cosine"}


def test_a_resumed_run_ends_with_the_same_weights_as_an_uninterrupted_one(learn_data, tmp_path):
    params = make_params(RESUME)
    episodes = load_experiment_data(params, EXPERIMENT, learn_data)
    runs = plan_runs(params, EXPERIMENT, episodes, methods=["pvae"])  # both folds: a 2-member ensemble
    whole = train_group(runs, episodes, params, tmp_path / "whole")

    steps = []
    partial = train_group(runs, episodes, params, tmp_path / "resumed", stop_after=8)
    assert partial.steps == 8 and not partial.weights
    assert not runs[0].weights_path(tmp_path / "resumed").exists()
    assert len(list((tmp_path / "resumed" / EXPERIMENT).glob(".checkpoint-*.safetensors"))) == 1
    resumed = train_group(runs, episodes, params, tmp_path / "resumed", progress=lambda s, n, t: steps.append(s))
    assert steps == [10, 12]  # it continued from step 8, it did not start again
    assert not list((tmp_path / "resumed" / EXPERIMENT).glob(".checkpoint-*"))  # removed once done

    for run, a, b in zip(runs, whole.weights, resumed.weights, strict=True):
        assert a.read_bytes() == b.read_bytes(), run.key
        assert sidecar_path(a).read_bytes() == sidecar_path(b).read_bytes(), run.key  # no wall time in it
        assert _tensors_equal(load_file(a), load_file(b))
        curve_a = json.loads(sidecar_path(a).read_text())["training"]["curve"]
        curve_b = json.loads(sidecar_path(b).read_text())["training"]["curve"]
        assert curve_a == curve_b and [row["step"] for row in curve_a] == list(range(2, 13, 2))
    assert whole.final == resumed.final


def _pvae_and_prae_of_fold_0(learn_data, overrides=None):
    params = make_params(overrides)
    episodes = load_experiment_data(params, EXPERIMENT, learn_data)
    runs = plan_runs(params, EXPERIMENT, episodes, folds=[0])  # pvae/fold-0, prae/fold-0
    return params, episodes, runs


def test_an_ensemble_member_starts_from_the_weights_it_has_alone(learn_data):
    params, episodes, runs = _pvae_and_prae_of_fold_0(learn_data)
    ensemble = EnsembleTrainer(runs, episodes, params, torch.device("cpu"))._initial_model().state_dict()
    torch.manual_seed(12345)  # whatever the global RNG's state, a run's seed alone decides its weights
    alone = EnsembleTrainer(runs[:1], episodes, params, torch.device("cpu"))._initial_model().state_dict()
    assert _tensors_equal({k: v[:1] for k, v in ensemble.items()}, alone)


@pytest.mark.parametrize("method", [
    "pvae",
    "prae",
])
def test_an_ensemble_member_trains_as_it_would_alone(learn_data, tmp_path, method):
    params, episodes, runs = _pvae_and_prae_of_fold_0(learn_data, {"train.iterations": 10})
    (run,) = [r for r in runs if r.method == method]
    member = runs.index(run)
    ensemble_start = {k: v[member:member + 1] for k, v in
                      EnsembleTrainer(runs, episodes, params, torch.device("cpu")).model.state_dict().items()}
    train_group(runs, episodes, params, tmp_path / "ensemble")
    torch.manual_seed(999)  # the run's own seed decides, not the global generator
    alone_start = EnsembleTrainer([run], episodes, params, torch.device("cpu")).model.state_dict()
    assert _tensors_equal(alone_start, ensemble_start)
    train_group([run], episodes, params, tmp_path / "alone")

    together = load_file(run.weights_path(tmp_path / "ensemble"))
    alone = load_file(run.weights_path(tmp_path / "alone"))
    assert together.keys() == alone.keys()
    assert not torch.equal(together["action_decoder.out.weight"], ensemble_start["action_decoder.out.weight"])
    for name in together:  # the same batches, noise and Adam updates; only float summation order may differ
        torch.testing.assert_close(together[name], alone[name], rtol=1e-3, atol=1e-4, msg=name)


def test_pvae_bert_trains_one_run_and_round_trips(learn_data, tmp_path):
    params = make_params({"train.iterations": 2, "bert.freeze_layers": 4, "bert.lr": 5e-5})
    episodes = load_experiment_data(params, "bert", learn_data)
    runs = plan_runs(params, "bert", episodes, folds=[0])
    groups = group_runs(plan_runs(params, "bert", episodes), True)
    assert [[r.key for r in g] for g in groups] == [["pvae-bert/fold-0"], ["pvae-bert/fold-1"]]  # one by one
    result = train_group(runs, episodes, params, tmp_path)
    assert all(np.isfinite(v) for v in result.final["pvae-bert/fold-0"].values())
    model, sidecar = load_member(runs[0].weights_path(tmp_path))
    assert sidecar["model_kind"] == "pvae-bert" and sidecar["bert"] == {"model": "", "pooling": "mean",
                                                                       "freeze_layers": 4, "lr": 5e-5,
                                                                       "fillers": False, "paraphrases": False}
    assert type(model.language_encoder).__name__ == "BertLanguageEncoder"
    saved = load_file(runs[0].weights_path(tmp_path))
    assert _tensors_equal(model.state_dict(), saved)
    trainer = EnsembleTrainer(runs, episodes, params, torch.device("cpu"))  # fresh: pretrained BERT weights
    name = "language_encoder.bert.encoder.layer.5.attention.self.query.weight"
    frozen = "language_encoder.bert.encoder.layer.0.attention.self.query.weight"
    assert not torch.equal(saved[name], trainer.model.state_dict()[name])  # fine-tuned
    assert torch.equal(saved[frozen], trainer.model.state_dict()[frozen])  # frozen
    metrics, _ = evaluate_run(runs[0].weights_path(tmp_path), episodes)  # text in, through the tokenizer
    assert metrics["train"]["language_to_language"]["true"] + metrics["train"]["language_to_language"]["false"] == 3
    trainer.step(0)  # the pretrained weights follow the schedule at bert.lr, the rest at the run's lr
    rates = [group["lr"] for group in trainer.optimizer.param_groups]
    factor = trainer.lr(0) / runs[0].lr
    assert rates == pytest.approx([runs[0].lr * factor, params.bert.lr * factor]) and rates[0] != rates[1]


def test_pvae_bert_with_fillers_reads_its_descriptions_among_filler_words(learn_data):
    params = make_params({"bert.fillers": True, "bert.freeze_layers": 6})
    episodes = load_experiment_data(params, "bert", learn_data)
    runs = plan_runs(params, "bert", episodes, folds=[0])
    said = []
    for _ in range(2):  # two trainers from the same seed draw the same fillers
        trainer = EnsembleTrainer(runs, episodes, params, torch.device("cpu"))
        batch = trainer.batch()
        tokenizer = trainer.model.language_encoder.tokenizer
        said.append([tokenizer.decode(ids, skip_special_tokens=True) for ids in batch["language"]["input_ids"][0]])
    assert said[0] == said[1]
    assert len(said[0]) == params.train.batch_size
    plain = 0
    for text, target in zip(said[0], batch["targets"][0].tolist(), strict=True):  # the target's words are inside
        description = "".join(episodes.vocabulary[i] for i in target[1:4])  # the tokenizer splits "move-up": unspaced
        assert description in text.replace(" ", ""), (description, text)
        plain += description == text.replace(" ", "")
    assert 0 < plain < len(said[0]) / 2  # a quarter plain, the rest with fillers


def test_methods_with_features_of_different_widths_train_in_one_experiment(learn_data, tmp_path):
    data = tmp_path / "data"
    (data / "features" / "small").mkdir(parents=True)
    (data / "lerobot").symlink_to(learn_data / "lerobot", target_is_directory=True)
    poses = learn_data / "features" / "small" / "poses.parquet"
    (data / "features" / "small" / "poses.parquet").symlink_to(poses)
    narrow = read_features(poses)
    narrow.features, narrow.kind = narrow.features[:, :7].copy(), "narrow"  # the left object's pose only
    write_features(data / "features" / "small" / "narrow.parquet", narrow)
    params = make_params({"methods.narrow": {"model": "pvae", "features": "narrow"}, "train.iterations": 1,
                          "experiments.mixed": {"dataset": "small", "methods": ["pvae", "narrow"], "folds": 2}})
    episodes = load_experiment_data(params, "mixed", data)
    assert episodes.vision["poses"].shape[-1] == 14 and episodes.vision["narrow"].shape[-1] == 7
    runs = plan_runs(params, "mixed", episodes, folds=[0])
    for group in group_runs(runs, True):
        train_group(group, episodes, params, tmp_path / "models")
    assert all(run.weights_path(tmp_path / "models").is_file() for run in runs)


def test_a_method_with_its_own_iterations_trains_apart_for_that_many_steps(learn_data, tmp_path):
    params = make_params({"train.iterations": 2, "methods.prae.iterations": 3})
    episodes = load_experiment_data(params, EXPERIMENT, learn_data)
    groups = group_runs(plan_runs(params, EXPERIMENT, episodes, folds=[0, 1]), True)
    assert sorted((g[0].method, g[0].iterations, len(g)) for g in groups) == [("prae", 3, 2), ("pvae", 2, 2)]
    results = {g[0].method: train_group(g, episodes, params, tmp_path / "models") for g in groups}
    assert (results["pvae"].steps, results["prae"].steps) == (2, 3)
    sidecar = json.loads((tmp_path / "models" / EXPERIMENT / "prae" / "fold-1.json").read_text())
    assert sidecar["training"]["iterations"] == 3


def _train_with_prae_setting_and_shared_setting(learn_data, tmp_path, setting, value, shared_methods):
    """Folds 0 and 1 trained with ``methods.prae.<setting>`` set (into own/), and ``shared_methods`` with
    ``model.<setting>`` set for every method (into all/): the params, the groups of the first and PRAE's runs
    of the second."""
    params = make_params({"train.iterations": 3, f"methods.prae.{setting}": value})
    assert getattr(params.model, setting) != value
    episodes = load_experiment_data(params, EXPERIMENT, learn_data)
    groups = group_runs(plan_runs(params, EXPERIMENT, episodes, folds=[0, 1]), True)
    for group in groups:
        train_group(group, episodes, params, tmp_path / "own")
    everyone = make_params({"train.iterations": 3, f"model.{setting}": value})
    (shared,) = group_runs(plan_runs(everyone, EXPERIMENT, episodes, shared_methods, folds=[0, 1]), True)
    train_group(shared, episodes, everyone, tmp_path / "all")
    return params, groups, [r for r in shared if r.method == "prae"]


def test_a_method_with_its_own_alpha_trains_apart_with_it(learn_data, tmp_path):
    """``methods.<m>.alpha`` overrides ``model.alpha`` for that method only; its runs train in a group of their
    own and end as they would with ``model.alpha`` set to it for every method."""
    params, groups, prae = _train_with_prae_setting_and_shared_setting(learn_data, tmp_path, "alpha", 4.0, ["prae"])
    assert sorted((g[0].method, len(g)) for g in groups) == [("prae", 2), ("pvae", 2)]
    for run in prae:
        own, alone = run.weights_path(tmp_path / "own"), run.weights_path(tmp_path / "all")
        assert own.read_bytes() == alone.read_bytes()
        assert json.loads(sidecar_path(own).read_text())["model"]["alpha"] == 4.0
    pvae = json.loads(sidecar_path(groups[[g[0].method for g in groups].index("pvae")][0].weights_path(
        tmp_path / "own")).read_text())
    assert pvae["model"]["alpha"] == params.model.alpha


def test_a_method_with_its_own_reading_order_trains_in_the_shared_ensemble(learn_data, tmp_path):
    """``methods.<m>.reverse_input`` is a member's own: PRAE backwards and PVAE forwards train as one batched
    model, and PRAE ends with the same bytes as in the same ensemble where every method reads backwards;
    each sidecar records its member's order."""
    params, groups, prae = _train_with_prae_setting_and_shared_setting(learn_data, tmp_path, "reverse_input", True,
                                                                       None)
    assert [sorted(r.key for r in g) for g in groups] == [["prae/fold-0", "prae/fold-1", "pvae/fold-0",
                                                          "pvae/fold-1"]]
    for run in prae:
        own, uniform = run.weights_path(tmp_path / "own"), run.weights_path(tmp_path / "all")
        assert own.read_bytes() == uniform.read_bytes()
        assert json.loads(sidecar_path(own).read_text())["model"]["reverse_input"] is True
    pvae = next(r for r in groups[0] if r.method == "pvae")
    assert json.loads(sidecar_path(pvae.weights_path(tmp_path / "own")).read_text())["model"]["reverse_input"] is False


def test_a_checkpoint_is_keyed_by_every_members_settings(learn_data):
    """A group's checkpoint name changes with any member's reading order, not only the first member's, so a
    run started again under other settings does not resume a checkpoint of the old ones."""
    from pipeline.learn.train import _group_id

    ids = []
    for order in (False, True):
        params = make_params({"methods.prae.reverse_input": order})
        episodes = load_experiment_data(params, EXPERIMENT, learn_data)
        (group,) = group_runs(plan_runs(params, EXPERIMENT, episodes, folds=[0]), True)
        assert [r.method for r in group] == ["pvae", "prae"]
        ids.append(_group_id(group, params))
    assert ids[0] != ids[1]


def test_pvae_learns_with_bfloat16_products_too(learn_data, tmp_path):
    # train.matmul_precision: bfloat16 rounds the inputs of every product; the fixture's 100 steps
    # still learn the 3 training episodes of both folds, and the sidecar says how it was trained (the params
    # ask for native numerics, as bfloat16 needs; this process runs the portable ones: the float32 emulation)
    params = make_params({"train.matmul_precision": "bfloat16", "numerics": "native"})
    episodes = load_experiment_data(params, EXPERIMENT, learn_data)
    (group,) = group_runs(plan_runs(params, EXPERIMENT, episodes, ["pvae"], folds=[0, 1]), True)
    train_group(group, episodes, params, tmp_path / "models")
    for run in group:
        metrics, _ = evaluate_run(run.weights_path(tmp_path / "models"), episodes)
        assert metrics["train"]["action_to_language"]["accuracy"] == 1.0, run.key
        sidecar = json.loads(sidecar_path(run.weights_path(tmp_path / "models")).read_text())
        assert sidecar["training"]["matmul_precision"] == "bfloat16"
    assert torch.get_float32_matmul_precision() == "highest"  # restored after each step


@pytest.mark.parametrize(("precision", "fused", "built", "kernel", "device", "warned"), [
    ("bfloat16", True, True, False, "cpu", True),  # rounded inputs on float32 products: no faster, so say so
    ("bfloat16", True, True, True, "cpu", False), ("float32", True, True, False, "cpu", False),
    ("bfloat16", False, True, False, "cpu", False), ("bfloat16", True, True, False, "cuda", False),
    ("bfloat16", True, False, False, "cpu", False),  # no extension: its build failure has its own warning
])
def test_bfloat16_without_its_kernel_is_named_as_emulated(monkeypatch, recwarn, precision, fused, built, kernel,
                                                         device, warned):
    monkeypatch.setattr(train_module, "fused_available", lambda: built)
    monkeypatch.setattr(train_module, "bfloat16_kernel", lambda: kernel)
    warn_emulated_bfloat16(precision, fused, torch.device(device))
    messages = [str(w.message) for w in recwarn]
    assert any("no bfloat16 kernel" in m for m in messages) == warned, messages


@pytest.mark.parametrize(("schedule", "length", "expected"), [
    # warm-up 10 of 100 steps, peak 1.0: linear up, then each schedule's shape
    ("constant", 0, {0: 0.1, 9: 1.0, 50: 1.0, 99: 1.0}),
    ("cosine", 0, {9: 1.0, 10: 1.0, 55: 0.5, 99: 0.000305}),
    ("cosine", 50, {10: 1.0, 55: 0.5, 99: 0.000305}),  # shorter than the iterations: the iterations
    ("cosine", 190, {10: 1.0, 55: 0.853553, 99: 0.508726}),  # cosine over 190 steps, stopped at 100
    ("wsd", 0, {9: 1.0, 50: 1.0, 80: 1.0, 90: 0.5, 99: 0.006156}),  # decay 0.2: cosine over steps 80-100
    ("wsd", 200, {99: 1.0}),  # its decay would start at step 160
])
def test_learning_rate_schedules(learn_data, schedule, length, expected):
    params = make_params({"train.lr": 1.0, "train.iterations": 100, "train.warmup": 10,
                          "train.lr_schedule": schedule, "train.decay": 0.2, "train.schedule_steps": length})
    episodes = load_experiment_data(params, EXPERIMENT, learn_data)
    trainer = EnsembleTrainer(plan_runs(params, EXPERIMENT, episodes, methods=["pvae"], folds=[0]), episodes,
                              params, torch.device("cpu"))
    assert {step: round(trainer.lr(step), 6) for step in expected} == pytest.approx(expected, abs=1e-6)


def test_a_random_language_target_keeps_the_meaning_and_leaves_the_input_alone(learn_data):
    batches = {}
    for target in ("same", "random"):
        params = make_params({"train.language_target": target})
        episodes = load_experiment_data(params, EXPERIMENT, learn_data)
        trainer = EnsembleTrainer(plan_runs(params, EXPERIMENT, episodes, methods=["pvae"]), episodes, params,
                                  torch.device("cpu"))
        batches[target] = [trainer.batch() for _ in range(20)]
    # the first batch reads the same (later ones differ: the targets take draws from the member's stream)
    assert torch.equal(batches["same"][0]["language"], batches["random"][0]["language"])
    assert all(torch.equal(b["targets"], b["language"]) for b in batches["same"])  # the paper: the read one back
    inputs = torch.cat([b["language"] for b in batches["random"]], 1)
    targets = torch.cat([b["targets"] for b in batches["random"]], 1)
    assert not torch.equal(inputs, targets)  # another alternative ...
    vocabulary = episodes.vocabulary
    synonyms = {frozenset({vocabulary.index(a), vocabulary.index(b)})
                for alternatives in episodes.texts for text in alternatives[:1]
                for a, b in zip(text.split(), alternatives[7].split(), strict=True)}
    for said, asked in zip(inputs.flatten(0, 1).tolist(), targets.flatten(0, 1).tolist(), strict=True):
        for a, b in zip(said, asked, strict=True):  # ... of the same meaning: each word or its synonym
            assert a == b or frozenset({a, b}) in synonyms


def test_pvae_bert_with_paraphrases_reads_its_descriptions_in_other_words_and_fillers_keep_their_draws(learn_data):
    from pipeline.learn import paraphrases

    def said(overrides: dict) -> tuple[list[str], torch.Tensor]:
        params = make_params({"bert.freeze_layers": 6, "train.batch_size": 40, **overrides})
        episodes = load_experiment_data(params, "bert", learn_data)
        trainer = EnsembleTrainer(plan_runs(params, "bert", episodes, folds=[0]), episodes, params, torch.device("cpu"))
        batch = trainer.batch()
        tokenizer = trainer.model.language_encoder.tokenizer
        return [tokenizer.decode(ids, skip_special_tokens=True) for ids in batch["language"]["input_ids"][0]], \
            batch["targets"]

    fillers, targets = said({"bert.fillers": True})
    both, both_targets = said({"bert.fillers": True, "bert.paraphrases": True})
    alone, _ = said({"bert.fillers": False, "bert.paraphrases": True})
    assert torch.equal(targets, both_targets)  # the decoder still reconstructs the study's words
    assert fillers == said({"bert.fillers": True, "bert.paraphrases": False})[0]  # the same draws as before
    phrases = paraphrases.words()
    rephrased = [t for t in alone if set(t.replace(",", " ").replace(":", " ").split()) & phrases]
    assert len(alone) / 2 < len(rephrased) < len(alone)  # 7 in 8 rows say at least one part in other words
    assert both != fillers and any(set(t.split()) & phrases for t in both)


def test_a_paraphrase_says_each_part_in_its_own_phrase():
    from pipeline.learn.paraphrases import paraphrase

    assert paraphrase("pull red slowly", 0, None, None) == "haul red inward slowly"
    assert paraphrase("move-down scarlet quickly", 0, 3, 0) == "proceed to haul scarlet inward at a gallop"
    assert paraphrase("push red fast", None, None, 5) == "push red fast as asked"


def test_models_recorded_before_paraphrases_existed_count_as_trained_without_them():
    from pipeline.learn.runs import settings_differences, training_settings

    expected = training_settings(make_params({"bert.fillers": True}), "pvae-bert")
    before = {**expected, "bert": {k: v for k, v in expected["bert"].items() if k != "paraphrases"}}
    assert settings_differences(before, expected) == []
    with_them = training_settings(make_params({"bert.fillers": True, "bert.paraphrases": True}), "pvae-bert")
    assert settings_differences(before, with_them) == ["bert.paraphrases False -> True"]

"""Readings of commands by a trained model, and the refusal rule chosen on validation commands."""

import math

import pytest

from pipeline.learn import understanding as u
from pipeline.learn.checkpoint import load_member
from pipeline.learn.freeform import NEGATIVE_REASONS, POSITIVE_KINDS


@pytest.fixture(scope="module")
def model(trained):
    run = trained.run("pvae", 0)
    model, sidecar = load_member(run.weights_path(trained.models))
    texts = sorted({t for i in run.split.train for t in trained.episodes.texts[i]})
    return model, sidecar["vocabulary"], u.latents(model, sidecar["vocabulary"], texts), texts


def test_a_training_description_lies_on_its_own_latent_and_reads_back_close(model):
    net, vocabulary, reference, texts = model
    reading = u.read(net, vocabulary, [texts[0]], reference)[0]
    assert reading.unreadable is None and reading.distance == pytest.approx(0.0, abs=1e-5)
    assert 0.0 <= reading.doubt <= 1.0 and math.isfinite(reading.drift)


def test_the_word_encoder_names_what_it_cannot_read(model):
    net, vocabulary, reference, _ = model
    unknown, short = u.read(net, vocabulary, ["push the banana fast", "push red"], reference)
    assert unknown.unreadable == "the word 'the'" and unknown.measure("distance") == math.inf
    assert short.unreadable == "a command of 2 words (not verb, object, speed)"
    assert u.Rule("distance", 1.0).refuses(unknown) == "the word 'the' is not what the model can read"


def test_the_rule_is_the_measure_and_threshold_that_best_split_validation_commands():
    def reading(distance, drift, doubt):
        return u.Reading("x", "push red fast", None, distance, drift, doubt)

    positives = [reading(0.1, 5.0, 0.5), reading(0.2, 0.1, 0.5), reading(0.3, 9.0, 0.5)]
    negatives = [reading(0.9, 0.2, 0.5), reading(1.5, 4.0, 0.5)]
    rule, balanced = u.choose_rule(positives, negatives)
    assert rule == u.Rule("distance", 0.3) and balanced == 1.0
    assert rule.refuses(negatives[0]).startswith("not understood: distance 0.900 above the threshold 0.300")
    assert rule.refuses(positives[2]) is None
    with pytest.raises(ValueError, match="no readable validation command"):
        u.choose_rule([u.Reading("x", "", "the word 'x'", math.inf, math.inf, 1.0)], [])


def test_understand_writes_each_runs_rule_and_benchmark(trained):
    import json

    from tests.learn.common import EXPERIMENT
    from tests.learn.test_cli import pvae

    result = pvae(trained.root, "understand", EXPERIMENT, "--method", "pvae", "--fold", "0", timeout=300)
    assert result.returncode == 0, result.stderr
    record = json.loads((trained.root / "reports" / "understanding" / f"{EXPERIMENT}.json").read_text())
    fold = record["methods"]["pvae"]["folds"]["fold-0"]
    assert fold["rule"]["measure"] in u.MEASURES and 0.5 <= fold["rule"]["validation_balanced_accuracy"] <= 1
    assert set(fold["positives"]) == set(freeform_kinds()) and all(v["commands"] == 36 for v in fold["positives"].values())
    assert set(fold["negatives"]) == set(NEGATIVE_REASONS) and all(0 <= v["refused"] <= 1 for v in fold["negatives"].values())
    assert fold["negatives"]["unknown_object"]["refused"] == 1.0  # "the banana": no words of its vocabulary
    assert fold["curve"] and "refuses" in result.stdout + result.stderr


def freeform_kinds():
    return POSITIVE_KINDS


def test_execute_counts_a_refused_command_as_a_refusal_and_moves_nothing(trained, tmp_path):
    import json

    from pipeline.learn.execute import Refusal, execute_all, execution_plan, summarise_execution
    from tests.learn.common import EXPERIMENT

    record = tmp_path / "understanding.json"  # pvae fold 0 refuses everything; the other runs choose their rule now
    record.write_text(json.dumps({"methods": {"pvae": {"folds": {"fold-0": {"rule": {"measure": "distance",
                                                                                       "threshold": -1.0}}}}}}))
    plan = execution_plan(trained.params, EXPERIMENT, trained.episodes, trained.models, understanding=record)
    refused = [label for task, label in zip(plan.tasks, plan.labels, strict=True) if isinstance(task, Refusal)]
    assert refused and {label[:2] for label in refused} == {("pvae", 0)}
    assert all(isinstance(t, Refusal) for t, label in zip(plan.tasks, plan.labels, strict=True)
               if label[:2] == ("pvae", 0))
    outcomes = execute_all(plan.tasks, trained.params.simulate, workers=1)
    result = summarise_execution(EXPERIMENT, plan, outcomes)
    fold = result["methods"]["pvae"]["folds"]["fold-0"]["standard"]
    assert fold["success"] == 0.0 and fold["refused"] == fold["false"] == 3 and fold["true"] == 0
    assert result["methods"]["pvae"]["summary"]["standard"]["refused"] == 3
    assert result["recorded"]["success"] == 1.0 and result["recorded"]["refused"] == 0
    assert all(o.refused.startswith("not understood: distance") for o, t in zip(outcomes, plan.tasks, strict=True)
               if isinstance(t, Refusal))


def test_translate_judges_and_translates_with_the_model_it_loaded_once(trained, monkeypatch):
    from pipeline.learn import checkpoint, stages, translate, understand
    from pipeline.workspace import Workspace
    from tests.learn.common import EXPERIMENT

    root = trained.root
    ws = Workspace(data=root / "data", models=root / "models", reports=root / "reports", params_file=root / "params.yaml")
    weights = trained.run("pvae", 0).weights_path(trained.models)
    text, scene = "pull blue slowly", "red+blue"
    before = stages.judge_command(ws, trained.params, trained.episodes, EXPERIMENT, "pvae", 0, text, scene)
    generated = translate.translate_text(weights, text, trained.episodes, scene)
    member = load_member(weights)

    def no_second_load(path):
        raise AssertionError(f"{path} loaded again")

    for module in (checkpoint, translate, understand):
        monkeypatch.setattr(module, "load_member", no_second_load)
    after = stages.judge_command(ws, trained.params, trained.episodes, EXPERIMENT, "pvae", 0, text, scene, member)
    again = translate.translate_text(weights, text, trained.episodes, scene, member)
    assert after.to_dict() == before.to_dict()
    assert again.understood == generated.understood and (again.joints == generated.joints).all()


def test_the_word_encoder_reads_as_many_words_as_its_descriptions_held():
    from types import SimpleNamespace

    vocabulary = ["<BOS/EOS>", "push", "red", "cup", "fast"]
    named_by_both = SimpleNamespace(config=SimpleNamespace(words=6), language_encoder=object())
    assert u._unreadable(named_by_both, "push red cup fast", vocabulary) is None
    assert u._unreadable(named_by_both, "push red fast", vocabulary) == \
        "a command of 3 words (the model reads 4: verb, colour, shape, speed)"
    by_colour = SimpleNamespace(config=SimpleNamespace(words=5), language_encoder=object())
    assert u._unreadable(by_colour, "push red cup fast", vocabulary) == "a command of 4 words (not verb, object, speed)"

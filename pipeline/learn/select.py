"""Choices made on validation data (``pvae select``), never on a test split.

For every candidate setting (``select.candidates``: named params overrides), every method of an
experiment trains on each fold's training patterns *minus* its validation patterns
(:func:`pipeline.learn.splits.validation_split`) for the largest of ``select.steps``, with the
models of the smaller step counts written on the way (the schedule does not depend on where a run
stops); each model is read on its validation patterns. Every method gets the same step counts and
the same rule, so a baseline has the budget of the method it is compared with:

    score = mean over folds and seeds (``select.seeds``: each run trained once per ``train.seed``)
            of (action→language + language→language accuracy) / 2 on validation,
            language→language averaged over all 8 alternatives of each validation description (its
            synonyms, as the training data say them; never the test's Table 5 kinds of description,
            tested: those replaced by noise give the same scores);
    the highest score wins, ties going to fewer steps, then to the earlier candidate.

Several seeds keep a setting whose training is unstable (one seed learns, another does not) from
winning on its luckiest run.

The runs' splits hold no test episode (tested), so whatever is chosen here was chosen without the
test patterns; ``pvae evaluate`` reads those once, for the report.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import ConfigError, Params, fingerprint
from pipeline.learn.data import EpisodeSet
from pipeline.learn.evaluate import read_descriptions, read_sentences, sentence_correct
from pipeline.learn.runs import Run, plan_runs
from pipeline.workspace import Workspace

SCORE = ("action_to_language", "language_to_language_alternatives")  # the accuracies averaged into the score


@dataclass(frozen=True)
class Candidate:
    """A named setting: the params with ``overrides`` applied."""

    name: str
    overrides: dict[str, Any]


def candidates(ws: Workspace, params: Params, names: list[str] | None = None) -> list[tuple[Candidate, Params]]:
    """The candidates of ``select.candidates`` (or only ``names``), each with its params (the workspace's, the
    candidate's overrides applied)."""
    chosen = names or list(params.select.candidates)
    unknown = [n for n in chosen if n not in params.select.candidates]
    if unknown:
        raise ConfigError(f"--candidate {unknown[0]!r}: not in select.candidates "
                          f"({', '.join(params.select.candidates)})")
    out = []
    for name in chosen:
        overrides = params.select.candidates[name]
        out.append((Candidate(name, overrides), ws.params(overrides)))
    return out


def training_key(params: Params, experiment: str, method: str) -> str:
    """What decides how ``method`` trains in ``experiment`` here: equal keys, equal runs. The step count
    is left out: every validation run goes to the largest of ``select.steps``."""
    method_config = params.methods[method]
    # the method's own model settings count as the model's, so a setting gives one key wherever it is set
    own = method_config.model_copy(update=dict.fromkeys(("iterations", *method_config.MODEL_FIELDS)))
    settings = [method_config.model_settings(params.model),
                params.train.model_copy(update={"iterations": 1, "log_every": 1, "checkpoint_every": 1}),
                own, params.experiment(experiment)]
    if params.methods[method].model == "pvae-bert":
        settings.append(params.bert)
    key = fingerprint(*settings)
    # the numerics change the bytes of what trains: a model of the other numerics is not this one (a key
    # of native numerics stays as it was before the setting existed)
    return key if params.numerics == "native" else f"{key}-{params.numerics}"


def method_settings(params: Params, method: str) -> dict[str, Any]:
    """The settings a candidate can change, as ``method`` trains with them (for the record of a selection)."""
    config = params.methods[method]
    model = config.model_settings(params.model)
    out = {"alpha": model.alpha, "lr": config.lr or params.train.lr, "reverse_input": model.reverse_input,
           "encoder_state": model.encoder_state}
    if config.model == "pvae-bert":
        out |= {"bert.freeze_layers": params.bert.freeze_layers, "bert.fillers": params.bert.fillers,
                "bert.paraphrases": params.bert.paraphrases}
    return out


def same_as_earlier(tried: list[tuple[Candidate, Params]], index: int, experiment: str) -> dict[str, str]:
    """``{method: earlier candidate}`` for each method that candidate ``index`` trains exactly as an earlier
    one does (a BERT setting leaves the other methods alone): those are scored once, not trained again."""
    _, params = tried[index]
    found = {}
    for method in params.experiment(experiment).methods:
        key = training_key(params, experiment, method)
        for earlier, earlier_params in tried[:index]:
            if training_key(earlier_params, experiment, method) == key:
                found[method] = earlier.name
                break
    return found


def validation_runs(params: Params, experiment: str, episodes: EpisodeSet, folds: list[int] | None = None) -> list[Run]:
    """Every method x fold on its validation split, all for the largest step count."""
    longest = params.select.steps[-1]
    if params.select.schedule == "snapshots" and params.train.schedule_steps < longest:  # 0: each run's own length
        raise ConfigError(f"select.steps: train.schedule_steps ({params.train.schedule_steps}) must cover the largest "
                          f"step count ({longest}), so that a run's schedule does not depend on where it stops")
    runs = plan_runs(params, experiment, episodes, folds=folds, validation=params.select.validation_parts)
    return [replace(run, iterations=longest) for run in runs]


def data_digest(episodes: EpisodeSet) -> str:
    """A short hash of all a selection run reads of the episodes (joints, visual features, lengths,
    descriptions): equal digests, equal data. A selection records it, so that models trained on other
    data are not reused and the report can tell whether a choice was made on the data it reports."""
    digest = hashlib.sha256()
    arrays = [episodes.joints, episodes.lengths, episodes.tokens, episodes.episode_index, episodes.pattern_index,
              *(episodes.vision[kind] for kind in sorted(episodes.vision))]
    for array in arrays:
        digest.update(np.ascontiguousarray(array).tobytes())
    digest.update(json.dumps([sorted(episodes.vision), episodes.texts]).encode())
    return digest.hexdigest()[:16]


def snapshot_models(root: Path, candidate: str, steps: list[int], seed: int) -> dict[int, Path]:
    """Where the models of one candidate, trained with ``train.seed`` ``seed``, go after each step count."""
    return {s: root / candidate / f"seed-{seed}" / f"steps-{s}" for s in steps}


def with_seed(params: Params, seed: int) -> Params:
    """``params`` with ``train.seed`` set: the seed of every run's initialisation and batch draws."""
    return params.model_copy(update={"train": params.train.model_copy(update={"seed": seed})})


TRAINED = "trained.json"  # per candidate folder: {method: training_key} of the models stored there


def train_candidate(runs: list[Run], episodes: EpisodeSet, params: Params, models: dict[int, Path],
                    progress: Callable | None = None) -> None:
    """Train the validation runs, writing the models of every step count: snapshots of one run
    (``select.schedule: snapshots``), or a run of its own for each (``annealed``). Models already stored for
    the same training key and the same data are kept; those of other settings (an edited candidate) or of
    other data (features rebuilt on another CPU kind) are trained again."""
    if params.select.schedule == "snapshots":
        _train_stored(runs, episodes, params, models, progress, "")
        return
    budget = params.model_copy(update={"train": params.train.model_copy(update={"schedule_steps": 0})})
    for steps, root in models.items():  # each budget annealed: 0 lays its schedule over its own steps
        _train_stored([replace(run, iterations=steps) for run in runs], episodes, budget, {steps: root}, progress,
                      f"-annealed-{steps}")


def _train_stored(runs: list[Run], episodes: EpisodeSet, params: Params, models: dict[int, Path],
                  progress: Callable | None, tag: str) -> None:
    """:func:`train_candidate` of one run per group, to the largest of ``models`` with the others its snapshots;
    ``tag`` tells the stored keys of annealed budgets apart (they share a seed's folder)."""
    from pipeline.files import atomic_text
    from pipeline.learn.train import group_runs, train_group

    last = max(models)
    stamp_path = models[last].parent / TRAINED
    stamp = json.loads(stamp_path.read_text()) if stamp_path.exists() else {}
    data = data_digest(episodes)
    for group in group_runs(runs, params.train.ensemble):
        keys = {run.method + tag: f"{training_key(params, run.experiment, run.method)}-{data}{tag}" for run in group}
        done = all(stamp.get(m) == k for m, k in keys.items()) and \
            all(run.weights_path(models[s]).exists() for s in models for run in group)
        if not done:
            if not copy_stored(group, keys, models):
                train_group(group, episodes, params, models[last], progress=progress and progress(group),
                            snapshots={s: path for s, path in models.items() if s != last})
            stamp.update(keys)
            atomic_text(stamp_path, json.dumps(stamp, indent=1, sort_keys=True) + "\n")


def copy_stored(group: list[Run], keys: dict[str, str], models: dict[int, Path]) -> bool:
    """Copy ``group``'s models from another candidate's folder of the same seed that stores them under the
    same training keys (a candidate renamed, or redefined to what another one was): equal keys, equal
    runs, so they are not trained again. False when no folder holds all of them."""
    from pipeline.files import atomic_bytes
    from pipeline.learn.checkpoint import sidecar_path

    here = next(iter(models.values())).parent  # <root>/<candidate>/seed-<s>
    for stamp in sorted(here.parent.parent.glob(f"*/{here.name}/{TRAINED}")):
        theirs, there = json.loads(stamp.read_text()), stamp.parent
        if there == here or any(theirs.get(m) != k for m, k in keys.items()):
            continue
        pairs = [(run.weights_path(there / path.name), run.weights_path(path)) for path in models.values() for run in group]
        pairs += [(sidecar_path(a), sidecar_path(b)) for a, b in pairs]
        if all(source.exists() for source, _ in pairs):
            for source, target in pairs:
                atomic_bytes(target, source.read_bytes())
            return True
    return False


def validation_scores(runs: list[Run], episodes: EpisodeSet, models: dict[int, Path], seed: int) -> dict[str, dict]:
    """``{method: {steps: {"score", "folds": [...]}}}`` read on the validation episodes; each fold's entry
    names the ``seed`` its run trained with."""
    from pipeline.learn.checkpoint import load_member

    scores: dict[str, dict] = {}
    for steps, root in models.items():
        for run in runs:
            model, _ = load_member(run.weights_path(root))
            validation = episodes.subset(run.split.test)
            features = run.features
            from_action, from_language = read_sentences(model, validation, run.normaliser, features)
            alternatives = [read_descriptions(model, validation, [texts[a] for texts in validation.texts])
                            for a in range(validation.tokens.shape[1])]
            entry = scores.setdefault(run.method, {}).setdefault(str(steps), {"folds": []})
            entry["folds"].append({
                "fold": run.fold, "seed": seed,
                "action_to_language": float(sentence_correct(from_action, validation).mean()),
                "language_to_language": float(sentence_correct(from_language, validation).mean()),
                "language_to_language_alternatives": float(np.mean([sentence_correct(s, validation).mean()
                                                                    for s in alternatives]))})
    return _scored(scores)


def pooled(tables: list[dict[str, dict]]) -> dict[str, dict]:
    """Several seeds' :func:`validation_scores` as one: every fold entry kept, the score their mean."""
    out: dict[str, dict] = {}
    for table in tables:
        for method, per_steps in table.items():
            for steps, entry in per_steps.items():
                out.setdefault(method, {}).setdefault(steps, {"folds": []})["folds"] += entry["folds"]
    return _scored(out)


def _scored(scores: dict[str, dict]) -> dict[str, dict]:
    for per_steps in scores.values():
        for entry in per_steps.values():
            entry["score"] = float(np.mean([np.mean([f[d] for d in SCORE]) for f in entry["folds"]]))
    return scores


def choose(table: dict[str, dict[str, dict]], order: list[str]) -> dict[str, dict]:
    """Per method, the candidate and step count of the highest validation score (ties: fewer steps,
    then the earlier candidate). ``table`` is ``{candidate: {method: {steps: {"score": ...}}}}``."""
    best: dict[str, dict] = {}
    for candidate in order:
        for method, per_steps in table[candidate].items():
            for steps, entry in sorted(per_steps.items(), key=lambda kv: int(kv[0])):
                held = best.get(method)
                if held is None or _by_rule({"score": entry["score"], "steps": int(steps)}) > _by_rule(held):
                    best[method] = {"candidate": candidate, "steps": int(steps), "score": entry["score"]}
    return best


def choose_over_experiments(records: dict[str, dict]) -> dict[str, dict]:
    """One choice per method from the records of one question asked on several experiments (``{experiment:
    record}``, e.g. every ``<exp>-reading-order.json``). A candidate is known by the settings a method trained
    with, not by its name (``ours`` is whatever params.yaml was then); each setting and step count recorded on
    every experiment the method was selected on scores the mean of its validation scores there, and the rule
    of :func:`choose` picks (highest; ties: fewer steps, then the setting first recorded).

    Returns ``{method: {"experiments": [...], "options": [{"settings", "steps", "score", "per_experiment"}],
    "chosen": <index into options>}}`` for each method selected on two experiments or more; the options are
    each setting at its best step count."""
    found: dict[str, dict[tuple, dict]] = {}  # method -> (settings, steps) -> {experiment: score}
    experiments: dict[str, list[str]] = {}
    for experiment, record in records.items():
        for candidate in record["candidates"].values():
            for method, per_steps in candidate["methods"].items():
                settings = tuple(sorted(candidate["settings"][method].items()))
                if experiment not in experiments.setdefault(method, []):
                    experiments[method].append(experiment)
                for steps, entry in per_steps.items():
                    found.setdefault(method, {}).setdefault((settings, int(steps)), {})[experiment] = entry["score"]
    out = {}
    for method, where in experiments.items():
        if len(where) < 2:
            continue
        best: dict[tuple, dict] = {}  # settings -> its best step count, by the rule
        for (settings, steps), scores in found[method].items():
            if set(scores) != set(where):
                continue
            option = {"settings": dict(settings), "steps": steps, "per_experiment": scores,
                      "score": float(np.mean([scores[e] for e in where]))}
            held = best.get(settings)
            if held is None or _by_rule(option) > _by_rule(held):
                best[settings] = option
        options = list(best.values())
        if options:
            chosen = max(range(len(options)), key=lambda i: (*_by_rule(options[i]), -i))
            out[method] = {"experiments": where, "options": options, "chosen": chosen}
    return out


def _by_rule(option: dict) -> tuple[float, int]:
    """The selection rule as a sort key: the higher score, then the fewer steps."""
    return option["score"], -option["steps"]

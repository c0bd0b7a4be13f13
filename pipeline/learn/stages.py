"""The learning stages as plain functions: ``train``, ``evaluate``, ``execute`` and ``select`` of an experiment.

Each takes an explicit :class:`~pipeline.workspace.Workspace` (where to read and write, the params with
a study's profile applied) and returns a typed result; the command line (``pipeline/learn/cli.py``),
``dvc.yaml``, Ray tasks and tests are callers of the same functions. Progress is reported through
callbacks, so a caller decides how (or whether) to show it. Each stage holds its output's lock for
its whole run (``pipeline.files.output_lock``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline import numerics
from pipeline.config import ConfigError, Params
from pipeline.files import atomic_path, atomic_text, output_lock
from pipeline.outputs import check_models
from pipeline.tracking import Tracker, silent
from pipeline.workspace import Workspace

if TYPE_CHECKING:
    from pipeline.learn.data import EpisodeSet
    from pipeline.learn.runs import Run

# Training progress: (label, steps) -> the callback each step calls with (step, steps, loss terms).
StepCallback = Callable[[int, int, dict], None]
GroupTracker = Callable[[str, int], StepCallback]


def quiet_groups(label: str, steps: int) -> StepCallback:
    """A :data:`GroupTracker` that shows nothing."""
    return lambda step, total, terms: None


def load(ws: Workspace, experiment: str, methods: list[str] | None = None) -> tuple[Params, EpisodeSet]:
    """The params and the experiment's episodes; methods named by the caller are checked first."""
    params = ws.params()
    numerics.apply(params.numerics)  # before torch loads (the imports below load it)

    from pipeline import kernels
    from pipeline.learn.runs import load_experiment_data
    from pipeline.threads import set_threads

    known = params.experiment(experiment).methods
    for method in methods or []:
        if method not in known:
            raise ConfigError(f"--method {method!r}: not a method of experiment {experiment} "
                              f"(its methods: {', '.join(known)})")
    set_threads(params.train.threads)
    if not kernels.install_products() and params.numerics == "portable":  # the products in a fixed order
        raise numerics.NumericsError(f"numerics: portable needs the pipeline's kernels, which cannot be built here "
                                     f"({kernels.unavailable_reason()}): install a C++ compiler with OpenMP, or "
                                     "set numerics: native")
    return params, load_experiment_data(params, experiment, ws.data, ws.features_data or ws.data)


def group_label(prefix: str, group: list[Run]) -> str:
    """A training group's label: its first method and how many runs train with it."""
    return f"{prefix} {group[0].method}" + (f" +{len(group) - 1} runs" if len(group) > 1 else "")


@dataclass(frozen=True)
class GroupTrained:
    """One group of runs trained together: how many, and how long it took."""

    runs: int
    seconds: float
    seconds_per_step: float


@dataclass(frozen=True)
class Trained:
    """What ``train`` did: each run's final loss terms (by its key) and each group's time."""

    final: list[tuple[str, dict]]
    groups: list[GroupTrained]


def train(ws: Workspace, experiment: str, methods: list[str] | None = None, folds: list[int] | None = None,
          iterations: int | None = None, on_group: GroupTracker = quiet_groups, engine: str | None = None,
          address: str | None = None, workers: int | None = None) -> Trained:
    """Train an experiment's runs (``models/<experiment>/<method>/fold-<k>``), resuming after a kill, and
    write its loss curves (``reports/train/<experiment>.csv``).

    ``engine`` (default ``train.engine``): ``local`` trains the groups one after another in this process;
    ``ray`` makes each group one task on a Ray cluster (``address``, default ``train.address``; None: a
    new local instance of ``workers`` CPUs), holding ``train.threads`` CPUs. Both write the same bytes."""
    params, episodes = load(ws, experiment, methods)  # first: it sets up the numerics before torch loads

    from pipeline.learn.runs import plan_runs
    from pipeline.learn.train import group_runs, train_group

    runs = plan_runs(params, experiment, episodes, methods, folds)
    if iterations:
        runs = [replace(run, iterations=iterations) for run in runs]
    engine = engine or params.train.engine
    final, groups = [], []
    with output_lock(ws.experiment_models(experiment)):
        check_models(run.weights_path(ws.models) for run in runs)
        plan = group_runs(runs, params.train.ensemble)
        if engine == "local":
            for group in plan:
                result = train_group(group, episodes, params, ws.models,
                                     progress=on_group(group_label(f"{experiment}:", group), group[0].iterations))
                final.extend(result.final.items())
                groups.append(GroupTrained(len(group), result.seconds, result.seconds_per_step))
        else:
            for trained_final, trained in _train_remotely(ws, experiment, plan, iterations, params, engine,
                                                          address or params.train.address, workers, on_group):
                final.extend(trained_final.items())
                groups.append(trained)
        write_curves(ws, experiment)
    return Trained(final, groups)


def _train_remotely(ws: Workspace, experiment: str, plan: list[list[Run]], iterations: int | None, params: Params,
                    engine: str, address: str | None, workers: int | None, on_group: GroupTracker):
    """Each group of ``plan`` as one engine task (:func:`train_group_task`), yielded as the tasks finish."""
    from pipeline.engines import run_tasks
    from pipeline.threads import available_cores

    labels = {tuple(r.key for r in group): group_label(f"{experiment}:", group) for group in plan}
    tasks = [(ws, experiment, keys, iterations) for keys in labels]
    from pipeline.engines import task_cpus

    cpus = task_cpus(params.train.threads, "train.threads")
    for keys, trained_final, trained in run_tasks(
            train_group_task, tasks, engine=engine, address=address, cpus=cpus,
            workers=workers or available_cores(), describe=lambda task: labels[task[2]]):
        steps = iterations or plan[list(labels).index(keys)][0].iterations
        terms = {term: float(np.mean([run[term] for run in trained_final.values()]))
                 for term in next(iter(trained_final.values()), {})}  # the group's mean, as the local rows show
        on_group(labels[keys], steps)(steps, steps, terms)
        yield trained_final, trained


def train_group_task(ws: Workspace, experiment: str, keys: tuple[str, ...],
                     iterations: int | None) -> tuple[tuple[str, ...], dict, GroupTrained]:
    """One training group as an engine task, in a worker process: the params loaded (their numerics set up
    before torch loads), the group's runs planned from them as :func:`train` plans them, and trained as
    :func:`train` trains a group here (resuming from the group's checkpoint where a retry finds one)."""
    params, episodes = load(ws, experiment)

    from pipeline.learn.runs import plan_runs
    from pipeline.learn.train import train_group

    runs = [run for run in plan_runs(params, experiment, episodes) if run.key in keys]
    runs.sort(key=lambda run: keys.index(run.key))
    if iterations:
        runs = [replace(run, iterations=iterations) for run in runs]
    result = train_group(runs, episodes, params, ws.models)
    return keys, dict(result.final), GroupTrained(len(runs), result.seconds, result.seconds_per_step)


def write_curves(ws: Workspace, experiment: str) -> None:
    """``reports/train/<experiment>.csv``: the loss curve of every run (a DVC plot)."""
    rows = []
    for sidecar in sorted(ws.experiment_models(experiment).glob("*/fold-*.json")):
        rows.extend(json.loads(sidecar.read_text())["training"]["curve"])
    if not rows:
        return
    keys = ["step", "method", "fold", *(k for k in rows[0] if k not in {"step", "method", "fold"})]
    text = ",".join(keys) + "\n" + "".join(",".join(str(r[k]) for k in keys) + "\n" for r in rows)
    atomic_text(ws.train_curves(experiment), text)


@dataclass(frozen=True)
class Evaluated:
    """What ``evaluate`` wrote: every direction of every run (``metrics``) and where."""

    metrics: dict[str, Any]
    path: Path


def evaluate(ws: Workspace, experiment: str, track: Tracker = silent) -> Evaluated:
    """Every direction on train and test for every run -> ``reports/metrics/<experiment>.json``, the headline
    numbers -> ``reports/results/<experiment>.json``, test latents -> ``reports/latents/<experiment>/``."""
    params, episodes = load(ws, experiment)  # first: it sets up the numerics before torch loads

    from pipeline.learn.evaluate import evaluate_run, headline, summarise
    from pipeline.learn.runs import plan_runs

    runs = plan_runs(params, experiment, episodes)
    result: dict = {"experiment": experiment, "dataset": params.experiment(experiment).dataset,
                    "split": params.experiment(experiment).split, "methods": {}}
    latents = ws.latents(experiment)
    with output_lock(latents):
        latents.mkdir(parents=True, exist_ok=True)
        advance = track(f"evaluate {experiment}", len(runs))
        for run in runs:
            metrics, run_latents = evaluate_run(run.weights_path(ws.models), episodes)
            entry = result["methods"].setdefault(run.method, {"folds": {}})
            entry["folds"][f"fold-{run.fold}"] = metrics
            _record_settings(entry, run, ws.models)
            with atomic_path(latents / f"{run.method}-fold-{run.fold}.npz") as tmp, open(tmp, "wb") as f:
                np.savez(f, **run_latents)
            advance(1)
        for entry in result["methods"].values():
            entry["summary"] = summarise(entry["folds"])
        path = ws.metrics(experiment)
        atomic_text(path, json.dumps(result, indent=1, sort_keys=True))
        atomic_text(ws.results(experiment), json.dumps(headline(result), indent=1, sort_keys=True) + "\n")
    return Evaluated(result, path)


def _record_settings(entry: dict, run: Run, models: Path) -> None:
    """Store what ``run``'s model was trained with in its method's ``trained_with``; every fold of a method
    must agree (a method retrained in part holds models of two settings)."""
    from pipeline.learn.checkpoint import sidecar_path
    from pipeline.learn.runs import recorded_settings, settings_differences

    weights = run.weights_path(models)
    settings = recorded_settings(json.loads(sidecar_path(weights).read_text()))
    held = entry.setdefault("trained_with", settings)
    differences = settings_differences(settings, held)
    if differences:
        raise ConfigError(f"{weights.parent}: fold {run.fold} was trained with other settings than the "
                          f"folds before it ({'; '.join(differences)}); run `pvae train {run.experiment}` again")


@dataclass(frozen=True)
class Executed:
    """What ``execute`` wrote: the success of every method, fold and kind (``result``), how many recorded
    test episodes there were, and where."""

    result: dict[str, Any]
    recorded: int
    path: Path


def execute(ws: Workspace, experiment: str, workers: int | None = None, engine: str | None = None,
            address: str | None = None, track: Tracker = silent) -> Executed:
    """Every test item's generated motion run in its recorded scene -> ``reports/execution/<experiment>.json``
    (and the headline ``reports/results/<experiment>-execution.json``)."""
    params, episodes = load(ws, experiment)  # first: it sets up the numerics before torch loads

    from pipeline.learn.execute import execute_all, execution_headline, execution_plan, summarise_execution

    path = ws.execution(experiment)
    with output_lock(path.with_suffix("")):
        plan = execution_plan(params, experiment, episodes, ws.models, ws.cae_weights, ws.understanding(experiment))
        advance = track(f"execute {experiment}", len(plan.tasks))
        outcomes = execute_all(plan.tasks, params.simulate, worker_count(workers, params.execute.workers),
                               on_done=lambda: advance(1), engine=engine or params.execute.engine,
                               address=address or params.execute.address)
        result = summarise_execution(experiment, plan, outcomes)
        atomic_text(path, json.dumps(result, indent=1, sort_keys=True))
        atomic_text(ws.execution_results(experiment),
                    json.dumps(execution_headline(result), indent=1, sort_keys=True) + "\n")
    return Executed(result, len(plan.recorded), path)


def worker_count(option: int | None, default: int) -> int:
    """The option, else the params' default; 0 means one per core this process may use."""
    from pipeline.threads import available_cores

    chosen = default if option is None else option
    return chosen or available_cores()


def score_candidate(ws: Workspace, experiment: str, candidate: str, seed: int, folds: list[int] | None,
                    skip: tuple[str, ...], loaded: tuple[Params, EpisodeSet] | None = None,
                    on_group: GroupTracker = quiet_groups) -> dict[str, dict]:
    """Train ``candidate``'s validation runs under ``seed`` (its methods but ``skip``, which an earlier candidate
    trains alike) and score them on validation: one (candidate, seed) of :func:`select`, here or as an engine
    task in a worker process (``loaded``: the params and episodes, where they are already loaded)."""
    params, episodes = loaded or load(ws, experiment)

    from pipeline.learn import select as chosen_on

    ((entry, settings),) = chosen_on.candidates(ws, params, [candidate])
    seeded = chosen_on.with_seed(settings, seed)
    runs = [r for r in chosen_on.validation_runs(seeded, experiment, episodes, folds) if r.method not in skip]
    models = chosen_on.snapshot_models(ws.selection_models(experiment), entry.name, seeded.select.steps, seed)
    label = f"{experiment} {entry.name} seed {seed}:"
    chosen_on.train_candidate(runs, episodes, seeded, models,
                              progress=lambda group: on_group(group_label(label, group), group[0].iterations))
    return chosen_on.validation_scores(runs, episodes, models, seed)


def _numbered_score(number: int, task: tuple) -> tuple[int, dict[str, dict]]:
    return number, score_candidate(*task)


@dataclass(frozen=True)
class Selected:
    """What ``select`` wrote: the whole record (``result``: every candidate's scores and what was chosen) and where."""

    result: dict[str, Any]
    path: Path


RULE = ("mean over folds and seeds of (action->language + language->language accuracy) / 2 on validation, "
        "language->language averaged over the 8 alternatives of each validation description; ties: fewer steps, "
        "then the earlier candidate")


def select(ws: Workspace, experiment: str, candidates: list[str] | None = None, folds: list[int] | None = None,
           seeds: list[int] | None = None, record: str | None = None,
           on_group: GroupTracker = quiet_groups, engine: str | None = None, address: str | None = None,
           workers: int | None = None) -> Selected:
    """Choose each method's setting and steps on validation patterns of the training folds ->
    ``reports/selection/<experiment>[-<record>].json`` (models in ``models/selection/<experiment>/``).

    ``engine`` (default ``train.engine``): ``local`` trains and scores every candidate and seed here, one
    after another; ``ray`` makes each (candidate, seed) one task on a Ray cluster (as :func:`train`)."""
    if record is not None and not re.fullmatch(r"[a-z0-9][a-z0-9-]*", record):
        raise ConfigError(f"--record {record!r}: use lower-case letters, digits and '-' (it names a file)")
    params, episodes = load(ws, experiment)

    from pipeline.learn import select as chosen_on
    from pipeline.timing import cpu_kind, cpu_name

    tried = chosen_on.candidates(ws, params, candidates)
    seeds = sorted(set(seeds)) if seeds else params.select.seeds
    table: dict = {}
    reused: dict = {}
    engine = engine or params.train.engine
    with output_lock(ws.selection_models(experiment)):
        for index, (entry, _) in enumerate(tried):
            reused[entry.name] = chosen_on.same_as_earlier(tried, index, experiment)
        tasks = [(ws, experiment, entry.name, seed, folds, tuple(reused[entry.name])) for entry, _ in tried
                 for seed in seeds]
        if engine == "local":
            scores = [score_candidate(*task, loaded=(params, episodes), on_group=on_group) for task in tasks]
        else:
            from pipeline.engines import run_tasks, task_cpus
            from pipeline.threads import available_cores

            done = {}
            for number, score in run_tasks(_numbered_score, list(enumerate(tasks)), engine=engine,
                                           cpus=task_cpus(params.train.threads, "train.threads"),
                                           address=address or params.train.address,
                                           workers=workers or available_cores(),
                                           describe=lambda task: f"{experiment} {task[1][2]} seed {task[1][3]}"):
                done[number] = score
                label = f"{experiment} {tasks[number][2]} seed {tasks[number][3]} (a Ray task)"
                on_group(label, 1)(1, 1, {})  # a row per task, full when it returns (no loss comes back)
            scores = [done[number] for number in range(len(tasks))]  # in task order, however they finished
        for entry, _ in tried:
            table[entry.name] = chosen_on.pooled([s for task, s in zip(tasks, scores, strict=True)
                                                  if task[2] == entry.name])
            table[entry.name].update({m: table[e][m] for m, e in reused[entry.name].items()})
    runs = chosen_on.validation_runs(params, experiment, episodes, folds)
    result = {"experiment": experiment, "steps": params.select.steps, "folds": sorted({r.fold for r in runs}),
              "seeds": seeds,
              "validation": {f"fold-{r.fold}": {"train_episodes": len(r.split.train),
                                                "validation_episodes": len(r.split.test)} for r in runs},
              "rule": RULE,
              "candidates": {e.name: {"overrides": e.overrides, "methods": table[e.name],
                                      "same_as": reused[e.name],
                                      "settings": {m: chosen_on.method_settings(p, m) for m in table[e.name]}}
                             for e, p in tried},
              "chosen": chosen_on.choose(table, [entry.name for entry, _ in tried]),
              "measured_on": {"data": chosen_on.data_digest(episodes), "cpu": cpu_name(), "cpu_kind": cpu_kind(),
                             "numerics": numerics.in_force()}}
    path = ws.selection(experiment, record)
    atomic_text(path, json.dumps(result, indent=1, sort_keys=True) + "\n")
    return Selected(result, path)


def understand(ws: Workspace, experiment: str, methods: list[str] | None = None, folds: list[int] | None = None,
               track: Tracker = silent) -> Path:
    """Every run's refusal rule and free-form benchmark -> ``reports/understanding/<experiment>.json``."""
    params, episodes = load(ws, experiment, methods)

    from pipeline.learn.runs import plan_runs
    from pipeline.learn.understand import understand_run

    runs = plan_runs(params, experiment, episodes, methods, folds)
    result: dict = {"experiment": experiment, "methods": {}}
    advance = track(f"understand {experiment}", len(runs))
    for run in runs:
        entry = result["methods"].setdefault(run.method, {"folds": {}})
        entry["folds"][f"fold-{run.fold}"] = understand_run(run.weights_path(ws.models), run, episodes)
        advance(1)
    path = ws.understanding(experiment)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_text(path, json.dumps(result, indent=1, sort_keys=True) + "\n")
    return path


def judge_command(ws: Workspace, params: Params, episodes, experiment: str, method: str, fold: int, text: str,
                  scene: str, member: tuple | None = None):
    """How run (``method``, ``fold``) reads ``text`` in ``scene``, and whether it refuses it (pipeline/learn/understand.py);
    ``member``: the run's (model, sidecar) where they are loaded already."""
    from pipeline.learn.checkpoint import load_member
    from pipeline.learn.runs import plan_runs
    from pipeline.learn.understand import Judge

    run = plan_runs(params, experiment, episodes, [method], [fold])[0]
    model, sidecar = member or load_member(run.weights_path(ws.models))
    return Judge.of(model, sidecar["vocabulary"], run, episodes, ws.understanding(experiment)).verdicts([text], [scene])[0]

"""``pvae train | evaluate | describe | translate``: the learning stages by hand."""

from __future__ import annotations

import json
import os
import re
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from pipeline import paths
from pipeline.config import ConfigError, Params, load_params
from pipeline.ui import ParamsOption, console, fail, progress

ExperimentArg = Annotated[str, typer.Argument(help="an entry of 'experiments' in the params")]
MethodOption = Annotated[str | None, typer.Option("--method", help="a method of the experiment (default: its first)")]
FoldOption = Annotated[int, typer.Option("--fold", min=0, help="which fold's model")]


def _errors():
    from pipeline.engines import EngineError
    from pipeline.files import OutputLocked
    from pipeline.formats.features import FeatureFileError
    from pipeline.learn.checkpoint import CheckpointError
    from pipeline.learn.data import DataError
    from pipeline.learn.splits import SplitError
    from pipeline.nets.bert import PretrainedModelError
    from pipeline.nets.pvae import KernelOutOfDate

    return (ConfigError, DataError, FeatureFileError, SplitError, CheckpointError, PretrainedModelError, OutputLocked,
            KernelOutOfDate, EngineError)


def _load(params_path: Path, experiment: str, methods: list[str] | None = None):
    """Params and the experiment's episodes; methods named on the command line are checked first."""
    from pipeline.learn.runs import load_experiment_data
    from pipeline.threads import set_threads

    params = load_params(params_path)
    known = params.experiment(experiment).methods
    for method in methods or []:
        if method not in known:
            raise ConfigError(f"--method {method!r}: not a method of experiment {experiment} "
                              f"(its methods: {', '.join(known)})")
    set_threads(params.train.threads)
    return params, load_experiment_data(params, experiment)


def train(
    experiment: ExperimentArg,
    method: Annotated[list[str] | None, typer.Option("--method", help="only these methods (repeatable)")] = None,
    fold: Annotated[list[int] | None, typer.Option("--fold", help="only these folds (repeatable)")] = None,
    iterations: Annotated[int | None, typer.Option(
        min=1, help="override every run's iterations (train.iterations and a method's own)")] = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Train an experiment's runs (models/<experiment>/<method>/fold-<k>.safetensors); resumes after a kill."""
    from pipeline.files import output_lock
    from pipeline.learn.runs import plan_runs

    try:
        config, episodes = _load(params, experiment, method)
        runs = plan_runs(config, experiment, episodes, method, fold)
        if iterations:
            runs = [replace(run, iterations=iterations) for run in runs]
        with output_lock(paths.experiment_models(experiment)):
            rows = _train_runs(experiment, runs, episodes, config)
            _write_curves(experiment, config)
    except _errors() as err:
        raise fail(str(err)) from None
    for key, terms in rows:
        console.print(f"  {key}: total {terms['total']:.4f}, language {terms['language']:.4f}, "
                      f"action {terms['action']:.5f}", highlight=False)


def _train_runs(experiment: str, runs: list, episodes, config: Params) -> list[tuple[str, dict]]:
    """Train the runs group by group (one progress bar each); the final loss terms of every run."""
    from pipeline.learn.train import group_runs, train_group

    rows = []
    for group in group_runs(runs, config.train.ensemble):
        with progress("steps", "loss") as bar:
            task = bar.add_task(_group_label(f"{experiment}:", group), total=group[0].iterations, loss="-")
            result = train_group(group, episodes, config, progress=lambda s, n, t, task=task: bar.update(
                task, completed=s, loss=f"{t['total']:.3f} (lang {t['language']:.3f}, act {t['action']:.4f})"))
        rows.extend(result.final.items())
        console.print(f"{len(group)} run(s) in {result.seconds:.0f} s ({result.seconds_per_step:.3f} s/step)",
                      highlight=False)
    return rows


def _group_label(prefix: str, group: list) -> str:
    """A training group's progress-bar label: its first method and how many runs train with it."""
    return f"{prefix} {group[0].method}" + (f" +{len(group) - 1} runs" if len(group) > 1 else "")


def _write_curves(experiment: str, params: Params) -> None:
    """reports/train/<experiment>.csv: the loss curve of every run (a DVC plot)."""
    from pipeline.files import atomic_text

    rows = []
    for sidecar in sorted(paths.experiment_models(experiment).glob("*/fold-*.json")):
        rows.extend(json.loads(sidecar.read_text())["training"]["curve"])
    if not rows:
        return
    keys = ["step", "method", "fold", *(k for k in rows[0] if k not in {"step", "method", "fold"})]
    text = ",".join(keys) + "\n" + "".join(",".join(str(r[k]) for k in keys) + "\n" for r in rows)
    atomic_text(paths.train_curves(experiment), text)


def evaluate(experiment: ExperimentArg, params: ParamsOption = Path("params.yaml")) -> None:
    """Every direction on train and test for every run -> reports/metrics/<experiment>.json (+ test latents)."""
    from pipeline.files import atomic_path, atomic_text, output_lock
    from pipeline.learn.evaluate import evaluate_run, headline, summarise
    from pipeline.learn.runs import plan_runs

    try:
        config, episodes = _load(params, experiment)
        runs = plan_runs(config, experiment, episodes)
        result: dict = {"experiment": experiment, "dataset": config.experiment(experiment).dataset,
                        "split": config.experiment(experiment).split, "methods": {}}
        latents_dir = paths.latents(experiment)
        with output_lock(latents_dir), progress("runs") as bar:
            latents_dir.mkdir(parents=True, exist_ok=True)
            task = bar.add_task(f"evaluate {experiment}", total=len(runs))
            for run in runs:
                metrics, latents = evaluate_run(run.weights_path(), episodes)
                entry = result["methods"].setdefault(run.method, {"folds": {}})
                entry["folds"][f"fold-{run.fold}"] = metrics
                _record_settings(entry, run)
                with atomic_path(latents_dir / f"{run.method}-fold-{run.fold}.npz") as tmp, open(tmp, "wb") as f:
                    np.savez(f, **latents)
                bar.advance(task)
            for entry in result["methods"].values():
                entry["summary"] = summarise(entry["folds"])
            path = paths.metrics(experiment)
            atomic_text(path, json.dumps(result, indent=1, sort_keys=True))
            atomic_text(paths.results(experiment), json.dumps(headline(result), indent=1, sort_keys=True) + "\n")
    except _errors() as err:
        raise fail(str(err)) from None
    for name, entry in result["methods"].items():
        test = entry["summary"]["test"]
        console.print(f"{name}: action→language test {100 * test['action_to_language']['accuracy_mean']:.2f} ± "
                      f"{100 * test['action_to_language']['accuracy_std']:.2f} %, language→language "
                      f"{100 * test['language_to_language']['accuracy_mean']:.2f} %, language→action nRMSE "
                      f"{test['language_to_action']['nrmse_mean']:.4f}", highlight=False)
    console.print(f"wrote {path}", highlight=False)


def _record_settings(entry: dict, run) -> None:
    """Store what ``run``'s model was trained with in its method's ``trained_with``; every fold of a method
    must agree (a method retrained in part holds models of two settings)."""
    from pipeline.learn.checkpoint import sidecar_path
    from pipeline.learn.runs import recorded_settings, settings_differences

    settings = recorded_settings(json.loads(sidecar_path(run.weights_path()).read_text()))
    held = entry.setdefault("trained_with", settings)
    differences = settings_differences(settings, held)
    if differences:
        raise ConfigError(f"{run.weights_path().parent}: fold {run.fold} was trained with other settings than the "
                          f"folds before it ({'; '.join(differences)}); run `pvae train {run.experiment}` again")


def _weights(config: Params, experiment: str, method: str | None, fold: int) -> Path:
    methods = config.experiment(experiment).methods
    method = method or methods[0]
    if method not in methods:
        raise ConfigError(f"--method {method!r}: not a method of experiment {experiment} (its methods: "
                          f"{', '.join(methods)})")
    path = paths.run_weights(experiment, method, fold)
    if not path.exists():
        trained = sorted(p.stem for p in path.parent.glob("fold-*.safetensors"))
        have = f"trained: {', '.join(trained)}" if trained else "none trained yet"
        raise ConfigError(f"{path}: no trained model for --method {method} --fold {fold} ({have}); "
                          f"run `pvae train {experiment}`")
    return path


def describe(
    experiment: ExperimentArg,
    episode: Annotated[int, typer.Option("--episode", min=0, help="episode index in the dataset")],
    method: MethodOption = None,
    fold: FoldOption = 0,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Action→language: what a trained model says about a recorded episode."""
    from pipeline.learn.translate import describe_episode

    try:
        config, episodes = _load(params, experiment, methods=[method] if method else None)
        generated, truth = describe_episode(_weights(config, experiment, method, fold), episodes, episode)
    except _errors() as err:
        raise fail(str(err)) from None
    verdict = "correct" if generated in truth else "wrong"
    typer.echo(generated)
    console.print(f"episode {episode}: true description '{truth[0]}' (or a synonym): {verdict}", highlight=False)


def translate(
    text: Annotated[str, typer.Argument(help="a command, e.g. 'push red slowly'")],
    experiment: Annotated[str, typer.Option("--experiment", help="whose trained model to use")] = "exp2",
    scene: Annotated[str, typer.Option("--scene", help="arrangement 'left+right', e.g. red+blue")] = "red+blue",
    method: MethodOption = None,
    fold: FoldOption = 0,
    out: Annotated[Path | None, typer.Option(help="write the joint trajectory as JSON")] = None,
    execute: Annotated[bool, typer.Option("--execute", help="run the motion in the simulated scene and judge it")] = False,
    view: Annotated[bool, typer.Option("--view", help="show the executed motion in Rerun beside the recorded one")] = False,
    save: Annotated[Path | None, typer.Option(help="write that Rerun recording to an .rrd file")] = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Language→action: a typed command to a joint trajectory in a scene (--execute: run it; --view: see it)."""
    from pipeline.files import atomic_text
    from pipeline.learn.translate import translate_text

    try:
        config, episodes = _load(params, experiment)
        generated = translate_text(_weights(config, experiment, method, fold), text, episodes, scene)
    except _errors() as err:
        raise fail(str(err)) from None
    console.print(f"'{text}' understood as '{generated.understood}' in {scene}; {len(generated.joints)} steps, "
                  f"vision from {generated.vision_from}", highlight=False)
    if out:
        atomic_text(out, json.dumps({"text": text, "understood": generated.understood, "scene": scene,
                                   "joint_names": generated.joint_names, "joints": generated.joints.tolist()}))
        console.print(f"wrote {out}", highlight=False)
    elif not (execute or view or save):
        for t in range(0, len(generated.joints), 10):
            typer.echo(f"{t:3d} " + " ".join(f"{v:+.3f}" for v in generated.joints[t]))
    if execute or view or save:
        _execute_command(config, episodes, generated, view, save)


def _execute_command(config: Params, episodes, generated, view: bool, save: Path | None) -> None:
    """Run a translated command in its scene, judge it as the action understood, optionally show it."""
    from pipeline.learn.execute import execute_one

    if generated.vision_from == "first frame":
        raise fail(f"'{generated.understood}' is not an action in scene {generated.scene}, so there is no "
                   "recorded scene and action to execute and judge it against", code=1)
    row = int(np.flatnonzero(episodes.episode_index == generated.episode_index)[0])
    meta = episodes.meta[row]
    try:
        frames, outcome = execute_one(config.simulate, meta, generated.joints, render=view or save is not None)
    except _errors() as err:
        raise fail(str(err)) from None
    verdict = "success" if outcome.passed else "failure"
    console.print(f"executed in the scene of episode {generated.episode_index} as {meta['action']}: {verdict} "
                  f"(target moved {100 * outcome.target_displacement:.1f} cm the commanded way, the other object "
                  f"{1000 * outcome.other_displacement:.1f} mm)", highlight=False)
    if view or save:
        from pipeline.viz.rerun_view import ViewEpisode, from_dataset, record_comparison

        recorded = from_dataset(paths.dataset(episodes.dataset), generated.episode_index)
        record = {**recorded.record, "description": f"{generated.text} (understood: {generated.understood}; "
                                                    f"executed: {verdict})"}
        executed = ViewEpisode(frames["images"], frames["joint_positions"], generated.joints,
                               frames["object_poses"], record, recorded.fps)
        record_comparison(executed, recorded, save=save, spawn=view)
        if save:
            console.print(f"wrote {save}", highlight=False)


def execute(
    experiment: ExperimentArg,
    workers: Annotated[int | None, typer.Option(min=0, help="simulator processes (default execute.workers; 0 = per core)")] = None,
    engine: Annotated[str | None, typer.Option(help="'local' processes or 'ray' (default execute.engine)")] = None,
    address: Annotated[str | None, typer.Option(help="ray: the cluster to join (default execute.address)")] = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Language→action, executed: every test item's generated motion run in its scene -> reports/execution/<experiment>.json."""
    from pipeline.files import atomic_text, output_lock
    from pipeline.learn.execute import execute_all, execution_headline, execution_plan, summarise_execution

    try:
        config, episodes = _load(params, experiment)
        path = paths.execution(experiment)
        with output_lock(path.with_suffix("")):
            plan = execution_plan(config, experiment, episodes)
            with progress("trajectories") as bar:
                task = bar.add_task(f"execute {experiment}", total=len(plan.tasks))
                outcomes = execute_all(plan.tasks, config.simulate, _workers(workers, config.execute.workers),
                                       on_done=lambda: bar.advance(task), engine=engine or config.execute.engine,
                                       address=address or config.execute.address)
            result = summarise_execution(experiment, plan, outcomes)
            atomic_text(path, json.dumps(result, indent=1, sort_keys=True))
            atomic_text(paths.execution_results(experiment),
                        json.dumps(execution_headline(result), indent=1, sort_keys=True) + "\n")
    except _errors() as err:
        raise fail(str(err)) from None
    console.print(f"recorded motion: {100 * result['recorded']['success']:.1f} % of {len(plan.recorded)} "
                  "test episodes pass the check", highlight=False)
    for name, entry in result["methods"].items():
        kinds = ", ".join(f"{kind} {100 * v['success_mean']:.1f} %" for kind, v in entry["summary"].items())
        console.print(f"{name}: executed successfully: {kinds}", highlight=False)
    console.print(f"wrote {path}", highlight=False)


def _workers(option: int | None, default: int) -> int:
    chosen = default if option is None else option
    return chosen or os.cpu_count() or 1


def select(
    experiment: ExperimentArg,
    candidate: Annotated[list[str] | None, typer.Option("--candidate", help="only these of select.candidates "
                                                                          "(repeatable)")] = None,
    fold: Annotated[list[int] | None, typer.Option("--fold", help="only these folds (repeatable)")] = None,
    seed: Annotated[list[int] | None, typer.Option("--seed", help="only these train seeds, in place of "
                                                                "select.seeds (repeatable)")] = None,
    record: Annotated[str | None, typer.Option("--record", metavar="NAME", help="write reports/selection/"
                                               "<experiment>-NAME.json, beside the experiment's own record")] = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Choose each method's setting and steps on validation patterns of the training folds -> reports/selection/."""
    from pipeline.files import atomic_text, output_lock
    from pipeline.learn.select import (
        candidates,
        choose,
        data_digest,
        method_settings,
        pooled,
        same_as_earlier,
        snapshot_models,
        validation_runs,
        validation_scores,
        with_seed,
    )
    from pipeline.timing import cpu_kind, cpu_name

    try:
        if record is not None and not re.fullmatch(r"[a-z0-9][a-z0-9-]*", record):
            raise ConfigError(f"--record {record!r}: use lower-case letters, digits and '-' (it names a file)")
        config, episodes = _load(params, experiment)
        tried = candidates(params, config, candidate)
        seeds = sorted(set(seed)) if seed else config.select.seeds
        table: dict = {}
        reused: dict = {}
        with output_lock(paths.selection_models(experiment)):
            for index, (entry, settings) in enumerate(tried):
                reused[entry.name] = same_as_earlier(tried, index, experiment)
                per_seed = []
                for s in seeds:
                    seeded = with_seed(settings, s)
                    runs = [r for r in validation_runs(seeded, experiment, episodes, fold)
                            if r.method not in reused[entry.name]]
                    models = snapshot_models(paths.selection_models(experiment), entry.name, seeded.select.steps, s)
                    _train_for_selection(experiment, f"{entry.name} seed {s}", runs, episodes, seeded, models)
                    per_seed.append(validation_scores(runs, episodes, models, s))
                table[entry.name] = pooled(per_seed)
                table[entry.name].update({m: table[e][m] for m, e in reused[entry.name].items()})
        chosen = choose(table, [entry.name for entry, _ in tried])
        runs = validation_runs(config, experiment, episodes, fold)
        result = {"experiment": experiment, "steps": config.select.steps, "folds": sorted({r.fold for r in runs}),
                  "seeds": seeds,
                  "validation": {f"fold-{r.fold}": {"train_episodes": len(r.split.train),
                                                    "validation_episodes": len(r.split.test)} for r in runs},
                  "rule": "mean over folds and seeds of (action->language + language->language accuracy) / 2 on "
                          "validation, language->language averaged over the description kinds the model reads; ties: fewer "
                          "steps, then the earlier candidate",
                  "candidates": {e.name: {"overrides": e.overrides, "methods": table[e.name],
                                          "same_as": reused[e.name],
                                          "settings": {m: method_settings(p, m) for m in table[e.name]}}
                                 for e, p in tried},
                  "chosen": chosen, "measured_on": {"data": data_digest(episodes), "cpu": cpu_name(),
                                                  "cpu_kind": cpu_kind()}}
        atomic_text(paths.selection(experiment, record=record), json.dumps(result, indent=1, sort_keys=True) + "\n")
    except _errors() as err:
        raise fail(str(err)) from None
    for method, pick in chosen.items():
        console.print(f"{method}: {pick['candidate']} at {pick['steps']} steps (validation score "
                      f"{100 * pick['score']:.2f} %)", highlight=False)
    console.print(f"-> {paths.selection(experiment, record=record)}", highlight=False)


def _train_for_selection(experiment: str, name: str, runs: list, episodes, config: Params, models: dict) -> None:
    from pipeline.learn.select import train_candidate

    with progress("steps", "loss") as bar:
        def make(group):
            task = bar.add_task(_group_label(f"{experiment} {name}:", group), total=group[0].iterations, loss="-")
            return lambda s, n, t: bar.update(task, completed=s, loss=f"{t['total']:.3f}")
        train_candidate(runs, episodes, config, models, progress=make)


def register(app: typer.Typer) -> None:
    """Add the learning commands to the ``pvae`` app."""
    for command in (train, select, evaluate, execute, describe, translate):
        app.command(rich_help_panel="Learn")(command)

"""``pvae train | evaluate | describe | translate``: the learning stages by hand."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.progress import Progress

from pipeline.config import ConfigError, Params
from pipeline.learn import stages
from pipeline.learn.stages import GroupTracker, StepCallback
from pipeline.ui import ParamsOption, console, fail, nonempty, progress, tracker, workspace
from pipeline.workspace import Workspace

ExperimentArg = Annotated[str, typer.Argument(help="an entry of 'experiments' in the params")]
MethodOption = Annotated[str | None, typer.Option("--method", help="a method of the experiment (default: its first)")]
FoldOption = Annotated[int, typer.Option("--fold", min=0, help="which fold's model")]


# where training runs (pvae train, pvae select): train.engine / train.address are the defaults
EngineOption = Annotated[str | None, typer.Option(help="'local' (this process) or 'ray': each training group a "
                                                  "task on a cluster (default train.engine)")]
AddressOption = Annotated[str | None, typer.Option(help="ray: the cluster to join (default train.address)")]
WorkersOption = Annotated[int | None, typer.Option(min=1, help="ray without --address: CPUs of the local "
                                                   "instance (default: the cores available)")]


def _groups(bar: Progress) -> GroupTracker:
    """Training progress as one row of ``bar`` per group of runs, with the loss terms."""

    def open_group(label: str, steps: int) -> StepCallback:
        task = bar.add_task(label, total=steps, loss="-")
        return lambda step, n, t: bar.update(task, completed=step, loss=f"{t['total']:.3f} (lang {t['language']:.3f}, "
                                                                         f"act {t['action']:.4f})" if t else "done")

    return open_group


def train(
    ctx: typer.Context,
    experiment: ExperimentArg,
    method: Annotated[list[str] | None, typer.Option("--method", help="only these methods (repeatable)")] = None,
    fold: Annotated[list[int] | None, typer.Option("--fold", help="only these folds (repeatable)")] = None,
    iterations: Annotated[int | None, typer.Option(
        min=1, help="override every run's iterations (train.iterations and a method's own)")] = None,
    engine: EngineOption = None,
    address: AddressOption = None,
    workers: WorkersOption = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Train an experiment's runs (models/<experiment>/<method>/fold-<k>.safetensors); resumes after a kill."""
    with progress("steps", "loss") as bar:
        trained = stages.train(workspace(ctx, params), experiment, method, fold, iterations, on_group=_groups(bar),
                               engine=nonempty("--engine", engine), address=nonempty("--address", address),
                               workers=workers)
    for group in trained.groups:
        console.print(f"{group.runs} run(s) in {group.seconds:.0f} s ({group.seconds_per_step:.3f} s/step)",
                      highlight=False)
    for key, terms in trained.final:
        console.print(f"  {key}: total {terms['total']:.4f}, language {terms['language']:.4f}, "
                      f"action {terms['action']:.5f}", highlight=False)


def evaluate(ctx: typer.Context, experiment: ExperimentArg, params: ParamsOption = Path("params.yaml")) -> None:
    """Every direction on train and test for every run -> reports/metrics/<experiment>.json (+ test latents)."""
    with progress("runs") as bar:
        evaluated = stages.evaluate(workspace(ctx, params), experiment, track=tracker(bar))
    result, path = evaluated.metrics, evaluated.path
    for name, entry in result["methods"].items():
        test = entry["summary"]["test"]
        console.print(f"{name}: action→language test {100 * test['action_to_language']['accuracy_mean']:.2f} ± "
                      f"{100 * test['action_to_language']['accuracy_std']:.2f} %, language→language "
                      f"{100 * test['language_to_language']['accuracy_mean']:.2f} %, language→action nRMSE "
                      f"{test['language_to_action']['nrmse_mean']:.4f}", highlight=False)
    console.print(f"wrote {path}", highlight=False)


def understand(ctx: typer.Context, experiment: ExperimentArg, method: Annotated[list[str] | None, typer.Option(
        "--method", help="only these methods (default: the experiment's)")] = None,
        fold: Annotated[list[int] | None, typer.Option("--fold", help="only these folds")] = None,
        params: ParamsOption = Path("params.yaml")) -> None:
    """Each run's refusal rule (chosen on validation commands) and the free-form command benchmark."""
    with progress("runs") as bar:
        path = stages.understand(workspace(ctx, params), experiment, method, fold, track=tracker(bar))
    result = json.loads(path.read_text())
    for name, entry in result["methods"].items():
        for fold_name, record in entry["folds"].items():
            rule = record["rule"]
            right = np.mean([v["right"] for v in record["positives"].values()])
            refused = np.mean([v["refused"] for v in record["negatives"].values()])
            console.print(f"{name} {fold_name}: refuses {rule['measure']} > {rule['threshold']:.4f} (validation "
                          f"balanced accuracy {rule['validation_balanced_accuracy']:.3f}); benchmark: positives "
                          f"right {100 * right:.1f} %, negatives refused {100 * refused:.1f} %", highlight=False)
    console.print(f"wrote {path}", highlight=False)


def _weights(ws: Workspace, config: Params, experiment: str, method: str | None, fold: int) -> Path:
    methods = config.experiment(experiment).methods
    method = method or methods[0]
    if method not in methods:
        raise ConfigError(f"--method {method!r}: not a method of experiment {experiment} (its methods: "
                          f"{', '.join(methods)})")
    path = ws.run_weights(experiment, method, fold)
    if not path.exists():
        trained = sorted(p.stem for p in path.parent.glob("fold-*.safetensors"))
        have = f"trained: {', '.join(trained)}" if trained else "none trained yet"
        raise ConfigError(f"{path}: no trained model for --method {method} --fold {fold} ({have}); "
                          f"run `pvae train {experiment}`")
    return path


def describe(
    ctx: typer.Context,
    experiment: ExperimentArg,
    episode: Annotated[int, typer.Option("--episode", min=0, help="episode index in the dataset")],
    method: MethodOption = None,
    fold: FoldOption = 0,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Action→language: what a trained model says about a recorded episode."""
    ws = workspace(ctx, params)
    config, episodes = stages.load(ws, experiment, methods=[method] if method else None)
    from pipeline.learn.translate import describe_episode  # loads torch: after the params set its numerics

    generated, truth = describe_episode(_weights(ws, config, experiment, method, fold), episodes, episode)
    verdict = "correct" if generated in truth else "wrong"
    typer.echo(generated)
    console.print(f"episode {episode}: true description '{truth[0]}' (or a synonym): {verdict}", highlight=False)


def translate(
    ctx: typer.Context,
    text: Annotated[str, typer.Argument(help="a command, e.g. 'push red slowly'")],
    experiment: Annotated[str, typer.Option("--experiment", help="whose trained model to use")] = "exp2",
    scene: Annotated[str, typer.Option("--scene", help="arrangement 'left+right', e.g. red+blue")] = "red+blue",
    method: MethodOption = None,
    fold: FoldOption = 0,
    out: Annotated[Path | None, typer.Option(help="write the joint trajectory as JSON")] = None,
    execute: Annotated[bool, typer.Option("--execute", help="run the motion in the simulated scene and judge it")] = False,
    view: Annotated[bool, typer.Option("--view", help="show the executed motion in Rerun beside the recorded one")] = False,
    save: Annotated[Path | None, typer.Option(help="write that Rerun recording to an .rrd file")] = None,
    refuse: Annotated[bool, typer.Option("--refuse/--no-refuse", help="refuse a command the model has not "
                                         "understood (its rule: `pvae understand`)")] = True,
    as_json: Annotated[bool, typer.Option("--json", help="print what it understood, how sure and why it refuses, "
                                          "as JSON")] = False,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Language→action: a typed command to a joint trajectory in a scene (--execute: run it; --view: see it).

    A command the model has not understood is refused with one line naming why, and nothing moves."""
    from pipeline.files import atomic_text

    ws = workspace(ctx, params)
    config, episodes = stages.load(ws, experiment)
    from pipeline.learn.checkpoint import load_member  # loads torch: after the params set its numerics
    from pipeline.learn.translate import translate_text

    weights = _weights(ws, config, experiment, method, fold)
    member = load_member(weights)  # once: the judge and the translation read the same model
    verdict = stages.judge_command(ws, config, episodes, experiment, method or config.experiment(experiment).methods[0],
                                   fold, text, scene, member)
    if as_json:
        typer.echo(json.dumps({**verdict.to_dict(), "scene": scene}))
    if verdict.refused and refuse:
        vocabulary = member[1]["vocabulary"]
        listed = (f"; the vocabulary is: {', '.join(vocabulary[1:])}" if verdict.reading.unreadable
                  and verdict.reading.unreadable.startswith("the word") else "")
        raise fail(f"refused '{text}': {verdict.refused}{listed}; nothing moved", code=1)
    if verdict.refused:
        console.print(f"(--no-refuse: the model would refuse it: {verdict.refused})", highlight=False)
    generated = translate_text(weights, text, episodes, scene, member)
    reading, rule = verdict.reading, verdict.rule
    console.print(f"'{text}' understood as '{generated.understood}' in {scene} ({rule.measure} "
                  f"{reading.measure(rule.measure):.4f}, refused above {rule.threshold:.4f}); "
                  f"{len(generated.joints)} steps, vision from {generated.vision_from}", highlight=False)
    if out:
        atomic_text(out, json.dumps({"text": text, "understood": generated.understood, "scene": scene,
                                   "joint_names": generated.joint_names, "joints": generated.joints.tolist()}))
        console.print(f"wrote {out}", highlight=False)
    elif not (execute or view or save):
        for t in range(0, len(generated.joints), 10):
            typer.echo(f"{t:3d} " + " ".join(f"{v:+.3f}" for v in generated.joints[t]))
    if execute or view or save:
        _execute_command(ws, config, episodes, generated, view, save)


def _execute_command(ws: Workspace, config: Params, episodes, generated, view: bool, save: Path | None) -> None:
    """Run a translated command in its scene, judge it as the action understood, optionally show it."""
    from pipeline.learn.execute import execute_one

    if generated.vision_from == "first frame":
        raise fail(f"'{generated.understood}' is not an action in scene {generated.scene}, so there is no "
                   "recorded scene and action to execute and judge it against", code=1)
    row = int(np.flatnonzero(episodes.episode_index == generated.episode_index)[0])
    meta = episodes.meta[row]
    frames, outcome = execute_one(config.simulate, meta, generated.joints, render=view or save is not None)
    verdict = "success" if outcome.passed else "failure"
    console.print(f"executed in the scene of episode {generated.episode_index} as {meta['action']}: {verdict} "
                  f"(target moved {100 * outcome.target_displacement:.1f} cm the commanded way, the others "
                  f"at most {1000 * outcome.other_displacement:.1f} mm)", highlight=False)
    if view or save:
        from pipeline.viz.rerun_view import ViewEpisode, from_dataset, record_comparison

        recorded = from_dataset(ws.dataset(episodes.dataset), generated.episode_index)
        record = {**recorded.record, "description": f"{generated.text} (understood: {generated.understood}; "
                                                    f"executed: {verdict})"}
        executed = ViewEpisode(frames["images"], frames["joint_positions"], generated.joints,
                               frames["object_poses"], record, recorded.fps)
        record_comparison(executed, recorded, save=save, spawn=view)
        if save:
            console.print(f"wrote {save}", highlight=False)


def execute(
    ctx: typer.Context,
    experiment: ExperimentArg,
    workers: Annotated[int | None, typer.Option(min=0, help="simulator processes (default execute.workers; 0 = per core)")] = None,
    engine: Annotated[str | None, typer.Option(help="'local' processes or 'ray' (default execute.engine)")] = None,
    address: Annotated[str | None, typer.Option(help="ray: the cluster to join (default execute.address)")] = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Language→action, executed: every test item's generated motion run in its scene -> reports/execution/<experiment>.json."""
    with progress("trajectories") as bar:
        executed = stages.execute(workspace(ctx, params), experiment, workers, nonempty("--engine", engine),
                                  nonempty("--address", address), track=tracker(bar))
    result, path = executed.result, executed.path
    console.print(f"recorded motion: {100 * result['recorded']['success']:.1f} % of {executed.recorded} "
                  "test episodes pass the check", highlight=False)
    for name, entry in result["methods"].items():
        kinds = ", ".join(f"{kind} {100 * v['success_mean']:.1f} %" for kind, v in entry["summary"].items())
        refused = sum(v["refused"] for v in entry["summary"].values())
        console.print(f"{name}: executed successfully: {kinds}" + (f" ({refused} commands refused, counted as "
                                                                     "failures)" if refused else ""), highlight=False)
    console.print(f"wrote {path}", highlight=False)


def select(
    ctx: typer.Context,
    experiment: ExperimentArg,
    candidate: Annotated[list[str] | None, typer.Option("--candidate", help="only these of select.candidates "
                                                                          "(repeatable)")] = None,
    fold: Annotated[list[int] | None, typer.Option("--fold", help="only these folds (repeatable)")] = None,
    seed: Annotated[list[int] | None, typer.Option("--seed", help="only these train seeds, in place of "
                                                                "select.seeds (repeatable)")] = None,
    record: Annotated[str | None, typer.Option("--record", metavar="NAME", help="write reports/selection/"
                                               "<experiment>-NAME.json, beside the experiment's own record")] = None,
    engine: EngineOption = None,
    address: AddressOption = None,
    workers: WorkersOption = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Choose each method's setting and steps on validation patterns of the training folds -> reports/selection/."""
    with progress("steps", "loss") as bar:
        selected = stages.select(workspace(ctx, params), experiment, candidate, fold, seed, record, on_group=_groups(bar),
                                 engine=nonempty("--engine", engine), address=nonempty("--address", address),
                                 workers=workers)
    for method, pick in selected.result["chosen"].items():
        console.print(f"{method}: {pick['candidate']} at {pick['steps']} steps (validation score "
                      f"{100 * pick['score']:.2f} %)", highlight=False)
    console.print(f"-> {selected.path}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add the learning commands to the ``pvae`` app."""
    for command in (train, select, evaluate, execute, describe, translate, understand):
        app.command(rich_help_panel="Learn")(command)

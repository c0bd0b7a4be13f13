"""``pvae cae train | extract``: the convolutional autoencoders and the visual features."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from pipeline import numerics, paths
from pipeline.config import Params
from pipeline.errors import UsageError
from pipeline.files import output_lock
from pipeline.outputs import check_models
from pipeline.ui import ParamsOption, console, nonempty, progress, workspace
from pipeline.vision.kinds import normalise_kind
from pipeline.workspace import Workspace

if TYPE_CHECKING:
    from pipeline.vision.train import TrainResult

cae_app = typer.Typer(no_args_is_help=True, help="Convolutional autoencoders: train, extract features.")
DatasetArg = Annotated[str | None, typer.Argument(help="converted dataset name (data/lerobot/<dataset>; with "
                                                 "--fold, default: the experiment's)", show_default=False)]
KindOption = Annotated[str, typer.Option(help="'regular' or 'channel-separated'")]
FoldOption = Annotated[str | None, typer.Option(
    "--fold", metavar="EXPERIMENT:K", help="the CAE of fold K of EXPERIMENT, trained without a frame of its test "
    "patterns (its files named <kind>-<experiment>-fold-<k>; methods.<m>.cae: per_fold reads its features)")]
TRAINING_FACTS = ("iterations", "frames", "step", "stopped_at", "held_out", "held_out_episodes", "excluded_episodes")


@dataclass(frozen=True)
class Fold:
    """A fold whose test patterns a CAE must not see (``--fold EXPERIMENT:K``)."""

    experiment: str
    number: int

    @classmethod
    def parse(cls, text: str | None) -> Fold | None:
        if text is None:
            return None
        experiment, _, number = text.rpartition(":")
        if not experiment or not number.isdigit():
            raise UsageError(f"--fold {text!r}: expected EXPERIMENT:K, e.g. exp1c:0")
        return cls(experiment, int(number))


def _cae_paths(ws: Workspace, dataset: str, kind: str, fold: Fold | None = None) -> dict[str, Path]:
    kind = normalise_kind(kind)
    name = paths.fold_kind(kind, fold.experiment, fold.number) if fold else kind
    report = ws.cae_reports(dataset, name)
    return {"weights": ws.cae_weights(dataset, name), "curve": report / "loss.csv",
            "reconstructions": report / "reconstructions.png", "probe": report / "probe.json",
            "features": ws.features(dataset, name), "dataset": ws.dataset(dataset)}


def _dataset(params: Params, dataset: str | None, fold: Fold | None) -> str:
    """The dataset named, or else the one of ``fold``'s experiment."""
    if dataset is not None:
        return dataset
    if fold is None:
        raise UsageError("missing argument DATASET (or --fold EXPERIMENT:K, whose experiment names it)")
    return params.experiment(fold.experiment).dataset


def _check_fold(params: Params, dataset: str, fold: Fold | None) -> None:
    """``fold`` is a fold of an experiment on ``dataset`` (one line naming what is not), before anything runs."""
    if fold is None:
        return
    from pipeline.learn.runs import check_fold

    on = check_fold(params, fold.experiment, fold.number).dataset
    if on != dataset:
        raise UsageError(f"--fold {fold.experiment}:{fold.number}: experiment {fold.experiment} is on dataset "
                         f"{on}, not {dataset}")


def _excluded(ws: Workspace, params: Params, dataset: str, fold: Fold | None) -> set[int]:
    """The episodes of ``fold``'s test patterns (none without a fold)."""
    if fold is None:
        return set()
    from pipeline.learn.runs import test_episodes

    _check_fold(params, dataset, fold)
    return test_episodes(params, fold.experiment, fold.number, ws.data)


def _params(ws: Workspace, overrides: dict | None = None) -> Params:
    """The params (with ``overrides``), their numerics set up first (before torch loads)."""
    params = ws.params(overrides)
    numerics.apply(params.numerics)
    return params


def _require_products(mode: str) -> None:
    """Portable numerics run the CAEs' linear layers on the kernels' products: refused where those cannot be built
    (torch's would give other bytes under the same name)."""
    from pipeline import kernels

    if not kernels.install_products() and mode == "portable":
        raise numerics.NumericsError(f"numerics: portable needs the pipeline's kernels, which cannot be built here "
                                     f"({kernels.unavailable_reason()}): install a C++ compiler with OpenMP, or "
                                     "set numerics: native")


def train_task(ws: Workspace, dataset: str, kind: str, overrides: dict | None,
               progress: Callable[[int, float], None] | None = None, fold: Fold | None = None) -> TrainResult:
    """Train the CAE ``kind`` of ``dataset`` (without ``fold``'s test patterns) as the params (with ``overrides``)
    set it: here, or as an engine task in a worker process (its numerics set up from the params before torch loads)."""
    params = _params(ws, overrides)
    config = params.cae
    _require_products(params.numerics)
    from pipeline.vision.train import train_cae

    files = _cae_paths(ws, dataset, kind, fold)
    excluded = _excluded(ws, params, dataset, fold)
    held_out = None
    if config.held_out_repetitions:
        from pipeline.vision.held_out import load_held_out

        held_out = load_held_out(files["dataset"], ws.raw(dataset), params.simulate,
                                 config.frames_per_episode, config.held_out_repetitions, excluded)
    return train_cae(files["dataset"], kind, config, files["weights"], files["curve"], files["reconstructions"],
                     progress=progress, held_out=held_out, excluded=excluded)


def _train_remotely(ws: Workspace, dataset: str, kind: str, overrides: dict | None, engine: str,
                    address: str | None, threads: int, fold: Fold | None = None) -> TrainResult:
    """:func:`train_task` as one engine task holding ``threads`` CPUs."""
    from pipeline.engines import run_tasks, task_cpus
    from pipeline.threads import available_cores

    (result,) = run_tasks(train_task, [(ws, dataset, kind, overrides, None, fold)], engine=engine, address=address,
                          cpus=task_cpus(threads, "cae.threads"), workers=max(threads, available_cores()),
                          describe=lambda task: f"cae {kind} on {dataset}" + (f", {fold.experiment} fold {fold.number}"
                                                                                 if fold else ""))
    return result


def cae_train(
    ctx: typer.Context,
    dataset: DatasetArg = None,
    kind: KindOption = "channel-separated",
    iterations: Annotated[int | None, typer.Option(min=1, help="override cae.iterations")] = None,
    engine: Annotated[str | None, typer.Option(help="'local' (this process) or 'ray': one task on a cluster "
                                               "(default cae.engine)")] = None,
    address: Annotated[str | None, typer.Option(help="ray: the cluster to join (default cae.address)")] = None,
    fold: FoldOption = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Train a CAE on a dataset's frames (weights in models/cae/<dataset>/<kind>.safetensors)."""
    ws = workspace(ctx, params)
    kind = normalise_kind(kind)
    overrides = {"cae.iterations": iterations} if iterations else None
    settings = _params(ws, overrides)
    config = settings.cae
    engine = nonempty("--engine", engine) or config.engine
    part = Fold.parse(fold)
    dataset = _dataset(settings, dataset, part)
    files = _cae_paths(ws, dataset, kind, part)
    if not (files["dataset"] / "meta" / "info.json").exists():
        raise UsageError(f"{files['dataset']}: no converted dataset; run `pvae convert {dataset}` first")
    _check_fold(settings, dataset, part)  # a bad fold refused before the bar is drawn
    name = f"cae {kind} on {dataset}" + (f" without {part.experiment} fold {part.number}'s test patterns" if part else "")
    with output_lock(files["weights"].with_suffix("")):
        check_models([files["weights"]])  # refused before the progress bar is drawn
        with progress("steps", "loss") as bar:
            task = bar.add_task(name + (" (a Ray task)" if engine != "local" else ""), total=config.iterations, loss="-")
            if engine == "local":
                result = train_task(ws, dataset, kind, overrides,
                                    lambda step, loss: bar.update(task, completed=step, loss=f"{loss:.4f}"), part)
            else:
                result = _train_remotely(ws, dataset, kind, overrides, engine, nonempty("--address", address)
                                         or config.address, config.threads, part)
                bar.update(task, completed=config.iterations, loss=f"{result.final_loss:.4f}")
    console.print(f"{kind} CAE on {dataset}: loss {result.final_loss:.4f} after {config.iterations} steps on "
                  f"{result.frames} frames in {result.seconds:.0f} s -> {result.weights}", highlight=False)
    if result.held_out:
        console.print(f"kept step {result.step} (the lowest held-out object error): " + ", ".join(
            f"{k.replace('_', ' ')} {v}" for k, v in result.held_out.items()), highlight=False)


def cae_extract(
    ctx: typer.Context,
    dataset: DatasetArg = None,
    kind: KindOption = "channel-separated",
    fold: FoldOption = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Encode every frame into data/features/<dataset>/<kind>.parquet and run the object probe."""
    ws = workspace(ctx, params)
    kind = normalise_kind(kind)
    settings = _params(ws)
    config = settings.cae
    part = Fold.parse(fold)
    dataset = _dataset(settings, dataset, part)
    _check_fold(settings, dataset, part)
    files = _cae_paths(ws, dataset, kind, part)
    from pipeline.vision.extract import extract_features
    from pipeline.vision.probe import object_probe, write_probe
    if not (files["dataset"] / "meta" / "info.json").exists():
        raise UsageError(f"{files['dataset']}: no converted dataset; run `pvae convert {dataset}` first")
    import json

    total = json.loads((files["dataset"] / "meta" / "info.json").read_text())["total_frames"]
    _require_products(settings.numerics)
    with output_lock(files["features"].with_suffix("")), progress() as bar:
        task = bar.add_task(f"extract {kind} features of {dataset}", total=total)
        table = extract_features(files["dataset"], files["weights"], files["features"], config.extract_batch_size,
                                 config.threads, progress=lambda n: bar.update(task, advance=n))
    probe = object_probe(table, files["dataset"])
    trained = json.loads(files["weights"].with_suffix(".json").read_text()).get("training", {})
    probe["training"] = {k: trained[k] for k in TRAINING_FACTS if k in trained}  # what the report tells of the CAE
    write_probe(probe, files["probe"])
    console.print(f"{files['features']}: {len(table.frame_index)} frames x {table.features.shape[1]} features; "
                  f"object probe left {probe['left_accuracy']:.3f}, right {probe['right_accuracy']:.3f} "
                  f"(chance {probe['left_chance']:.3f})", highlight=False)


def register(app: typer.Typer) -> None:
    """Add the ``cae`` command group to the ``pvae`` app."""
    cae_app.command("train")(cae_train)
    cae_app.command("extract")(cae_extract)
    app.add_typer(cae_app, name="cae", rich_help_panel="Vision")

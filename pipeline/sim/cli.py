"""``pvae simulate | preview``: recording datasets in the simulator."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from pipeline import language
from pipeline.outputs import RAW, claimed
from pipeline.ui import ParamsOption, console, nonempty, workspace


def simulate(
    ctx: typer.Context,
    dataset: Annotated[str, typer.Argument(help="dataset name: one of params.yaml's datasets, or a new one with --objects")],
    objects: Annotated[list[str] | None, typer.Option("--objects", help="a group of objects, comma-separated (repeat for more groups), e.g. --objects red,green,blue")] = None,
    named_by: Annotated[str | None, typer.Option(help="name objects by 'colour', 'shape' or 'both' (inferred from --objects: 'red cup,blue car' is both)")] = None,
    objects_per_scene: Annotated[int | None, typer.Option("--objects-per-scene", help="objects on the table in a row, "
                                                                                    "2 to 4 (default 2)")] = None,
    arrangement: Annotated[list[str] | None, typer.Option("--arrangement", help="record only this arrangement, its words left to right joined by '+' (repeatable)")] = None,
    repetitions: Annotated[int | None, typer.Option(help="recordings of each pattern")] = None,
    seed: Annotated[int | None, typer.Option(help="base seed of the dataset")] = None,
    speeds: Annotated[str | None, typer.Option(help="speeds to record, e.g. 'fast' or 'slow,fast'")] = None,
    verbs: Annotated[str | None, typer.Option(help="action types, e.g. 'push,pull'")] = None,
    sides: Annotated[str | None, typer.Option(help="target sides, e.g. 'left'")] = None,
    randomise: Annotated[bool, typer.Option("--randomise", help="randomise the light, table, camera and objects over "
                                                                "the standard ranges (docs/simulation.md; set "
                                                                "datasets.<name>.randomise for others)")] = False,
    workers: Annotated[int, typer.Option(min=0, help="parallel processes (0 = one per CPU core; ray: a new local "
                                                     "instance's CPUs)")] = 0,
    engine: Annotated[str | None, typer.Option(help="'local' processes or 'ray' (default simulate.engine)")] = None,
    address: Annotated[str | None, typer.Option(help="ray: the cluster to join, 'auto' or 'host:port' (default "
                                                     "simulate.address; none: a new local instance)")] = None,
    out: Annotated[Path | None, typer.Option(help="output folder (default data/raw/<dataset>)")] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="record over a recording with other settings in "
                                                                "the output folder (its episodes are deleted)")] = False,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Record a dataset of MCAP episodes (resumes an interrupted run)."""
    from pipeline.sim.dataset import check_settings, dataset_hash, plan, simulate_dataset

    for option, value in (("--speeds", speeds), ("--verbs", verbs), ("--sides", sides), ("--named-by", named_by),
                          ("--engine", engine), ("--address", address), *(("--objects", o) for o in objects or []),
                          *(("--arrangement", a) for a in arrangement or [])):
        nonempty(option, value)
    ws = workspace(ctx, params)
    declared = ws.params()  # first: it declares the project's shapes, by which --objects tells how they are named
    overrides = _dataset_overrides(dataset, objects, named_by, arrangement, repetitions, seed, speeds, verbs, sides,
                                   objects_per_scene, randomise)
    overrides |= {f"simulate.{key}": value for key, value in (("engine", engine), ("address", address)) if value}
    if not objects:
        declared.dataset(dataset)  # a clear error for an unknown dataset name
    config = ws.params(overrides)
    ds = config.dataset(dataset)
    workers = workers or os.cpu_count() or 1
    start = time.perf_counter()
    with claimed(out or ws.raw(dataset), RAW) as real:
        check_settings(real, dataset_hash(config.simulate, ds), overwrite)  # refused before any progress is drawn
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("{task.fields[status]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                      console=console) as bar:
            task = bar.add_task(f"simulate {dataset}", total=len(plan(dataset, ds)), status="")
            counts = {"frames": 0, "redraws": 0, "skipped": 0}

            def on_episode(summary: dict) -> None:
                counts["redraws"] += summary["redraws"]
                counts["skipped"] += summary["skipped"]
                counts["frames"] += 0 if summary["skipped"] else summary["num_frames"]
                rate = counts["frames"] / max(time.perf_counter() - start, 1e-9)
                bar.update(task, advance=1, status=f"{counts['redraws']} re-draws, {counts['skipped']} kept, "
                                                   f"{rate:.0f} recorded frames/s")

            summary = simulate_dataset(dataset, ds, config.simulate, real, workers=workers, progress=on_episode,
                                       engine=config.simulate.engine, address=config.simulate.address,
                                       overwrite=overwrite)
    elapsed = time.perf_counter() - start
    console.print(
        f"{dataset}: {summary.recorded} episodes recorded, {summary.skipped} kept from an earlier run, "
        f"{summary.redraws} re-draws, {summary.frames} frames in {elapsed:.1f} s -> {summary.manifest}",
        highlight=False,
    )


def preview(
    ctx: typer.Context,
    dataset: Annotated[str, typer.Argument(help="a dataset of params.yaml, or a new one with --objects")],
    objects: Annotated[list[str] | None, typer.Option("--objects", help="a group of objects, comma-separated, as "
                                                                        "`pvae simulate --objects`")] = None,
    objects_per_scene: Annotated[int | None, typer.Option("--objects-per-scene", help="objects in the row, 2 to 4")] = None,
    episode: Annotated[int, typer.Option(help="episode index to show")] = 0,
    frames: Annotated[int, typer.Option(min=1, help="frames in the strip")] = 6,
    grid: Annotated[int, typer.Option(min=0, help="also the first frames of this many episodes, spread over the "
                                                  "dataset, as <dataset>_grid.png (0: none)")] = 0,
    randomise: Annotated[bool, typer.Option("--randomise", help="with the standard randomisation, as "
                                                                "`pvae simulate --randomise` (files named "
                                                                "<dataset>_randomised_*.png)")] = False,
    out: Annotated[Path, typer.Option(help="folder for scene.png and strip.png")] = Path("docs"),
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Render one episode's first frame and a strip of its frames as PNG (no files recorded)."""
    from pipeline.sim.preview import write_grid, write_preview

    ws = workspace(ctx, params)
    ws.params()  # first: it declares the project's shapes, by which --objects tells how they are named
    overrides = _dataset_overrides(dataset, objects, None, None, None, None, None, None, None, objects_per_scene,
                                   randomise)
    config = ws.params(overrides)
    ds, name = config.dataset(dataset), f"{dataset}_randomised" if randomise else dataset
    paths = write_preview(name, ds, config.simulate, episode, frames, out)
    if grid:
        paths.append(write_grid(name, ds, config.simulate, grid, out))
    for path in paths:
        console.print(f"wrote {path}", highlight=False)


def _split(values: list[str] | None) -> list[str] | None:
    if not values:
        return None
    return [v.strip() for value in values for v in value.split(",") if v.strip()]


def _dataset_overrides(dataset, objects, named_by, arrangement, repetitions, seed, speeds, verbs, sides,
                       objects_per_scene=None, randomise=False) -> dict:
    key = f"datasets.{dataset}"
    overrides: dict = {}
    if randomise:  # every part of the scene over the standard ranges
        from pipeline.config import RandomiseConfig

        overrides[f"{key}.randomise"] = RandomiseConfig.standard().model_dump(mode="json")
    if objects:
        groups = [_split([group]) for group in objects]
        overrides[f"{key}.groups"] = groups
        if named_by is None:
            words = {w for g in groups for w in g}
            named_by = "both" if words and all(" " in w for w in words) else \
                "shape" if words and words <= set(language.SHAPES) else "colour"
    for field, value in {
        "named_by": named_by, "arrangements": _split(arrangement), "repetitions": repetitions, "seed": seed,
        "speeds": _split([speeds] if speeds else None), "verbs": _split([verbs] if verbs else None),
        "sides": _split([sides] if sides else None), "objects_per_scene": objects_per_scene,
    }.items():
        if value is not None:
            overrides[f"{key}.{field}"] = value
    return overrides


def register(app: typer.Typer) -> None:
    """Add the recording commands to the ``pvae`` app."""
    for command in (simulate, preview):
        app.command(rich_help_panel="Record")(command)

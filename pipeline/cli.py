"""The ``pvae`` command: every stage of the pipeline by hand."""

from __future__ import annotations

import errno
import os
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from pipeline import language
from pipeline.config import ConfigError, load_params
from pipeline.files import OutputLocked, output_lock
from pipeline.interrupts import INTERRUPTED
from pipeline.learn import cli as learn_cli
from pipeline.ui import console
from pipeline.ui import fail as _fail
from pipeline.ui import progress as _progress

app = typer.Typer(add_completion=False, no_args_is_help=True, help="PVAE pipeline: simulate, convert, learn, report.")

ParamsOption = Annotated[Path, typer.Option("--params", help="params file to read")]


@app.callback()
def _options(
    ctx: typer.Context,
    timing: Annotated[str | None, typer.Option("--timing", metavar="NAME",
                                               help="write this step's wall time to reports/timings/NAME.json")] = None,
) -> None:
    """PVAE pipeline: simulate, convert, learn, report."""
    if timing:
        from pipeline.timing import StepTimer

        ctx.call_on_close(StepTimer(timing).write)


def _split(values: list[str] | None) -> list[str] | None:
    if not values:
        return None
    return [v.strip() for value in values for v in value.split(",") if v.strip()]


@app.command()
def simulate(
    dataset: Annotated[str, typer.Argument(help="dataset name: one of params.yaml's datasets, or a new one with --objects")],
    objects: Annotated[list[str] | None, typer.Option("--objects", help="a group of objects, comma-separated (repeat for more groups), e.g. --objects red,green,blue")] = None,
    named_by: Annotated[str | None, typer.Option(help="name objects by 'colour' or 'shape' (inferred from --objects)")] = None,
    arrangement: Annotated[list[str] | None, typer.Option("--arrangement", help="record only this 'left+right' arrangement (repeatable)")] = None,
    repetitions: Annotated[int | None, typer.Option(help="recordings of each pattern")] = None,
    seed: Annotated[int | None, typer.Option(help="base seed of the dataset")] = None,
    speeds: Annotated[str | None, typer.Option(help="speeds to record, e.g. 'fast' or 'slow,fast'")] = None,
    verbs: Annotated[str | None, typer.Option(help="action types, e.g. 'push,pull'")] = None,
    sides: Annotated[str | None, typer.Option(help="target sides, e.g. 'left'")] = None,
    workers: Annotated[int, typer.Option(help="parallel processes (0 = one per CPU core)")] = 0,
    out: Annotated[Path | None, typer.Option(help="output folder (default data/raw/<dataset>)")] = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Record a dataset of MCAP episodes (resumes an interrupted run)."""
    from pipeline.sim.dataset import SimulationError, simulate_dataset

    overrides = _dataset_overrides(dataset, objects, named_by, arrangement, repetitions, seed, speeds, verbs, sides)
    try:
        if not objects:
            load_params(params).dataset(dataset)  # a clear error for an unknown dataset name
        config = load_params(params, overrides)
        ds = config.dataset(dataset)
    except ConfigError as err:
        raise _fail(str(err)) from None
    out = out or Path("data/raw") / dataset
    workers = workers or os.cpu_count() or 1
    start = time.perf_counter()
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[status]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                  console=console) as bar:
        task = bar.add_task(f"simulate {dataset}", total=None, status="")
        counts = {"frames": 0, "redraws": 0, "skipped": 0}

        def on_episode(summary: dict) -> None:
            counts["redraws"] += summary["redraws"]
            counts["skipped"] += summary["skipped"]
            counts["frames"] += 0 if summary["skipped"] else summary["num_frames"]
            rate = counts["frames"] / max(time.perf_counter() - start, 1e-9)
            bar.update(task, advance=1, status=f"{counts['redraws']} re-draws, {counts['skipped']} kept, {rate:.0f} recorded frames/s")

        from pipeline.sim.dataset import plan

        bar.update(task, total=len(plan(dataset, ds)))
        try:
            with output_lock(out):
                summary = simulate_dataset(dataset, ds, config.simulate, out, workers=workers, progress=on_episode)
        except SimulationError as err:
            raise _fail(str(err), code=1) from None
        except OutputLocked as err:
            raise _fail(str(err)) from None
    elapsed = time.perf_counter() - start
    console.print(
        f"{dataset}: {summary.recorded} episodes recorded, {summary.skipped} kept from an earlier run, "
        f"{summary.redraws} re-draws, {summary.frames} frames in {elapsed:.1f} s -> {summary.manifest}",
        highlight=False,
    )


@app.command()
def preview(
    dataset: Annotated[str, typer.Argument(help="a dataset of params.yaml")],
    episode: Annotated[int, typer.Option(help="episode index to show")] = 0,
    frames: Annotated[int, typer.Option(help="frames in the strip")] = 6,
    out: Annotated[Path, typer.Option(help="folder for scene.png and strip.png")] = Path("docs"),
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Render one episode's first frame and a strip of its frames as PNG (no files recorded)."""
    from pipeline.sim.preview import write_preview

    try:
        config = load_params(params)
        ds = config.dataset(dataset)
        paths = write_preview(dataset, ds, config.simulate, episode, frames, out)
    except (ConfigError, IndexError) as err:
        raise _fail(str(err)) from None
    for path in paths:
        console.print(f"wrote {path}", highlight=False)


@app.command()
def convert(
    dataset: Annotated[str, typer.Argument(help="dataset name (reads data/raw/<dataset>)")],
    raw: Annotated[Path | None, typer.Option(help="raw MCAP folder (default data/raw/<dataset>)")] = None,
    out: Annotated[Path | None, typer.Option(help="output folder (default data/lerobot/<dataset>)")] = None,
    workers: Annotated[int, typer.Option(help="processes reading and encoding episodes (0 = one per core)")] = 0,
    limit: Annotated[int | None, typer.Option(min=1, help="convert only the first N episodes")] = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Convert MCAP episodes to a LeRobot v3.0 Parquet dataset."""
    from pipeline.formats.convert import ConversionError, convert_dataset, load_manifest

    raw = raw or Path("data/raw") / dataset
    out = out or Path("data/lerobot") / dataset
    try:
        config = load_params(params)
        manifest = load_manifest(raw)
        total = sum(e["num_frames"] for e in manifest["episodes"][:limit])
        start = time.perf_counter()
        with output_lock(out), _progress() as bar:
            task = bar.add_task(f"convert {dataset}", total=total)
            summary = convert_dataset(raw, out, config.convert, workers=workers or os.cpu_count() or 1,
                                      limit=limit, progress=lambda n: bar.update(task, advance=n))
    except (ConfigError, ConversionError, OutputLocked) as err:
        raise _fail(str(err)) from None
    elapsed = time.perf_counter() - start
    console.print(f"{dataset}: {summary.episodes} episodes, {summary.frames} frames, {summary.data_files} data "
                  f"file(s) in {elapsed:.1f} s ({summary.frames / elapsed:.0f} frames/s) -> {summary.output}",
                  highlight=False)


@app.command()
def validate(
    path: Annotated[Path, typer.Argument(help="a converted dataset folder")],
    raw: Annotated[Path | None, typer.Option(help="its MCAP folder, every file read with its CRCs (default: the "
                                                "source in meta/pvae.json, manifest only)")] = None,
    limit: Annotated[int, typer.Option(min=1, help="stop after this many problems")] = 20,
) -> None:
    """Check a converted dataset against its MCAP manifest; exits 1 listing the first problems."""
    from pipeline.formats.validate import validate_dataset

    if not path.is_dir():
        raise _fail(f"{path}: no such dataset folder")
    problems = validate_dataset(path, raw, limit=limit)
    if problems:
        console.print(f"[bold red]{path}: {len(problems)} problem(s)[/]", highlight=False)
        for problem in problems:
            console.print(f"  - {problem}", highlight=False, markup=False, soft_wrap=True)
        raise typer.Exit(1)
    import json

    info = json.loads((path / "meta" / "info.json").read_text())
    console.print(f"{path}: valid ({info['total_episodes']} episodes, {info['total_frames']} frames)", highlight=False)


@app.command()
def publish(
    dataset: Annotated[str, typer.Argument(help="dataset name (data/lerobot/<dataset>) or a dataset folder")],
    repo_id: Annotated[str, typer.Option("--repo-id", help="Hub dataset repo, 'user/name'")],
    dry_run: Annotated[bool, typer.Option("--dry-run", help="only write the folder that would be uploaded")] = False,
    out: Annotated[Path | None, typer.Option(help="where to write that folder (default data/publish/<name>)")] = None,
    fmt: Annotated[str, typer.Option("--format", help="'parquet' (LeRobot files) or 'arrow' (save_to_disk)")] = "parquet",
    private: Annotated[bool, typer.Option(help="create the Hub repo as private")] = False,
) -> None:
    """Publish a converted dataset to the Hugging Face Hub with a dataset card."""
    from pipeline.formats.hub import PublishError, build_publish_folder, upload_folder

    root = Path(dataset) if Path(dataset).is_dir() else Path("data/lerobot") / dataset
    if fmt not in ("parquet", "arrow"):
        raise _fail(f"--format {fmt!r}: choose 'parquet' or 'arrow'")
    folder = out or Path("data/publish") / root.name
    try:
        with output_lock(folder):
            files = build_publish_folder(root, folder, repo_id, fmt)
        size = sum(f.stat().st_size for f in files) / 1e6
        console.print(f"{folder}: {len(files)} files, {size:.1f} MB (dataset card: {folder / 'README.md'})", highlight=False)
        if dry_run:
            for f in files:
                console.print(f"  {f.relative_to(folder)}", highlight=False)
            return
        with output_lock(folder):
            url = upload_folder(folder, repo_id, private=private)
    except (PublishError, OutputLocked) as err:
        raise _fail(str(err)) from None
    console.print(f"uploaded to {url}", highlight=False)


@app.command()
def view(
    dataset: Annotated[str, typer.Argument(help="dataset name, a converted dataset folder, or an .mcap episode file")],
    episode: Annotated[int, typer.Option(help="episode index")] = 0,
    source: Annotated[str, typer.Option(help="for a name: 'dataset' (data/lerobot) or 'raw' (data/raw MCAP)")] = "dataset",
    save: Annotated[Path | None, typer.Option(help="write an .rrd file instead of opening the viewer")] = None,
) -> None:
    """Show an episode in Rerun: camera, joint angles, the robot in 3D, objects, description."""
    from pipeline.formats.lerobot import DatasetReadError
    from pipeline.formats.mcap_episode import EpisodeFileError
    from pipeline.viz.rerun_view import from_dataset, from_mcap, record_episode

    if source not in ("dataset", "raw"):
        raise _fail(f"--source {source!r}: expected 'dataset' (data/lerobot) or 'raw' (data/raw MCAP)")
    path = Path(dataset)
    try:
        if path.suffix == ".mcap":
            shown = from_mcap(path)
        elif (path / "meta" / "info.json").exists():
            shown = from_dataset(path, episode)
        elif source == "raw":
            from pipeline.sim.dataset import episode_filename

            shown = from_mcap(Path("data/raw") / dataset / episode_filename(episode))
        elif (Path("data/lerobot") / dataset / "meta" / "info.json").exists():
            shown = from_dataset(Path("data/lerobot") / dataset, episode)
        else:
            raise _fail(f"{dataset}: not an .mcap file, a dataset folder, or a converted dataset in data/lerobot/")
        record_episode(shown, save=save, spawn=save is None)
    except typer.Exit:
        raise
    except (EpisodeFileError, DatasetReadError, IndexError) as err:
        raise _fail(str(err)) from None
    except FileNotFoundError as err:  # pyarrow's has no filename, only its message
        raise _fail(f"{err.filename}: not found" if err.filename else f"a file is missing: {err}") from None
    except RuntimeError as err:  # rerun could not start a viewer (no display)
        raise _fail(f"cannot open the Rerun viewer ({err}); use --save episode.rrd") from None
    if save:
        console.print(f"wrote {save} ({shown.num_frames} frames; open it with `rerun {save}`)", highlight=False)


@app.command("import-corpus")
def import_corpus_command(
    root: Annotated[Path, typer.Argument(help="the original corpus folder ({behavior,vision,language}_{train,test}/)")],
    name: Annotated[str, typer.Option(help="dataset name to import it as")] = "original",
    named_by: Annotated[str, typer.Option(help="'colour' or 'shape' (which vocabulary the files use)")] = "colour",
    out: Annotated[Path | None, typer.Option(help="dataset folder (default data/lerobot/<name>)")] = None,
    features: Annotated[Path | None, typer.Option(help="feature file (default data/features/<name>/original.parquet)")] = None,
    patterns: Annotated[Path | None, typer.Option(help="folder with actions.txt and arrangements.txt (default: the paper's)")] = None,
    fps: Annotated[int, typer.Option(min=1, help="frame rate to record in the dataset")] = 20,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Import the original study's text corpus into our dataset and feature formats."""
    from pipeline.formats.corpus import CorpusError, import_corpus

    if named_by not in ("colour", "shape"):
        raise _fail(f"--named-by {named_by!r}: choose 'colour' or 'shape'")
    out = out or Path("data/lerobot") / name
    features = features or Path("data/features") / name / "original.parquet"
    try:
        config = load_params(params)
        with output_lock(out), output_lock(features.with_suffix("")):
            summary = import_corpus(root, out, features, name, named_by, config.convert, fps=fps, patterns_dir=patterns)
    except (ConfigError, CorpusError, OutputLocked) as err:
        raise _fail(str(err)) from None
    console.print(f"{name}: {summary.episodes} episodes, {summary.frames} frames -> {out}, features -> {features}",
                  highlight=False)


cae_app = typer.Typer(no_args_is_help=True, help="Convolutional autoencoders: train, extract features.")
app.add_typer(cae_app, name="cae")
KindOption = Annotated[str, typer.Option(help="'regular' or 'channel-separated'")]


def _cae_paths(dataset: str, kind: str) -> dict[str, Path]:
    from pipeline.vision.cae import normalise_kind

    kind = normalise_kind(kind)
    report = Path("reports/cae") / dataset / kind
    return {"weights": Path("models/cae") / dataset / f"{kind}.safetensors", "curve": report / "loss.csv",
            "reconstructions": report / "reconstructions.png", "probe": report / "probe.json",
            "features": Path("data/features") / dataset / f"{kind}.parquet", "dataset": Path("data/lerobot") / dataset}


@cae_app.command("train")
def cae_train(
    dataset: Annotated[str, typer.Argument(help="converted dataset name (data/lerobot/<dataset>)")],
    kind: KindOption = "channel-separated",
    iterations: Annotated[int | None, typer.Option(min=1, help="override cae.iterations")] = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Train a CAE on a dataset's frames (weights in models/cae/<dataset>/<kind>.safetensors)."""
    from pipeline.vision.frames import FramesError
    from pipeline.vision.train import train_cae

    try:
        paths = _cae_paths(dataset, kind)
        config = load_params(params, {"cae.iterations": iterations} if iterations else None).cae
        if not (paths["dataset"] / "meta" / "info.json").exists():
            raise _fail(f"{paths['dataset']}: no converted dataset; run `pvae convert {dataset}` first")
        with output_lock(paths["weights"].with_suffix("")), _progress("steps", "loss") as bar:
            task = bar.add_task(f"cae {kind} on {dataset}", total=config.iterations, loss="-")
            result = train_cae(paths["dataset"], kind, config, paths["weights"], paths["curve"], paths["reconstructions"],
                               progress=lambda step, loss: bar.update(task, completed=step, loss=f"{loss:.4f}"))
    except (ConfigError, FramesError, ValueError, OutputLocked) as err:
        raise _fail(str(err)) from None
    console.print(f"{kind} CAE on {dataset}: loss {result.final_loss:.4f} after {config.iterations} steps on "
                  f"{result.frames} frames in {result.seconds:.0f} s -> {result.weights}", highlight=False)


@cae_app.command("extract")
def cae_extract(
    dataset: Annotated[str, typer.Argument(help="converted dataset name (data/lerobot/<dataset>)")],
    kind: KindOption = "channel-separated",
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Encode every frame into data/features/<dataset>/<kind>.parquet and run the object probe."""
    from pipeline.vision.extract import extract_features
    from pipeline.vision.frames import FramesError
    from pipeline.vision.probe import object_probe, write_probe

    try:
        paths = _cae_paths(dataset, kind)
        config = load_params(params).cae
        if not (paths["dataset"] / "meta" / "info.json").exists():
            raise _fail(f"{paths['dataset']}: no converted dataset; run `pvae convert {dataset}` first")
        import json

        total = json.loads((paths["dataset"] / "meta" / "info.json").read_text())["total_frames"]
        with output_lock(paths["features"].with_suffix("")), _progress() as bar:
            task = bar.add_task(f"extract {kind} features of {dataset}", total=total)
            table = extract_features(paths["dataset"], paths["weights"], paths["features"], config.extract_batch_size,
                                     config.threads, progress=lambda n: bar.update(task, advance=n))
        probe = object_probe(table, paths["dataset"])
        write_probe(probe, paths["probe"])
    except (ConfigError, FramesError, ValueError, FileNotFoundError, OutputLocked) as err:
        raise _fail(str(err)) from None
    console.print(f"{paths['features']}: {len(table.frame_index)} frames x {table.features.shape[1]} features; "
                  f"object probe left {probe['left_accuracy']:.3f}, right {probe['right_accuracy']:.3f} "
                  f"(chance {probe['left_chance']:.3f})", highlight=False)


def _dataset_overrides(dataset, objects, named_by, arrangement, repetitions, seed, speeds, verbs, sides) -> dict:
    key = f"datasets.{dataset}"
    overrides: dict = {}
    if objects:
        groups = [_split([group]) for group in objects]
        overrides[f"{key}.groups"] = groups
        if named_by is None:
            words = {w for g in groups for w in g}
            named_by = "shape" if words and words <= set(language.SHAPES) else "colour"
    for field, value in {
        "named_by": named_by, "arrangements": _split(arrangement), "repetitions": repetitions, "seed": seed,
        "speeds": _split([speeds] if speeds else None), "verbs": _split([verbs] if verbs else None),
        "sides": _split([sides] if sides else None),
    }.items():
        if value is not None:
            overrides[f"{key}.{field}"] = value
    return overrides


@app.command()
def report(params: ParamsOption = Path("params.yaml")) -> None:
    """Render reports/report.md and the self-contained reports/report.html: our tables and figures beside the paper's."""
    import yaml

    from pipeline.learn.data import DataError
    from pipeline.report.build import make_figures, write_report
    from pipeline.report.study import ReportError, load_study

    try:
        config = load_params(params)
        with output_lock(Path("reports/report")):
            text = params.read_text()
            study = load_study(yaml.safe_load(text), text)
            md, html = write_report(study, make_figures(config))
    except (ConfigError, ReportError, DataError, OutputLocked) as err:
        raise _fail(str(err)) from None
    console.print(f"wrote {md} and {html}", highlight=False)


@app.command()
def profile(
    name: Annotated[str, typer.Argument(help="a profile in profiles/, e.g. quick")],
    write: Annotated[Path | None, typer.Option("--write", help="write the merged params to this file instead")] = None,
    flags_only: Annotated[bool, typer.Option("--flags", help="print only the -S arguments")] = False,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Run the pipeline at another size: print the `dvc exp run -S ...` command of a profile."""
    import shlex

    import yaml

    from pipeline.files import atomic_text
    from pipeline.profiles import apply_profile, flags, load_profile

    try:
        result = apply_profile(params, name)  # validated against the params' schema
        overrides = load_profile(name)
    except ConfigError as err:
        raise _fail(str(err)) from None
    if write:
        atomic_text(write, yaml.safe_dump(result, sort_keys=False))
        console.print(f"wrote {write} (params + profile {name})", highlight=False)
        return
    arguments = " ".join(shlex.quote(a) for a in flags(overrides))
    typer.echo(arguments if flags_only else f"dvc exp run {arguments}")


learn_cli.register(app)


def run(args: list[str] | None = None) -> None:
    """Run one ``pvae`` command inside the command line's one error boundary.

    A user's mistake is reported by the command itself. What the operating system refuses (a full
    disk, a read-only or foreign folder), a worker process that died and Ctrl-C end here: one line
    naming the path and the cause, exit 2 (130 for Ctrl-C). Every writer has by then removed its
    temporary files (``pipeline.files``); finished outputs are never touched.
    """
    try:
        app(args=args)
    except SystemExit as done:
        if done.code == INTERRUPTED:  # typer turns Ctrl-C in a command into this exit
            console.print(INTERRUPTED_LINE, highlight=False)
        raise
    except KeyboardInterrupt:
        console.print(INTERRUPTED_LINE, highlight=False)
        sys.exit(INTERRUPTED)
    except OSError as err:
        _fail(os_error_line(err))
        sys.exit(2)
    except BrokenProcessPool as err:  # a RuntimeError: a worker was killed, or ran out of memory
        _fail(f"a worker process died (killed, or out of memory): {err}; finished outputs are kept, run the "
              "command again to go on")
        sys.exit(2)


INTERRUPTED_LINE = "interrupted: finished outputs are kept and no temporary file is left: run the command again to go on"
_CAUSES = {errno.ENOSPC: "no space left on the device", errno.EDQUOT: "disk quota exceeded",
           errno.EROFS: "the file system is read-only", errno.EACCES: "permission denied",
           errno.EPERM: "operation not permitted"}


def os_error_line(err: OSError) -> str:
    """One line for an operating-system error: the path (when known), the cause, what is kept."""
    cause = _CAUSES.get(err.errno) or err.strerror or str(err)  # pyarrow's carry both only in the message
    head = cause if err.filename is None else f"{err.filename}: {cause}"
    return f"{head}; finished outputs are kept and no temporary file is left"


def main() -> None:
    """Console-script entry point (see ``pipeline.__main__`` for the one installed as ``pvae``)."""
    run()


if __name__ == "__main__":
    main()

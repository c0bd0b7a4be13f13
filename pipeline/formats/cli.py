"""``pvae convert | validate | publish | import-corpus``: the LeRobot dataset, its checks and the Hub."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from pipeline import paths
from pipeline.config import ConfigError, load_params
from pipeline.files import OutputLocked, output_lock
from pipeline.ui import ParamsOption, console, fail, progress

if TYPE_CHECKING:
    from pipeline.config import ConvertConfig
    from pipeline.formats.lerobot import WriteSummary
    from pipeline.formats.shards import Shard


def convert(
    dataset: Annotated[str, typer.Argument(help="dataset name (reads data/raw/<dataset>)")],
    raw: Annotated[Path | None, typer.Option(help="raw MCAP folder (default data/raw/<dataset>)")] = None,
    out: Annotated[Path | None, typer.Option(help="output folder (default data/lerobot/<dataset>; with --shard, "
                                                "data/lerobot/<dataset>.shards/shard-KKKKK-of-NNNNN)")] = None,
    workers: Annotated[int, typer.Option(help="processes reading and encoding episodes (0 = one per core)")] = 0,
    limit: Annotated[int | None, typer.Option(min=1, help="convert only the first N episodes")] = None,
    engine: Annotated[str | None, typer.Option(help="'local' processes or 'ray' (default convert.engine)")] = None,
    address: Annotated[str | None, typer.Option(help="ray: the cluster to join (default convert.address)")] = None,
    shards: Annotated[int | None, typer.Option(min=0, help="slices converted apart, then merged (default "
                                                           "convert.shards)")] = None,
    shard: Annotated[str | None, typer.Option(help="only slice K/N, as a shard to merge later with "
                                                   "`pvae merge-shards` (one job of an array)")] = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Convert MCAP episodes to a LeRobot v3.0 Parquet dataset."""
    from pipeline.engines import EngineError
    from pipeline.formats.convert import ConversionError, load_manifest
    from pipeline.formats.lerobot import DatasetReadError
    from pipeline.formats.shards import Shard, ShardError, shards_folder

    raw = raw or paths.raw(dataset)
    overrides = {f"convert.{key}": value for key, value in (("engine", engine), ("address", address),
                                                            ("shards", shards)) if value is not None}
    try:
        config = load_params(params, overrides).convert
        listed = load_manifest(raw)["episodes"][:limit]
        one = Shard.parse(shard) if shard else None
        if one:
            one.episodes(len(listed))  # a shard past the last episode is refused before any work
        out = out or (paths.dataset(dataset) if one is None else shards_folder(paths.dataset(dataset)) / one.name)
        start = time.perf_counter()
        with output_lock(out):
            summary = _convert(raw, out, config, workers or os.cpu_count() or 1, limit, one, listed, dataset)
    except (ConfigError, ConversionError, ShardError, DatasetReadError, EngineError, OutputLocked) as err:
        raise fail(str(err)) from None
    elapsed = time.perf_counter() - start
    done = "kept: finished earlier with the same settings" if summary.kept else \
        f"in {elapsed:.1f} s ({summary.frames / elapsed:.0f} frames/s)"
    console.print(f"{dataset}: {summary.episodes} episodes, {summary.frames} frames, {summary.data_files} data "
                  f"file(s) {done} -> {summary.output}", highlight=False)


def _convert(raw: Path, out: Path, config: ConvertConfig, workers: int, limit: int | None, shard: Shard | None,
             listed: list[dict], dataset: str) -> WriteSummary:
    """One pass (one shard, or the whole dataset), or in shards on the engine, each with its progress bar;
    ``listed``: the manifest's entries of the episodes to convert."""
    from pipeline.config import EPISODES_PER_SHARD
    from pipeline.formats.convert import convert_dataset, convert_in_shards, convert_shard

    total = sum(e["num_frames"] for e in listed)
    count = config.shards or (0 if config.engine == "local" else -(-len(listed) // EPISODES_PER_SHARD))
    with progress() as bar:
        if shard is not None:  # a finished shard of the same settings is kept: an array job may run again
            task = bar.add_task(f"convert {dataset} shard {shard}", total=None)
            return convert_shard(raw, out, config, shard, limit, workers, lambda n: bar.update(task, advance=n))
        if count <= 1 and config.engine == "local":
            task = bar.add_task(f"convert {dataset}", total=total)
            return convert_dataset(raw, out, config, workers=workers, limit=limit,
                                   progress=lambda n: bar.update(task, advance=n))
        converted = bar.add_task(f"convert {dataset} in {count} shard(s) ({config.engine})", total=total)
        merged = bar.add_task(f"merge {dataset}", total=total, start=False)

        def on_merge(frames: int) -> None:
            bar.start_task(merged)  # the clock of the merge starts with it
            bar.update(merged, advance=frames)

        return convert_in_shards(raw, out, config, count, engine=config.engine, workers=workers,
                                 address=config.address, limit=limit,
                                 on_shard=lambda s: bar.update(converted, advance=s.frames), on_merge=on_merge)


def merge_shards_command(
    dataset: Annotated[str, typer.Argument(help="dataset name (merges data/lerobot/<dataset>.shards/shard-*)")],
    shards: Annotated[list[Path] | None, typer.Argument(help="the shard folders (default: every one in "
                                                             "data/lerobot/<dataset>.shards)")] = None,
    out: Annotated[Path | None, typer.Option(help="output folder (default data/lerobot/<dataset>)")] = None,
) -> None:
    """Merge the shards of one conversion (`pvae convert --shard K/N`) into its dataset."""
    from pipeline.formats.lerobot import DatasetReadError
    from pipeline.formats.shards import ShardError, check_shards, merge_shards, read_shard, shards_folder

    out = out or paths.dataset(dataset)
    folders = shards or sorted(p for p in shards_folder(out).glob("shard-*-of-*") if p.is_dir())  # not the locks
    if not folders:
        raise fail(f"{shards_folder(out)}: no shard folders; run `pvae convert {dataset} --shard K/N` first")
    start = time.perf_counter()
    try:
        total = sum(shard.info["total_frames"] for shard in check_shards([read_shard(f) for f in folders]))
        with output_lock(out), progress() as bar:
            task = bar.add_task(f"merge {dataset}", total=total)
            summary = merge_shards(folders, out, lambda n: bar.update(task, advance=n))
    except (ShardError, DatasetReadError, OutputLocked) as err:
        raise fail(str(err)) from None
    console.print(f"{dataset}: {len(folders)} shards merged: {summary.episodes} episodes, {summary.frames} frames, "
                  f"{summary.data_files} data file(s) in {time.perf_counter() - start:.1f} s -> {summary.output}",
                  highlight=False)


def validate(
    path: Annotated[Path, typer.Argument(help="a converted dataset folder")],
    raw: Annotated[Path | None, typer.Option(help="its MCAP folder, every file read with its CRCs (default: the "
                                                "source in meta/pvae.json, manifest only)")] = None,
    limit: Annotated[int, typer.Option(min=1, help="stop after this many problems")] = 20,
) -> None:
    """Check a converted dataset against its MCAP manifest; exits 1 listing the first problems."""
    from pipeline.formats.validate import validate_dataset

    if not path.is_dir():
        raise fail(f"{path}: no such dataset folder")
    problems = validate_dataset(path, raw, limit=limit)
    if problems:
        console.print(f"[bold red]{path}: {len(problems)} problem(s)[/]", highlight=False)
        for problem in problems:
            console.print(f"  - {problem}", highlight=False, markup=False, soft_wrap=True)
        raise typer.Exit(1)
    import json

    info = json.loads((path / "meta" / "info.json").read_text())
    console.print(f"{path}: valid ({info['total_episodes']} episodes, {info['total_frames']} frames)", highlight=False)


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

    root = Path(dataset) if Path(dataset).is_dir() else paths.dataset(dataset)
    if fmt not in ("parquet", "arrow"):
        raise fail(f"--format {fmt!r}: choose 'parquet' or 'arrow'")
    folder = out or paths.publish(root.name)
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
        raise fail(str(err)) from None
    console.print(f"uploaded to {url}", highlight=False)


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
        raise fail(f"--named-by {named_by!r}: choose 'colour' or 'shape'")
    out = out or paths.dataset(name)
    features = features or paths.features(name, "original")
    try:
        config = load_params(params)
        with output_lock(out), output_lock(features.with_suffix("")):
            summary = import_corpus(root, out, features, name, named_by, config.convert, fps=fps, patterns_dir=patterns)
    except (ConfigError, CorpusError, OutputLocked) as err:
        raise fail(str(err)) from None
    console.print(f"{name}: {summary.episodes} episodes, {summary.frames} frames -> {out}, features -> {features}",
                  highlight=False)


def register(app: typer.Typer) -> None:
    """Add the dataset commands to the ``pvae`` app."""
    for command in (convert, validate, publish):
        app.command(rich_help_panel="Dataset")(command)
    app.command("merge-shards", rich_help_panel="Dataset")(merge_shards_command)
    app.command("import-corpus", rich_help_panel="Dataset")(import_corpus_command)

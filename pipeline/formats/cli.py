"""``pvae convert | validate | publish | import-corpus``: the LeRobot dataset, its checks and the Hub."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Annotated

import typer

from pipeline.errors import UsageError
from pipeline.files import output_lock
from pipeline.outputs import DATASET, PUBLISH, claimed, resolved
from pipeline.ui import ParamsOption, console, nonempty, progress, tracker, workspace


def convert(
    ctx: typer.Context,
    dataset: Annotated[str, typer.Argument(help="dataset name (reads data/raw/<dataset>)")],
    raw: Annotated[Path | None, typer.Option(help="raw MCAP folder (default data/raw/<dataset>)")] = None,
    out: Annotated[Path | None, typer.Option(help="output folder (default data/lerobot/<dataset>; with --shard, "
                                                "data/lerobot/<dataset>.shards/shard-KKKKK-of-NNNNN)")] = None,
    workers: Annotated[int, typer.Option(min=0, help="processes reading and encoding episodes (0 = one per core)")] = 0,
    limit: Annotated[int | None, typer.Option(min=1, help="convert only the first N episodes")] = None,
    engine: Annotated[str | None, typer.Option(help="'local' processes or 'ray' (default convert.engine)")] = None,
    address: Annotated[str | None, typer.Option(help="ray: the cluster to join (default convert.address)")] = None,
    shards: Annotated[int | None, typer.Option(min=0, help="slices converted apart, then merged (default "
                                                           "convert.shards)")] = None,
    shard: Annotated[str | None, typer.Option(help="only slice K/N, as a shard to merge later with "
                                                   "`pvae merge-shards` (one job of an array)")] = None,
    video: Annotated[bool | None, typer.Option("--video/--no-video", help="the camera as AV1 video files "
                                               "(default convert.video)")] = None,
    params: ParamsOption = Path("params.yaml"),
) -> None:
    """Convert MCAP episodes to a LeRobot v3.0 Parquet dataset."""
    from pipeline.formats.convert import convert as convert_stage
    from pipeline.formats.convert import load_manifest
    from pipeline.formats.shards import Shard, shards_folder

    ws = workspace(ctx, params)
    raw = raw or ws.raw(dataset)
    overrides = {f"convert.{key}": nonempty(f"--{key}", value) for key, value in
                 (("engine", engine), ("address", address), ("shards", shards)) if value is not None}
    if video is not None:
        overrides["convert.video"] = video
    config = ws.params(overrides).convert
    listed = load_manifest(raw)["episodes"][:limit]
    one = Shard.parse(nonempty("--shard", shard)) if shard is not None else None
    if one:
        one.episodes(len(listed))  # a shard past the last episode is refused before any work
    out = out or (ws.dataset(dataset) if one is None else shards_folder(ws.dataset(dataset)) / one.name)
    start = time.perf_counter()
    with claimed(out, DATASET, inputs=[raw]) as real, progress() as bar:
        summary = convert_stage(raw, real, config, workers=workers or os.cpu_count() or 1, limit=limit, shard=one,
                                track=tracker(bar))
    elapsed = time.perf_counter() - start
    done = "kept: finished earlier with the same settings" if summary.kept else \
        f"in {elapsed:.1f} s ({summary.frames / elapsed:.0f} frames/s)"
    console.print(f"{dataset}: {summary.episodes} episodes, {summary.frames} frames, {summary.data_files} data "
                  f"file(s) {done} -> {summary.output}", highlight=False)


def merge_shards_command(
    ctx: typer.Context,
    dataset: Annotated[str, typer.Argument(help="dataset name (merges data/lerobot/<dataset>.shards/shard-*)")],
    shards: Annotated[list[Path] | None, typer.Argument(help="the shard folders (default: every one in "
                                                             "data/lerobot/<dataset>.shards)")] = None,
    out: Annotated[Path | None, typer.Option(help="output folder (default data/lerobot/<dataset>)")] = None,
) -> None:
    """Merge the shards of one conversion (`pvae convert --shard K/N`) into its dataset."""
    from pipeline.formats.shards import check_shards, merge_shards, read_shard, shards_folder

    out = out or workspace(ctx).dataset(dataset)
    folders = shards or sorted(p for p in shards_folder(out).glob("shard-*-of-*") if p.is_dir())  # not the locks
    if not folders:
        raise UsageError(f"{shards_folder(out)}: no shard folders; run `pvae convert {dataset} --shard K/N` first")
    start = time.perf_counter()
    total = sum(shard.info["total_frames"] for shard in check_shards([read_shard(f) for f in folders]))
    with claimed(out, DATASET, inputs=folders) as real, progress() as bar:
        summary = merge_shards(folders, real, tracker(bar)(f"merge {dataset}", total))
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
        raise UsageError(f"{path}: no such dataset folder")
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
    ctx: typer.Context,
    dataset: Annotated[str, typer.Argument(help="dataset name (data/lerobot/<dataset>) or a dataset folder")],
    repo_id: Annotated[str, typer.Option("--repo-id", help="Hub dataset repo, 'user/name'")],
    dry_run: Annotated[bool, typer.Option("--dry-run", help="only write the folder that would be uploaded")] = False,
    out: Annotated[Path | None, typer.Option(help="where to write that folder (default data/publish/<name>)")] = None,
    fmt: Annotated[str, typer.Option("--format", help="'parquet' (LeRobot files) or 'arrow' (save_to_disk)")] = "parquet",
    private: Annotated[bool, typer.Option(help="create the Hub repo as private")] = False,
) -> None:
    """Publish a converted dataset to the Hugging Face Hub with a dataset card."""
    from pipeline.formats.hub import build_publish_folder, upload_folder

    ws = workspace(ctx)
    root = Path(dataset) if Path(dataset).is_dir() else ws.dataset(dataset)
    if fmt not in ("parquet", "arrow"):
        raise UsageError(f"--format {fmt!r}: choose 'parquet' or 'arrow'")
    with claimed(out or ws.publish(root.name), PUBLISH, inputs=[root]) as folder:
        files = build_publish_folder(root, folder, repo_id, fmt)
    size = sum(f.stat().st_size for f in files) / 1e6
    console.print(f"{folder}: {len(files)} files, {size:.1f} MB (dataset card: {folder / 'README.md'})", highlight=False)
    if dry_run:
        for f in files:
            console.print(f"  {f.relative_to(folder)}", highlight=False)
        return
    with output_lock(folder):
        url = upload_folder(folder, repo_id, private=private)
    console.print(f"uploaded to {url}", highlight=False)


def import_corpus_command(
    ctx: typer.Context,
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
    from pipeline.formats.corpus import import_corpus

    if named_by not in ("colour", "shape"):
        raise UsageError(f"--named-by {named_by!r}: choose 'colour' or 'shape'")
    ws = workspace(ctx, params)
    features = resolved(features or ws.features(name, "original"))
    config = ws.params()
    with claimed(out or ws.dataset(name), DATASET, inputs=[root]) as out, output_lock(features.with_suffix("")):
        summary = import_corpus(root, out, features, name, named_by, config.convert, fps=fps, patterns_dir=patterns)
    console.print(f"{name}: {summary.episodes} episodes, {summary.frames} frames -> {out}, features -> {features}",
                  highlight=False)


def register(app: typer.Typer) -> None:
    """Add the dataset commands to the ``pvae`` app."""
    for command in (convert, validate, publish):
        app.command(rich_help_panel="Dataset")(command)
    app.command("merge-shards", rich_help_panel="Dataset")(merge_shards_command)
    app.command("import-corpus", rich_help_panel="Dataset")(import_corpus_command)

"""``pvae view``: an episode in Rerun."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.errors import UsageError
from pipeline.ui import console, workspace


def view(
    ctx: typer.Context,
    dataset: Annotated[str, typer.Argument(help="dataset name, a converted dataset folder, or an .mcap episode file")],
    episode: Annotated[int, typer.Option(help="episode index")] = 0,
    source: Annotated[str, typer.Option(help="for a name: 'dataset' (data/lerobot) or 'raw' (data/raw MCAP)")] = "dataset",
    save: Annotated[Path | None, typer.Option(help="write an .rrd file instead of opening the viewer")] = None,
) -> None:
    """Show an episode in Rerun: camera, joint angles, the robot in 3D, objects, description."""
    from pipeline.viz.rerun_view import from_dataset, from_mcap, record_episode

    if source not in ("dataset", "raw"):
        raise UsageError(f"--source {source!r}: expected 'dataset' (data/lerobot) or 'raw' (data/raw MCAP)")
    path = Path(dataset)
    if path.suffix == ".mcap":
        shown = from_mcap(path)
    elif (path / "meta" / "info.json").exists():
        shown = from_dataset(path, episode)
    elif source == "raw":
        from pipeline.sim.dataset import episode_filename

        shown = from_mcap(workspace(ctx).raw(dataset) / episode_filename(episode))
    elif (workspace(ctx).dataset(dataset) / "meta" / "info.json").exists():
        shown = from_dataset(workspace(ctx).dataset(dataset), episode)
    else:
        raise UsageError(f"{dataset}: not an .mcap file, a dataset folder, or a converted dataset in data/lerobot/")
    record_episode(shown, save=save, spawn=save is None)
    if save:
        console.print(f"wrote {save} ({shown.num_frames} frames; open it with `rerun {save}`)", highlight=False)


def register(app: typer.Typer) -> None:
    """Add the viewer command to the ``pvae`` app."""
    app.command(rich_help_panel="Dataset")(view)

"""What every ``pvae`` command shares: the console, clean errors and progress bars."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, TypeVar

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from pipeline.errors import UsageError

if TYPE_CHECKING:
    from pipeline.tracking import Tracker
    from pipeline.workspace import Workspace

T = TypeVar("T")
console = Console(stderr=True, soft_wrap=True)  # never break paths and keys across lines
ParamsOption = Annotated[Path, typer.Option("--params", help="params file to read")]


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print ``message`` as an error (no traceback) and return the exit to raise."""
    console.print(f"[bold red]error:[/] {escape(message)}", highlight=False)
    return typer.Exit(code)


def progress(unit: str = "frames", *fields: str) -> Progress:
    """A progress bar with a count of ``unit`` and optional ``{task.fields[...]}`` columns."""
    extra = [TextColumn(f"{name} {{task.fields[{name}]}}") for name in fields]
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn(unit),
                    *extra, TimeElapsedColumn(), TimeRemainingColumn(), console=console)


def workspace(ctx: typer.Context, params: Path | None = None) -> Workspace:
    """The workspace of the command being run (``pvae --study`` sets it), reading ``params`` if given."""
    from pipeline.workspace import Workspace

    found = ctx.find_object(Workspace) or Workspace()
    return found if params is None else found.with_params(params)


def tracker(bar: Progress) -> Tracker:
    """A :data:`pipeline.tracking.Tracker` that opens each task as a row of ``bar``."""

    def open_task(label: str, total: int | None) -> Callable[[int], None]:
        task = bar.add_task(label, total=total)
        return lambda n: bar.update(task, advance=n)

    return open_task


def nonempty(option: str, value: T) -> T:
    """``value`` of a command-line option, refused when it is an empty text or an empty list (``--speeds ""``,
    ``--speeds ,``): left out, an option means its default; given empty, it would mean every value."""
    if isinstance(value, str) and not value.replace(",", "").strip():
        raise UsageError(f"{option}: the value is empty; give one, or leave the option out for the default")
    return value

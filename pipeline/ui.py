"""What every ``pvae`` command shares: the console, clean errors and progress bars."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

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

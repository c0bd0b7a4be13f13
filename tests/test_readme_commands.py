"""Every `pvae ...` command the README and docs/ show parses as written: its sub-command, options and
arguments exist (the stages themselves are run by the other tests and by `dvc repro`)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import typer

from pipeline.cli import app

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def _commands() -> list[tuple[str, str]]:
    """(file, command line) of every line of a code block that runs ``pvae``."""
    found = []
    for path in DOCS:
        blocks = re.findall(r"```(?:bash|sh)?\n(.*?)```", path.read_text(), flags=re.S)
        for block in blocks:
            for line in block.replace("\\\n", " ").splitlines():  # continued lines joined
                line = line.split(" #", 1)[0].strip()
                if line.startswith("pvae "):
                    found.append((path.name, line))
    return found


def _parse(args: list[str]) -> None:
    command = typer.main.get_command(app)
    ctx = command.make_context("pvae", args)
    while hasattr(command, "resolve_command"):  # a group (typer's own click)
        rest = [*ctx._protected_args, *ctx.args]  # what the group left for its sub-command
        name, command, rest = command.resolve_command(ctx, rest)
        ctx = command.make_context(name, rest, parent=ctx)


def test_the_docs_show_pvae_commands():
    assert len(_commands()) >= 25


@pytest.mark.parametrize(("where", "line"), _commands())
def test_a_documented_command_parses_as_written(where, line):
    _parse(shlex.split(line)[1:])

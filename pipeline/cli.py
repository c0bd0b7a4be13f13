"""The ``pvae`` command: every stage of the pipeline by hand.

Each package owns its commands (``pipeline/<package>/cli.py``); this module assembles them into one
app, grouped by stage in ``pvae --help``, and is the command line's one error boundary (:func:`run`).
"""

from __future__ import annotations

import errno
import sys
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Annotated

import typer
from typer.core import TyperGroup

from pipeline.errors import PipelineError
from pipeline.formats import cli as formats_cli
from pipeline.interrupts import INTERRUPTED, TERMINATED, Terminated, terminated
from pipeline.learn import cli as learn_cli
from pipeline.report import cli as report_cli
from pipeline.sim import cli as sim_cli
from pipeline.ui import ParamsOption, console, fail
from pipeline.vision import cli as vision_cli
from pipeline.viz import cli as viz_cli

# click's UsageError (an option's value, a missing argument, an unknown command), found through typer's public
# BadParameter: typer may bring its own copy of click.
_USAGE_ERROR = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")


class _Boundary(TyperGroup):
    """The command line's one error boundary, inside the app itself: ``pvae``, ``python -m pipeline`` and a
    test's ``CliRunner`` all meet it. Every error a stage raises for its user (a :class:`PipelineError`),
    what the operating system refuses (a full disk, a read-only or foreign folder) and a worker process
    that died end here as one line naming the path and the cause, exit 2 (or the error's own code).
    Every writer has by then removed its temporary files (``pipeline.files``); finished outputs are never
    touched. Anything else is a bug, and keeps its traceback."""

    def invoke(self, ctx: typer.Context):
        try:
            return super().invoke(ctx)
        except PipelineError as err:  # a user's mistake, named by the stage that met it
            fail(str(err))
            ctx.exit(err.exit_code)
        except _USAGE_ERROR as err:  # a command's options, as click parsed them: one line, not a panel
            where = err.ctx.command_path if err.ctx else ctx.command_path
            fail(f"{err.format_message().rstrip('.')} (see `{where} --help`)")
            ctx.exit(err.exit_code)
        except OSError as err:
            fail(os_error_line(err))
            ctx.exit(2)
        except BrokenProcessPool as err:  # a RuntimeError: a worker was killed, or ran out of memory
            if terminated():  # SIGTERM reached the workers with the command: a termination, not a fault
                raise Terminated from None
            fail(f"a worker process died (killed, or out of memory): {err}; finished outputs are kept, run the "
                 "command again to go on")
            ctx.exit(2)


app = typer.Typer(cls=_Boundary, add_completion=False, no_args_is_help=True,
                  help="PVAE pipeline: simulate, convert, learn, report.")

@app.callback()
def _options(
    ctx: typer.Context,
    timing: Annotated[str | None, typer.Option("--timing", metavar="NAME",
                                               help="write this step's wall time to reports/timings/NAME.json")] = None,
    study: Annotated[str | None, typer.Option("--study", metavar="NAME",
                                              help="run the variant NAME of the study: the params with "
                                                   "profiles/NAME.yaml applied, models/ and reports/ under "
                                                   "studies/NAME/; data/ stays the project's, but for the CAE "
                                                   "features of a profile that sets cae (studies/NAME/data/)")] = None,
) -> None:
    """PVAE pipeline: simulate, convert, learn, report."""
    from pipeline.workspace import Workspace

    ctx.obj = Workspace.for_study(study) if study is not None else Workspace()
    if timing:
        from pipeline.timing import StepTimer

        ctx.call_on_close(StepTimer(timing, ctx.obj.reports).write)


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

    result = apply_profile(params, name)  # validated against the params' schema
    overrides = load_profile(name)
    if write:
        atomic_text(write, yaml.safe_dump(result, sort_keys=False))
        console.print(f"wrote {write} (params + profile {name})", highlight=False)
        return
    arguments = " ".join(shlex.quote(a) for a in flags(overrides))
    typer.echo(arguments if flags_only else f"dvc exp run {arguments}")


def init(
    folder: Annotated[Path, typer.Argument(help="the project's folder (made if needed)")] = Path("."),
) -> None:
    """Start a project of your own: write FOLDER/params.yaml, the study's settings with a comment on each."""
    from pipeline.starter import write_starter

    path = write_starter(folder)
    console.print(f"wrote {path}: every setting of the study, commented; add a dataset under datasets: and "
                  "`pvae simulate` it (docs/simulation.md, \"Make your own dataset\")", highlight=False)


app.command(rich_help_panel="Record")(init)
for stage in (sim_cli, formats_cli, viz_cli, vision_cli, learn_cli, report_cli):  # in the order of the study
    stage.register(app)
app.command(rich_help_panel="Report")(profile)


def run(args: list[str] | None = None) -> None:
    """Run one ``pvae`` command: the app's own error boundary (:class:`_Boundary`), and Ctrl-C and SIGTERM as
    one line each, exit 130 and 143, once every clean-up has run."""
    try:
        app(args=args)
    except SystemExit as done:
        if done.code == INTERRUPTED:  # typer turns Ctrl-C (and SIGTERM, a KeyboardInterrupt) into this exit
            _interrupted()
        raise
    except KeyboardInterrupt:
        _interrupted()


def _interrupted() -> None:
    """One line for Ctrl-C or SIGTERM, and the shell's exit code of each."""
    if terminated():
        console.print(TERMINATED_LINE, highlight=False)
        sys.exit(TERMINATED)
    console.print(INTERRUPTED_LINE, highlight=False)
    sys.exit(INTERRUPTED)


TERMINATED_LINE = "terminated (SIGTERM): finished outputs are kept and no temporary file is left: run the command again to go on"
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

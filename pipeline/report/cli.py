"""``pvae report``: the report of the whole study."""

from __future__ import annotations

from pathlib import Path

import typer

from pipeline import paths
from pipeline.config import ConfigError, load_params
from pipeline.files import OutputLocked, output_lock
from pipeline.ui import ParamsOption, console, fail


def report(params: ParamsOption = Path("params.yaml")) -> None:
    """Render reports/report.md and the self-contained reports/report.html: our tables and figures beside the paper's."""
    import yaml

    from pipeline.learn.data import DataError
    from pipeline.report.build import make_figures, present_data, present_settings, write_report
    from pipeline.report.study import ReportError, check_settings, load_study

    try:
        config = load_params(params)
        with output_lock(paths.REPORTS / "report"):
            text = params.read_text()
            study = load_study(yaml.safe_load(text), text)
            check_settings(study, config, params)
            for name, why in {**study.left_out, **study.corpus_left_out}.items():
                console.print(f"[yellow]left out of the report[/]: {name}: {why}")
            study.present_data = present_data(config, {r["experiment"] for r in study.selection.values()})
            study.present_settings = present_settings(config, study.selection)
            md, html = write_report(study, make_figures(config))
    except (ConfigError, ReportError, DataError, OutputLocked) as err:
        raise fail(str(err)) from None
    console.print(f"wrote {md} and {html}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add the report command to the ``pvae`` app."""
    app.command(rich_help_panel="Report")(report)

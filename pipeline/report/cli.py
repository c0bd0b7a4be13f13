"""``pvae report``: the report of the whole study."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline import numerics
from pipeline.files import atomic_text, output_lock
from pipeline.ui import ParamsOption, console, workspace


def report(ctx: typer.Context, params: ParamsOption = Path("params.yaml")) -> None:
    """Render reports/report.md and the self-contained reports/report.html: our tables and figures beside the paper's."""
    import yaml

    ws = workspace(ctx, params)
    config = ws.params()
    numerics.apply(config.numerics)  # before torch loads: Figure 4 runs a model (the imports below load torch)

    from pipeline import kernels
    from pipeline.report.build import make_figures, present_data, present_settings, write_report
    from pipeline.report.study import check_settings, load_study
    from pipeline.threads import set_threads

    set_threads(config.train.threads)
    kernels.install_products()
    with output_lock(ws.reports / "report"):
        text = params.read_text()
        study = load_study(yaml.safe_load(text), text, reports=ws.reports)
        check_settings(study, config, params)
        for name, why in {**study.left_out, **study.corpus_left_out}.items():
            console.print(f"[yellow]left out of the report[/]: {name}: {why}")
        study.present_data = present_data(config, {r["experiment"] for r in study.selection.values()}, ws.data,
                                          ws.features_data)
        study.present_settings = present_settings(config, study.selection)
        md, html = write_report(study, make_figures(config, ws, study), ws.reports)
    console.print(f"wrote {md} and {html}", highlight=False)


def summary(ctx: typer.Context, params: ParamsOption = Path("params.yaml"),
            check: Annotated[bool, typer.Option("--check", help="change nothing; exit 1 where a document's "
                                                "results differ from the results in reports/")] = False) -> None:
    """Write the study's headline results, rendered from reports/ (no data needed), into the README and the docs
    that carry the results markers, so their figures are never typed by hand."""
    import yaml

    from pipeline.report import summary as results
    from pipeline.report.study import check_settings, load_study

    ws = workspace(ctx, params)
    text = params.read_text()
    study = load_study(yaml.safe_load(text), text, reports=ws.reports, data=False)
    check_settings(study, ws.params(), params)
    block, stale = results.render(study), []
    for document in results.documents(Path(".")):
        if results.written(document.read_text()) == block:
            continue
        stale.append(document)
        if not check:
            atomic_text(document, results.splice(document.read_text(), block, str(document)))
            console.print(f"wrote the results into {document}", highlight=False)
    if check and stale:
        console.print(f"[red]error[/]: {', '.join(map(str, stale))}: the results differ from reports/; run "
                      "`pvae summary`", highlight=False)
        raise typer.Exit(1)


def scenes_report() -> None:
    """Render the scaling experiment's table into reports/scenes.md, from params.yaml and reports/ of this folder
    (scenes/, where scenes/dvc.yaml runs it; the main report's section is the same text)."""
    from pipeline.report.scenes import write_table

    console.print(f"wrote {write_table()}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add the report commands to the ``pvae`` app."""
    app.command(rich_help_panel="Report")(report)
    app.command(rich_help_panel="Report")(summary)
    app.command("scenes-report", rich_help_panel="Report")(scenes_report)

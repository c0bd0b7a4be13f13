"""The closed loop's tables: success by description kind, and the robustness curve in shifted scenes.

``pvae execute`` labels closed-loop outcomes by kind and shift (:func:`pipeline.learn.execute.closed_loop_label`);
these read the labels back from each experiment's ``reports/execution/<exp>.json``.
"""

from __future__ import annotations

from pipeline.learn.execute import parse_closed_loop_label
from pipeline.learn.variants import KINDS, TITLES
from pipeline.report import paper
from pipeline.report.study import Study
from pipeline.report.tables import markdown_table, method_order, success

Shift = tuple[float, float]  # every object moved (m), turned (degrees)


def by_kind(summary: dict) -> dict[str, dict]:
    """A method's closed-loop cells in unshifted scenes, by description kind."""
    cells = {}
    for label, cell in summary.items():
        parsed = parse_closed_loop_label(label)
        if parsed and not any(parsed[1]):
            cells[parsed[0]] = cell
    return cells


def by_shift(summary: dict) -> dict[Shift, dict]:
    """A method's closed-loop cells of standard descriptions, by shift (0, 0 first: the unshifted scenes)."""
    cells = {}
    for label, cell in summary.items():
        parsed = parse_closed_loop_label(label)
        if parsed and parsed[0] == "standard":
            cells[parsed[1]] = cell
    return dict(sorted(cells.items()))


def kinds_table(study: Study) -> str:
    """Closed-loop success per experiment, method and description kind (the kinds a method cannot read: –)."""
    found = {kind for result in study.execution.values() for entry in result["methods"].values()
             for kind in by_kind(entry["summary"])}
    kinds = [k for k in KINDS if k in found]
    rows = []
    for experiment, result in study.execution.items():
        for method in method_order(study, experiment, result):
            cells = by_kind(result["methods"][method]["summary"])
            if cells:
                rows.append([paper.EXPERIMENT_TITLES.get(experiment, experiment), paper.METHOD_TITLES.get(method, method),
                             *(success(cells.get(k)) for k in kinds)])
    return markdown_table(["experiment", "method", *(TITLES.get(k, k) for k in kinds)], rows) if rows else ""


def curves(study: Study) -> dict[str, dict[str, dict[Shift, dict]]]:
    """experiment -> method -> shift -> cell, for the experiments whose runs drove shifted scenes."""
    out: dict[str, dict[str, dict[Shift, dict]]] = {}
    for experiment, result in study.execution.items():
        for method in method_order(study, experiment, result):
            points = by_shift(result["methods"][method]["summary"])
            if len(points) > 1:
                out.setdefault(experiment, {})[method] = points
    return out


def robustness_table(study: Study) -> str:
    """Closed-loop success (standard descriptions) as the scenes shift beyond the training jitter."""
    rows, shifts = [], []
    for experiment, methods in curves(study).items():
        shifts = sorted({s for points in methods.values() for s in points})
        for method, points in methods.items():
            rows.append([paper.EXPERIMENT_TITLES.get(experiment, experiment), paper.METHOD_TITLES.get(method, method),
                         *(success(points.get(s)) for s in shifts)])
    if not rows:
        return ""
    return markdown_table(["experiment", "method", *(shift_title(s) for s in shifts)], rows)


def shift_title(shift: Shift) -> str:
    return "as trained (no shift)" if not any(shift) else f"{100 * shift[0]:g} cm, {shift[1]:g}°"

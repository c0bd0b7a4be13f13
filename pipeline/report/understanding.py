"""The free-form benchmark and the right to refuse: ``pvae understand``'s records as the report's tables.

Each run's record (reports/understanding/<exp>.json) holds its refusal rule, chosen on validation
commands, the share of the benchmark's positives it got right and refused per kind of variation, the
share of its negatives it refused per reason, and the trade-off over thresholds of its measure. The
tables give the mean over the folds of each method.
"""

from __future__ import annotations

import numpy as np

from pipeline.learn.freeform import NEGATIVE_REASONS, POSITIVE_KINDS
from pipeline.report import paper
from pipeline.report.study import Study
from pipeline.report.tables import markdown_table, method_order

TITLES = {"colour_shape": "colour and shape"}  # the others: their name, spaced


def runs(study: Study) -> list[tuple[str, str, list[dict]]]:
    """(experiment, method, its folds' records), in the report's order: the main study's experiments, then the
    other configurations' ('exp2 (paper)'), but those the report leaves out (trained with other settings)."""
    out = []
    for label, record in study.understanding.items():
        if record.get("study") in study.left_out:
            continue
        for method in method_order(study, label.split(" ")[0], record):
            out.append((label, method, list(record["methods"][method]["folds"].values())))
    return out


def _mean(folds: list[dict], part: str, key: str, value: str) -> float:
    return float(np.mean([f[part][key][value] for f in folds if key in f[part]]))


def _title(name: str) -> str:
    return TITLES.get(name, name.replace("_", " "))


def _pct(value: float) -> str:
    return f"{100 * value:.1f} %"


def shares(folds: list[dict]) -> tuple[float, float, float]:
    """(positives right, positives refused, negatives refused): means over the kinds, reasons and folds."""
    return (float(np.mean([_mean(folds, "positives", k, "right") for k in folds[0]["positives"]])),
            float(np.mean([_mean(folds, "positives", k, "refused") for k in folds[0]["positives"]])),
            float(np.mean([_mean(folds, "negatives", k, "refused") for k in folds[0]["negatives"]])))


def overview_table(study: Study) -> str:
    """Per experiment and method: the rule, the positives right, the wrong refusals and the negatives refused."""
    rows = []
    for experiment, method, folds in runs(study):
        rules = sorted({f["rule"]["measure"] for f in folds})
        balanced = np.mean([f["rule"]["validation_balanced_accuracy"] for f in folds])
        rows.append([paper.EXPERIMENT_TITLES.get(experiment, experiment), paper.METHOD_TITLES.get(method, method),
                     f"{' / '.join(rules)} ({balanced:.3f})", *(_pct(v) for v in shares(folds))])
    headers = ["experiment", "method", "refuses by (validation balanced accuracy)", "positives right",
               "positives refused (wrongly)", "negatives refused"]
    return markdown_table(headers, rows) if rows else ""


def kinds_table(study: Study, experiment: str = "exp2") -> str:
    """One experiment's positives right per kind of variation and negatives refused per reason (its other
    configurations' columns after the main study's)."""
    found = [(e, m, folds) for e, m, folds in runs(study) if e.split(" ")[0] == experiment]
    if not found:
        return ""
    headers = ["", *(paper.METHOD_TITLES.get(m, m) + e[len(experiment):] for e, m, _ in found)]
    found = [(m, folds) for _, m, folds in found]
    rows = [[f"right: {_title(k)}", *(_pct(_mean(f, "positives", k, "right")) for _, f in found)]
            for k in POSITIVE_KINDS if k in found[0][1][0]["positives"]]
    rows += [[f"refused: {_title(k)}", *(_pct(_mean(f, "negatives", k, "refused")) for _, f in found)]
             for k in NEGATIVE_REASONS if k in found[0][1][0]["negatives"]]
    return markdown_table(headers, rows)


def curves(study: Study) -> dict[str, dict[str, dict]]:
    """experiment -> method -> fold 0's trade-off curve and its chosen point (negatives refused, positives right)."""
    out: dict[str, dict[str, dict]] = {}
    for experiment, method, folds in runs(study):
        first = folds[0]
        if first.get("curve"):
            chosen = (np.mean([v["refused"] for v in first["negatives"].values()]),
                      np.mean([v["right"] for v in first["positives"].values()]))
            out.setdefault(experiment, {})[method] = {"curve": first["curve"], "chosen": chosen,
                                                      "measure": first["rule"]["measure"]}
    return out

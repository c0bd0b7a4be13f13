"""The study's headline results in a few lines: the top of the report and, between its markers, the README.

Rendered from the results the stages wrote (reports/metrics, reports/execution, the studies' and the corpus's
metrics, the timings), never from data or models, so a checkout without data/ renders the same text and the
README's figures can be held to it (``pvae summary --check``).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from pipeline.report import paper
from pipeline.report.study import EXPERIMENTS_1, ReportError, Study, cae_draws
from pipeline.report.tables import fold_cae_pairs, markdown_table, our_runs, pct, published_accuracy, spread

BEGIN = "<!-- results: written by `pvae summary` from reports/; do not edit by hand -->"
END = "<!-- end of results -->"
BLOCK = re.compile(re.escape(BEGIN) + r"\n.*?" + re.escape(END), re.DOTALL)
BASELINES = ("pvae-regular", "prae-regular", "prae-cs")


def render(study: Study) -> str:
    """The headline results as Markdown (no trailing newline)."""
    parts = [_scope(study), _table3(study), _language(study), _paired(study), _fold_cae(study), _exp2(study),
             _executed(study), _shifted(study), _understood(study), _corpus(study)]
    return "\n\n".join(p for p in parts if p)


def _scope(study: Study) -> str:
    draws = cae_draws(study)
    runs = f"folds × replicates ({draws} CAE draws, each with models of its own seed): the main study's and " + \
        ", ".join(f"`{s}`" for s in study.replicates) if study.replicates else \
        "the folds of the main study's one seed and one CAE draw"
    names = [*study.left_out, *study.corpus_left_out]
    left = ("Left out, trained with other settings than the params give now (the report says which): "
            + ", ".join(f"`{n}`" for n in names)) if names else ""
    total = sum(t["seconds"] for t in study.timings) / 60
    machine = f"{study.timings[0].get('cores')} cores, {study.timings[0].get('cpu')}" if study.timings else "?"
    return (f"Test accuracy, mean ± std over runs ({runs}; the number of runs in brackets), beside the paper's "
            f"number. `numerics: {study.numerics}`; the stages of `dvc repro` took {total:.1f} minutes on {machine}."
            + (f" {left}." if left else ""))


def _table3(study: Study) -> str:
    rows = []
    for method in paper.EXPERIMENT1_METHODS:
        runs = {e: list(our_runs(study, e, method).values()) for e in EXPERIMENTS_1}
        published = paper.TABLE3.get(method)
        if published is None and not any(runs.values()):
            continue
        row = [paper.METHOD_TITLES[method]]
        for experiment in EXPERIMENTS_1:
            row += [spread(runs[experiment]), pct(*published[experiment]["test"]) if published else "–"]
        rows.append(row)
    headers = ["action→language"] + [h for e in EXPERIMENTS_1 for h in (f"{e} ours", f"{e} paper")]
    return markdown_table(headers, rows)


def _language(study: Study) -> str:
    """Language→language on Experiments 1a–1c (the paper gives none): where a model's language side collapsed."""
    cells = []
    for method in paper.EXPERIMENT1_METHODS:
        runs = [np.mean(list(our_runs(study, e, method, "test", "language_to_language").values()) or [np.nan])
                for e in EXPERIMENTS_1]
        if not np.isnan(runs).all():
            cells.append(f"{paper.METHOD_TITLES[method]} " + " / ".join(f"{r:.2f}" for r in runs) + " %")
    return ("Test language→language (a description through the language side alone) on exp1a / 1b / 1c: "
            + "; ".join(cells) + ".") if cells else ""


def _paired(study: Study) -> str:
    """Wins – ties – losses of PVAE + channel-separated CAE against each baseline, over the paired test runs."""
    parts = []
    for method in BASELINES:
        counts = []
        for experiment in EXPERIMENTS_1:
            mine, theirs = our_runs(study, experiment, "pvae-cs"), our_runs(study, experiment, method)
            d = np.array([mine[k] - theirs[k] for k in sorted(set(mine) & set(theirs))])
            if d.size:
                counts.append(f"{experiment} {(d > 0).sum()}–{(d == 0).sum()}–{(d < 0).sum()}")
        if counts:
            parts.append(f"against {paper.METHOD_TITLES[method]} " + ", ".join(counts))
    if not parts:
        return ""
    return ("Paired over the same test folds and replicates, PVAE + channel-separated CAE wins – ties – loses "
            + "; ".join(parts) + " (the report's paired table gives the Wilcoxon tests).")


def _fold_cae(study: Study) -> str:
    """The ablation of CAEs without test frames, in one sentence (where studies/dvc.yaml has run it)."""
    pairs = {fold: pair for fold, pair in fold_cae_pairs(study).items() if pair[0] is not None}
    if not pairs:
        return ""
    shared, own = (np.array([pair[i] for pair in pairs.values()]) for i in (0, 1))
    d = own - shared
    return (f"With each fold's own CAE, never shown a frame of that fold's test patterns, "
            f"{paper.METHOD_TITLES.get(study.fold_cae.against, study.fold_cae.against)} scores {own.mean():.2f} % "
            f"test action→language on {study.fold_cae.experiment} against {shared.mean():.2f} % on the CAE trained "
            f"on every episode ({len(pairs)} folds, {d.mean():+.2f} points; wins – ties – losses "
            f"{(d > 0).sum()}–{(d == 0).sum()}–{(d < 0).sum()}).")


def _exp2(study: Study) -> str:
    rows = []
    for method, published in paper.TABLE4.items():
        row = [paper.METHOD_TITLES[method]]
        for direction in ("action_to_language", "language_to_language"):
            row += [spread(list(our_runs(study, "exp2", method, "test", direction).values())),
                    pct(published[direction][0])]
        rows.append(row)
    kinds = {k: np.mean(list(our_runs(study, "exp2", "pvae-bert-cs", "test", "language_to_language", k).values()))
             for k in paper.TABLE5 if our_runs(study, "exp2", "pvae-bert-cs", "test", "language_to_language", k)}
    table = markdown_table(["Experiment 2 (paper split)", "action→language ours", "paper",
                            "language→language ours", "paper"], rows)
    if not kinds:
        return table
    low, high = min(kinds, key=kinds.get), max(kinds, key=kinds.get)
    return (table + f"\n\nPVAE-BERT language→language on the {len(kinds)} kinds of description of Table 5: "
            f"{kinds[low]:.2f} % ({low.replace('_', ' ')}) to {kinds[high]:.2f} % ({high.replace('_', ' ')}); "
            f"paper {min(paper.TABLE5.values()):.2f}–{max(paper.TABLE5.values()):.2f} %.")


def _executed(study: Study) -> str:
    """Language→action executed in the simulator under both protocols: the range over experiments, per method."""
    ceiling = [100 * result["recorded"]["success"] for result in study.execution.values()]
    lines = []
    for protocol, title in (("closed_loop", "driving the arm in closed loop from its own camera, in fresh scenes"),
                            ("closed_loop:other_command", "driving the same scenes commanded with another action's "
                                                          "words, judged as the scene's own (the floor of a motion "
                                                          "that ignores the command)"),
                            ("first_frame", "fed the scene's first frame alone, for the steps of the speed it "
                                            "decodes itself"),
                            ("standard", "fed the recorded episode's frames at every step, a replay (a ceiling, "
                                         "not a test of understanding)")):
        by_method: dict[str, list[float]] = {}
        for result in study.execution.values():
            for method, entry in result["methods"].items():
                if protocol in entry["summary"]:
                    by_method.setdefault(method, []).append(100 * entry["summary"][protocol]["success_mean"])
        if by_method:
            cells = [f"{paper.METHOD_TITLES[m]} {_range(by_method[m])}" for m in paper.METHOD_TITLES if m in by_method]
            lines.append(f"{title}: " + "; ".join(cells))
    if not lines:
        return ""
    return ("Language→action executed in the simulator (standard descriptions; the share of motions that moved "
            "the named object the named way, over the experiments), the decoder " + "; the decoder ".join(lines)
            + f". The recorded motions: {_range(ceiling)}.")


def _shifted(study: Study) -> str:
    """The closed loop's robustness curve in one sentence: success as trained and at the largest shift."""
    from pipeline.report.closed_loop import curves, shift_title

    cells = []
    for experiment, methods in curves(study).items():
        for method, points in methods.items():
            shifts = list(points)  # the unshifted scenes first
            start, end = points[shifts[0]], points[shifts[-1]]
            cells.append(f"{paper.METHOD_TITLES.get(method, method)} on {experiment} "
                         f"{100 * start['success_mean']:.1f} → {100 * end['success_mean']:.1f} %")
            largest = shift_title(shifts[-1])
    if not cells:
        return ""
    return (f"In closed loop with every object moved and turned beyond the training jitter (up to {largest}), "
            "success as trained → at the largest shift: " + "; ".join(cells) + ".")


def _understood(study: Study) -> str:
    """The free-form benchmark in one sentence: per method of Experiment 2, right, wrongly refused, refused."""
    from pipeline.report.understanding import runs, shares

    cells = [f"{paper.METHOD_TITLES.get(m, m)}{e[len('exp2'):]} right {100 * right:.1f} %, wrongly refused "
             f"{100 * wrong:.1f} %, negatives refused {100 * refused:.1f} %"
             for e, m, folds in runs(study) if e.split(" ")[0] == "exp2" for right, wrong, refused in [shares(folds)]]
    if not cells:
        return ""
    return ("On the project's free-form benchmark (Experiment 2's test scenes; commands in words no training or "
            "selection saw, and commands to refuse), with the refusal rule chosen on validation commands: "
            + "; ".join(cells) + ".")


def _range(values: list[float]) -> str:
    low, high = f"{min(values):.1f}", f"{max(values):.1f}"
    return f"{low} %" if low == high else f"{low}–{high} %"


def _corpus(study: Study) -> str:
    cells = []
    for experiment, metrics in study.corpus.items():
        theirs_experiment, same = paper.CORPUS.get(experiment, ("", {}))
        for method, entry in metrics.get("methods", {}).items():
            a2l = entry["summary"]["test"]["action_to_language"]
            ours = pct(100 * a2l["accuracy_mean"], 100 * a2l["accuracy_std"])
            theirs = published_accuracy(theirs_experiment, same.get(method)).get("action_to_language")
            cells.append(f"{paper.METHOD_TITLES.get(method, method)} on {paper.EXPERIMENT_TITLES.get(experiment)} "
                         f"{ours}" + (f" (paper {theirs:.2f} %)" if theirs is not None else ""))
    if not cells:
        return ""
    return "On the authors' released recordings and features (`dvc repro corpus/dvc.yaml`), test action→language: " \
        + "; ".join(cells) + "."


def splice(text: str, block: str, name: str) -> str:
    """``text`` with the part between the markers replaced by ``block``; a :class:`ReportError` naming ``name``
    where the markers are missing."""
    if not BLOCK.search(text):
        raise ReportError(f"{name}: no results markers (a line {BEGIN!r}, then one {END!r})")
    return BLOCK.sub(lambda _: f"{BEGIN}\n{block}\n{END}", text, count=1)


def written(text: str) -> str | None:
    """The results block a document holds now (None: it has no markers)."""
    found = BLOCK.search(text)
    return found.group(0)[len(BEGIN) + 1:-len(END) - 1] if found else None


def documents(root: Path) -> list[Path]:
    """The user-facing documents that carry the results block."""
    return [p for p in [root / "README.md", *sorted((root / "docs").glob("*.md"))] if p.exists() and BEGIN in p.read_text()]

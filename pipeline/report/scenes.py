"""The scaling experiment's table (scenes/dvc.yaml): each row length, randomisation off and on.

It reads what ``dvc repro scenes/dvc.yaml`` wrote under ``scenes/reports`` and the settings of
``scenes/params.yaml``; where that pipeline has not run, it says how to run it. The main report's section
"Scenes beyond the paper" and ``scenes/reports/scenes.md`` (``pvae scenes-report``, that pipeline's last stage)
are the same text.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from pipeline import paths
from pipeline.report.paper import METHOD_TITLES

SCENES = Path("scenes")  # the pipeline's folder: its params.yaml, and data/, models/, reports/ below it
RUN = "dvc repro scenes/dvc.yaml"


@dataclass
class SceneRow:
    """One experiment of the scaling study: its row, whether randomised, and what its stages measured."""

    experiment: str
    objects: int
    randomised: bool
    episodes: int
    results: dict = field(default_factory=dict)  # reports/results/<exp>.json (evaluate)
    execution: dict = field(default_factory=dict)  # reports/results/<exp>-execution.json (execute)


def scene_rows(folder: Path = SCENES) -> list[SceneRow]:
    """Every experiment of ``folder``'s params.yaml (the scaling experiment's folder) with what its stages wrote
    under ``folder``/reports (empty where there is no such params file)."""
    from pipeline.config import load_params
    from pipeline.sim.dataset import plan

    params_file = folder / "params.yaml"
    if not params_file.exists():
        return []
    params = load_params(params_file)
    reports = folder / paths.REPORTS
    rows = []
    for name, experiment in params.experiments.items():
        dataset = params.dataset(experiment.dataset)
        rows.append(SceneRow(name, dataset.objects_per_scene, dataset.randomise is not None,
                             len(plan(experiment.dataset, dataset)), _read(paths.results(name, reports)),
                             _read(paths.execution_results(name, reports))))
    return rows


def render(rows: list[SceneRow]) -> str:
    """The section's text: the table where the pipeline ran, else how to run it."""
    if not rows:
        return "Not part of this checkout (no scenes/params.yaml)."
    done = [row for row in rows if row.results]
    if not done:
        return f"Not run in this checkout: `{RUN}`, then `dvc repro -f -s report`."
    methods = list(dict.fromkeys(m for row in done for m in row.results))
    lines = [
        "PRAE and PVAE on the channel-separated CAE's features as the row on the table grows, with domain "
        "randomisation off and on (`scenes/params.yaml`: four colours, the three verbs on every position, FAST, "
        "two recordings of each pattern, 2-fold cross-validation over patterns; budgets smaller than the study's, "
        "the same for every row and method). Test folds, mean ± std over the folds. *Executed*: the motion "
        "generated from the command and the scene's first frame alone, run in the recorded scene; *closed loop*: "
        "the run drives the arm from the live camera in a fresh scene; *floor*: the same closed-loop scenes "
        "commanded with another action's words, judged as their own (a motion that ignores the command reaches "
        "it). *Recorded*: the recorded motions replayed, the check's ceiling.",
        "",
        "| objects | randomised | episodes | method | action→language | language→language | executed | "
        "closed loop | floor | recorded |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in done:
        for method in methods:
            result, executed = row.results.get(method, {}), row.execution.get(method, {})
            lines.append(f"| {row.objects} | {'yes' if row.randomised else 'no'} | {row.episodes} | "
                         f"{METHOD_TITLES.get(method, method)} | {_cell(result, 'action_to_language_accuracy')} | "
                         f"{_cell(result, 'language_to_language_accuracy')} | {_cell(executed, 'first_frame')} | "
                         f"{_cell(executed, 'closed_loop')} | {_cell(executed, 'closed_loop:other_command')} | "
                         f"{_percent(row.execution.get('recorded_success'))} |")
    lines += ["", _reading(done, methods)]
    missing = [row.experiment for row in rows if not row.results]
    if missing:
        lines += ["", f"Not yet run: {', '.join(missing)} (`{RUN}`)."]
    return "\n".join(lines)


def _reading(done: list[SceneRow], methods: list[str]) -> str:
    """What the executed columns can tell, counted from the cells: where the closed loop clears its floor by more
    than their spreads together, and the most the first-frame protocol reaches."""
    pairs = [(row.execution[m]["closed_loop"], row.execution[m]["closed_loop:other_command"])
             for row in done for m in methods
             if m in row.execution and "closed_loop" in row.execution[m] and "closed_loop:other_command" in row.execution[m]]
    clear = sum(loop["mean"] - loop["std"] > floor["mean"] + floor["std"] + 1e-9 for loop, floor in pairs)  # a tie is none
    first = [row.execution[m]["first_frame"]["mean"] for row in done for m in methods
             if "first_frame" in row.execution.get(m, {})]
    parts = [f"The closed loop clears its floor (beyond both spreads) in {clear} of {len(pairs)} cells"]
    if first:
        parts.append(f"executed from the first frame alone reaches at most {100 * max(first):.1f} %")
    return "; ".join(parts) + "."


def write_table(folder: Path = Path(".")) -> Path:
    """``folder``/reports/scenes.md: the table, as the main report's section has it."""
    from pipeline.files import atomic_text

    path = folder / paths.REPORTS / paths.SCENES_REPORT
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_text(path, f"# Scenes beyond the paper: more objects, randomised worlds\n\n{render(scene_rows(folder))}\n")
    return path


def _cell(entry: dict, key: str) -> str:
    value = entry.get(key)
    if not value:
        return "–"
    return f"{100 * value['mean']:.1f} ± {100 * value['std']:.1f} %"


def _percent(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.1f} %"


def _read(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {}

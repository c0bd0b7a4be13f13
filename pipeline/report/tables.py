"""The report's tables as Markdown: ours beside the paper's, with the difference in points."""

from __future__ import annotations

import numpy as np

from pipeline.learn.evaluate import SLOTS
from pipeline.learn.variants import KINDS, TITLES
from pipeline.report import paper
from pipeline.report.study import EXPERIMENTS_1, Study


def markdown_table(headers: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def pct(value: float | None, std: float | None = None) -> str:
    if value is None:
        return "–"
    return f"{value:.2f} ± {std:.2f} %" if std is not None else f"{value:.2f} %"


def diff(ours: float | None, theirs: float | None) -> str:
    if ours is None or theirs is None:
        return "–"
    return f"{ours - theirs:+.2f}"


def fold_accuracies(metrics: dict, method: str, side: str, direction: str = "action_to_language",
                    kind: str | None = None) -> dict[int, float]:
    """Fold -> accuracy (%) of ``method`` in one experiment's metrics (none if it did not run there); with
    ``kind``, language→language of that description kind (test)."""
    entry = metrics.get("methods", {}).get(method)
    if entry is None:
        return {}
    out = {}
    for name, fold in entry["folds"].items():
        cell = fold[side] if kind is None else fold[side].get("description_kinds", {}).get(kind)
        if cell is not None:
            out[int(name.split("-")[1])] = 100 * cell[direction]["accuracy"]
    return out


def our_runs(study: Study, experiment: str, method: str, side: str = "test", direction: str = "action_to_language",
             kind: str | None = None) -> dict[tuple[str, int], float]:
    """(study, fold) -> accuracy over our runs: the main study's and every replicate's."""
    sources = [("main", study.metrics.get(experiment, {}))]
    sources += [(name, study.variants[name].get(experiment, {})) for name in study.replicates]
    return {(name, fold): acc for name, metrics in sources
            for fold, acc in fold_accuracies(metrics, method, side, direction, kind).items()}


def config_runs(study: Study, experiment: str, method: str, side: str = "test", direction: str = "action_to_language",
                kind: str | None = None) -> dict[str, list[float]]:
    """Per study that is not a replicate (the paper's configuration): its runs' accuracies."""
    return {name: list(fold_accuracies(metrics.get(experiment, {}), method, side, direction, kind).values())
            for name, metrics in study.variants.items() if name not in study.replicates}


def spread(values: list[float]) -> str:
    """Mean ± std (population, as over folds elsewhere) and the number of runs."""
    if not values:
        return "–"
    return f"{np.mean(values):.2f} ± {np.std(values):.2f} % ({len(values)})"


def table3(study: Study) -> str:
    """Action→language accuracy (train / test) for Experiments 1a–1c: ours over folds x replicates, the paper's
    configuration trained here (the studies that are not replicates), and the paper's published numbers."""
    configs = _configs(study)
    rows = []
    for method in paper.EXPERIMENT1_METHODS:
        published = paper.TABLE3.get(method)
        if published is None and not any(our_runs(study, e, method) for e in EXPERIMENTS_1):
            continue  # a method the paper does not run, not run here either
        for experiment in EXPERIMENTS_1:
            for side in ("train", "test"):
                ours = list(our_runs(study, experiment, method, side).values())
                mean, std = published[experiment][side] if published else (None, None)
                rows.append([paper.METHOD_TITLES[method], paper.EXPERIMENT_TITLES[experiment], side, spread(ours),
                             *map(spread, config_runs(study, experiment, method, side).values()),
                             pct(mean, std), diff(float(np.mean(ours)) if ours else None, mean)])
    headers = ["method", "experiment", "split", "ours (runs)", *(f"{c} configuration (runs)" for c in configs),
               "paper", "ours − paper (points)"]
    return markdown_table(headers, rows)


def paired_table(study: Study, reference: str = "pvae-cs") -> str:
    """``reference`` against every other method of each experiment on the same test folds and replicates: the mean
    difference, wins – ties – losses, and the two-sided Wilcoxon signed-rank test over the paired runs."""
    from scipy.stats import wilcoxon

    rows = []
    for experiment in EXPERIMENTS_1:
        mine = our_runs(study, experiment, reference)
        for method in paper.EXPERIMENT1_METHODS:
            theirs = our_runs(study, experiment, method)
            keys = sorted(set(mine) & set(theirs))
            if method == reference or not keys:
                continue
            d = np.array([mine[k] - theirs[k] for k in keys])
            p = 1.0 if not d.any() else float(wilcoxon(d, alternative="two-sided").pvalue)
            rows.append([paper.EXPERIMENT_TITLES[experiment], f"{paper.METHOD_TITLES[reference]} vs "
                         f"{paper.METHOD_TITLES[method]}", str(len(keys)), f"{d.mean():+.2f}",
                         f"{(d > 0).sum()} – {(d == 0).sum()} – {(d < 0).sum()}", f"{p:.4f}"])
    return markdown_table(["experiment", "comparison", "paired runs", "mean difference (points)",
                           "wins – ties – losses", "Wilcoxon p (two-sided)"], rows)


def fold_cae_pairs(study: Study, direction: str = "action_to_language") -> dict[int, tuple[float | None, float]]:
    """Fold -> (test accuracy on the shared CAE, on the fold's own CAE) of the fold_cae ablation."""
    ablation = study.fold_cae
    if ablation is None:
        return {}
    shared = fold_accuracies(study.metrics.get(ablation.experiment, {}), ablation.against, "test", direction)
    own = fold_accuracies(ablation.metrics, ablation.method, "test", direction)
    return {fold: (shared.get(fold), accuracy) for fold, accuracy in sorted(own.items())}


def fold_cae_table(study: Study) -> str:
    """Per fold: test accuracy on the shared CAE (trained on every episode, test patterns too) and on the fold's
    own CAE (never shown a test frame), the difference, and what each CAE's held-out measures were."""
    ablation = study.fold_cae
    if ablation is None:
        return ""
    a2l, l2l = fold_cae_pairs(study), fold_cae_pairs(study, "language_to_language")

    def measures(probe: dict, note: str = "") -> list[str]:
        held = probe.get("training", {}).get("held_out")
        return [f"{held['object_error']:.4g}{note}", f"{held['probe']:.3f}{note}"] if held else ["–", "–"]

    def mean(values: list[float | None]) -> float | None:
        return float(np.mean(values)) if values and None not in values else None

    rows = [[str(fold), pct(shared), pct(own), diff(own, shared), pct(l2l[fold][0]), pct(l2l[fold][1]),
             *measures(ablation.probes.get(fold, {}))] for fold, (shared, own) in a2l.items()]
    columns = [mean([pair[i] for pair in cells.values()]) for cells in (a2l, l2l) for i in (0, 1)]
    rows.append(["mean", pct(columns[0]), pct(columns[1]), diff(columns[1], columns[0]), pct(columns[2]),
                 pct(columns[3]), *measures(study.probes.get((ablation.dataset, ablation.features), {}), " (shared)")])
    return markdown_table(["fold", "action→language, shared CAE", "action→language, the fold's CAE",
                           "difference (points)", "language→language, shared CAE", "language→language, the fold's CAE",
                           "CAE held-out object error", "CAE held-out probe"], rows)


def wrong_words_table(study: Study) -> str:
    """Test action→language errors of every experiment and method, by which word is wrong (summed over folds)."""
    rows = []
    for experiment, metrics in study.metrics.items():
        for method, entry in metrics.get("methods", {}).items():
            a2l = entry["summary"]["test"]["action_to_language"]
            wrong = a2l.get("wrong_words")
            if wrong is None:  # metrics written before the breakdown existed
                continue
            rows.append([paper.EXPERIMENT_TITLES.get(experiment, experiment), paper.METHOD_TITLES.get(method, method),
                         f"{a2l['false']} of {a2l['true'] + a2l['false']}",
                         *(str(wrong[slot]) for slot in SLOTS)])
    return markdown_table(["experiment", "method", "wrong sentences", "verb", "object", "speed", "EOS"], rows)


def table4(study: Study) -> str:
    """PVAE vs PVAE-BERT on Experiment 2's test set: accuracy with true – false counts, and joint error."""
    rows = []
    methods = study.metrics.get("exp2", {}).get("methods", {})
    for method, published in paper.TABLE4.items():
        test = methods.get(method, {}).get("summary", {}).get("test")
        for direction, title in (("action_to_language", "action→language"),
                                 ("language_to_language", "language→language")):
            theirs, t_true, t_false = published[direction]
            runs = list(our_runs(study, "exp2", method, "test", direction).values())
            if test and not study.replicates:
                cell = f"{100 * test[direction]['accuracy_mean']:.2f} % ({test[direction]['true']} – " \
                       f"{test[direction]['false']})"
            else:
                cell = spread(runs)
            rows.append([paper.METHOD_TITLES[method], title, cell,
                         *map(spread, config_runs(study, "exp2", method, "test", direction).values()),
                         f"{theirs:.2f} % ({t_true} – {t_false})", diff(float(np.mean(runs)) if runs else None, theirs)])
        if test:
            l2a = test["language_to_action"]
            rows.append([paper.METHOD_TITLES[method], "language→action", f"nRMSE {l2a['nrmse_mean']:.4f}, "
                         f"MSE {l2a['mse_mean']:.5f}", *("–" for _ in _configs(study)),
                         "“very close to zero” (MSE, not given)", "–"])
    ours = "ours, test (runs)" if study.replicates else "ours, test (T – F)"
    return markdown_table(["method", "direction", ours, *(f"{c} configuration (runs)" for c in _configs(study)),
                           "paper, test (T – F)", "ours − paper"], rows)


def _configs(study: Study) -> list[str]:
    return [name for name in study.variants if name not in study.replicates]


def table5(study: Study) -> str:
    """PVAE-BERT (and PVAE where it can read the words) per kind of description."""
    methods = study.metrics.get("exp2", {}).get("methods", {})
    execution = study.execution.get("exp2", {}).get("methods", {})
    rows = []
    for kind in KINDS:
        row = [TITLES[kind], f"`{example(kind)}`"]
        for method in ("pvae-bert-cs", "pvae-cs"):
            kinds = methods.get(method, {}).get("summary", {}).get("test", {}).get("description_kinds", {})
            executed = execution.get(method, {}).get("summary", {}).get(kind)
            if kind in kinds:
                l2l = kinds[kind]["language_to_language"]
                row += [f"{100 * l2l['accuracy_mean']:.2f} % ({l2l['true']} – {l2l['false']})",
                        f"{kinds[kind]['language_to_action']['nrmse_mean']:.4f}",
                        f"{100 * executed['success_mean']:.1f} %" if executed else "–"]
            else:
                row += ["cannot read the words", "–", "–"]
            if method == "pvae-bert-cs":
                runs = list(our_runs(study, "exp2", method, "test", "language_to_language", kind).values())
                if study.replicates:
                    row[-3] = spread(runs)
                ours = float(np.mean(runs)) if runs else None
                row += [*map(spread, config_runs(study, "exp2", method, "test", "language_to_language", kind).values()),
                        pct(paper.TABLE5[kind]), diff(ours, paper.TABLE5[kind])]
        rows.append(row)
    headers = ["kind", "example", "PVAE-BERT language→language", "nRMSE", "executed",
               *(f"{c} configuration" for c in _configs(study)), "paper", "ours − paper",
               "PVAE language→language", "nRMSE", "executed"]
    return markdown_table(headers, rows)


def corpus_table(study: Study) -> str:
    """Our models on the authors' released corpus (test, mean ± std over folds) beside the paper's numbers
    for the same model on the same recordings, where it gives one."""
    rows = []
    for experiment, metrics in study.corpus.items():
        theirs_experiment, same = paper.CORPUS.get(experiment, ("", {}))
        methods = metrics.get("methods", {})
        for method in sorted(methods, key=lambda m: list(paper.METHOD_TITLES).index(m) if m in paper.METHOD_TITLES else 99):
            test = methods[method]["summary"]["test"]
            ours = {d: (100 * test[d]["accuracy_mean"], 100 * test[d]["accuracy_std"])
                    for d in ("action_to_language", "language_to_language")}
            theirs = published_accuracy(theirs_experiment, same.get(method))
            rows.append([paper.EXPERIMENT_TITLES.get(experiment, experiment), paper.METHOD_TITLES.get(method, method),
                         pct(*ours["action_to_language"]), pct(theirs.get("action_to_language")),
                         diff(ours["action_to_language"][0], theirs.get("action_to_language")),
                         pct(*ours["language_to_language"]), pct(theirs.get("language_to_language"))])
    return markdown_table(["data", "method", "ours action→language", "paper", "ours − paper",
                           "ours language→language", "paper"], rows)


def published_accuracy(experiment: str, method: str | None) -> dict[str, float]:
    """The paper's test accuracies of ``method`` in ``experiment`` (Table 3: action→language; Table 4: both)."""
    if method is None:
        return {}
    if experiment in paper.TABLE3.get(method, {}):
        return {"action_to_language": paper.TABLE3[method][experiment]["test"][0]}
    if experiment == "exp2" and method in paper.TABLE4:
        return {d: v[0] for d, v in paper.TABLE4[method].items()}
    return {}


def selection_table(study: Study) -> str:
    """What ``pvae select`` chose per experiment and method, on validation patterns of the training folds."""
    rows = []
    for record, result in study.selection.items():
        for method, pick in result["chosen"].items():
            candidate = result["candidates"][pick["candidate"]]
            recorded = candidate.get("settings", {}).get(method)
            setting = ", ".join(f"{k} {v}" for k, v in (recorded or candidate["overrides"]).items()) \
                or "params.yaml as it was"
            seeds = ", ".join(map(str, result.get("seeds", [0])))  # unrecorded: a selection of train.seed 0 alone
            chosen = {**recorded, "steps": pick["steps"]} if recorded else None
            rows.append([record, paper.METHOD_TITLES.get(method, method), f"{pick['candidate']} ({setting})",
                         f"{pick['steps']:,}", seeds, f"{100 * pick['score']:.1f} %",
                         _applied(chosen, study.present_settings.get(record, {}).get(method))])
    return markdown_table(["record", "method", "chosen", "steps", "seeds", "validation score", "in params.yaml"],
                          rows)


def _applied(chosen: dict | None, present: dict | None) -> str:
    """Whether params.yaml trains the method with the chosen settings and steps; if not, what it has instead."""
    if chosen is None or present is None:
        return "–"
    differ = [f"{k} {present.get(k)}" for k, v in chosen.items() if present.get(k) != v]
    return "yes" if not differ else "**no**: " + ", ".join(differ)


def questions(study: Study) -> dict[str, dict[str, dict]]:
    """The named records (``--record NAME``) of one name on two experiments or more: ``{NAME: {experiment:
    (record stem, record)}}``, each a question asked on several experiments, to be answered over them all."""
    found: dict[str, dict[str, tuple[str, dict]]] = {}
    for stem, result in study.selection.items():
        experiment = result.get("experiment", stem)
        if stem != experiment:
            found.setdefault(stem[len(experiment) + 1:], {})[experiment] = (stem, result)
    return {name: records for name, records in found.items() if len(records) > 1}


def pooled_selection_table(study: Study) -> str:
    """Per question asked on several experiments and per method, each setting at its best step count scored by
    the mean of its validation scores over the experiments (:func:`choose_over_experiments`; the choice: bold),
    and whether params.yaml has it."""
    from pipeline.learn.select import choose_over_experiments

    rows = []
    for name, records in questions(study).items():
        pooled = choose_over_experiments({e: result for e, (_, result) in records.items()})
        for method, answer in pooled.items():
            options, chosen = answer["options"], answer["options"][answer["chosen"]]
            differ = sorted({k for o in options for k, v in o["settings"].items() if v != chosen["settings"].get(k)})
            present = next((study.present_settings.get(stem, {}).get(method) for stem, _ in records.values()
                            if method in study.present_settings.get(stem, {})), None)
            for option in options:
                mark = "**" if option is chosen else ""
                setting = ", ".join(f"{k} {option['settings'][k]}" for k in differ) or "as recorded"
                per = ", ".join(f"{e} {100 * option['per_experiment'][e]:.1f}" for e in answer["experiments"])
                rows.append([name, paper.METHOD_TITLES.get(method, method), setting, f"{option['steps']:,}", per,
                             f"{mark}{100 * option['score']:.1f} %{mark}",
                             _applied({**option["settings"], "steps": option["steps"]}, present)
                             if option is chosen else ""])
    if not rows:
        return ""
    return markdown_table(["question", "method", "setting", "steps", "validation score per experiment",
                           "mean over experiments", "in params.yaml"], rows)


def ablation_table(study: Study) -> str:
    """Each candidate's validation score at the largest step count minus ours, per experiment and method: each
    of our settings turned back, one at a time (a method a candidate leaves unchanged: "=")."""
    rows, names = [], []
    for result in study.selection.values():
        names += [n for n in result["candidates"] if n != "ours" and n not in names]
    for record, result in study.selection.items():
        longest = str(result["steps"][-1])
        ours = result["candidates"].get("ours", {}).get("methods", {})
        for method, per_steps in ours.items():
            base = per_steps[longest]["score"]
            row = [record, paper.METHOD_TITLES.get(method, method), f"{100 * base:.1f} %"]
            for name in names:
                candidate = result["candidates"].get(name)
                if candidate is None or method not in candidate["methods"]:
                    row.append("–")
                elif method in candidate.get("same_as", {}):
                    row.append("=")
                else:
                    row.append(f"{100 * (candidate['methods'][method][longest]['score'] - base):+.1f}")
            rows.append(row)
    return markdown_table(["record", "method", "ours", *names], rows)


def example(kind: str) -> str:
    from pipeline.learn.variants import phrase

    return phrase(kind, "push blue slowly", "cube")


def execution_table(study: Study) -> str:
    """Language→action executed in the simulator (standard descriptions) under the three protocols, beside the
    joint errors: in closed loop from the live camera (what a robot would do), the decoder fed the scene's
    first frame alone (what the model understood), and fed the recorded frames (a replay, a ceiling)."""
    rows = []
    for experiment, result in study.execution.items():
        recorded = result["recorded"]
        rows.append([paper.EXPERIMENT_TITLES.get(experiment, experiment), "recorded motion (ceiling)", *["–"] * 4,
                     f"{100 * recorded['success']:.1f} % ({recorded['true']} – {recorded['false']})", "–"])
        for method in method_order(study, experiment, result):
            summary = result["methods"][method]["summary"]
            test = study.metrics.get(experiment, {}).get("methods", {}).get(method, {}).get("summary", {}).get("test", {})
            rows.append(["", paper.METHOD_TITLES.get(method, method), *(success(summary.get(k)) for k in
                         ("closed_loop", "closed_loop:other_command", "first_frame")),
                         _nrmse(test.get("language_to_action_first_frame")), success(summary.get("standard")),
                         _nrmse(test.get("language_to_action"))])
    return markdown_table(["experiment", "motion", "closed loop, fresh scenes: executed (T – F)",
                           "closed loop, another action's command (the floor)",
                           "first frame only: executed (T – F)", "nRMSE",
                           "replay with the recorded frames: executed (T – F)", "nRMSE"], rows)


def method_order(study: Study, experiment: str, result: dict) -> list[str]:
    """The methods of an experiment's execution results, in the order its params list them."""
    order = study.experiments.get(experiment, {}).get("methods", list(result["methods"]))
    return [m for m in order if m in result["methods"]]


def success(cell: dict | None) -> str:
    """A cell of success over folds: mean ± std % (true – false)."""
    if not cell:
        return "–"
    return f"{100 * cell['success_mean']:.1f} ± {100 * cell['success_std']:.1f} % ({cell['true']} – {cell['false']})"


def _nrmse(cell: dict | None) -> str:
    return f"{cell['nrmse_mean']:.4f}" if cell else "–"


def probe_table(study: Study) -> str:
    """Nearest-centroid object probe on the CAE features (chance 1/6) and the objects' share of the input."""
    rows = []
    for (dataset, kind), probe in sorted(study.probes.items()):
        rows.append([dataset, kind.replace("_", "-"), *(_probe_cell(k, probe.get(k, float("nan")))
                                                       for k in _probe_keys(probe))])
    keys = _probe_keys(next(iter(study.probes.values()))) if study.probes else []
    return markdown_table(["dataset", "CAE", *(k.replace("_", " ") for k in keys)], rows)


def cae_table(study: Study) -> str:
    """What each CAE trained and which step the held-out rule kept, with its held-out measures."""
    rows = []
    for (dataset, kind), probe in sorted(study.probes.items()):
        trained = probe.get("training", {})
        held = trained.get("held_out")
        rows.append([dataset, kind.replace("_", "-"), f"{trained.get('step', trained.get('iterations', '–')):,}"
                     if trained else "–", f"{trained['stopped_at']:,}" if "stopped_at" in trained else "–",
                     f"{trained.get('iterations', 0):,}" if trained else "–",
                     *(f"{held[k]:.4g}" if held else "–" for k in ("object_error", "probe", "held_out_loss"))])
    return markdown_table(["dataset", "CAE", "step kept", "stopped at", "largest budget", "held-out object error",
                           "held-out probe", "held-out loss"], rows)


def _probe_keys(probe: dict) -> list[str]:
    return [k for k in ("left_accuracy", "right_accuracy", "mean_accuracy", "left_chance", "first_frame_variance",
                        "arrangement_share") if k in probe]


def _probe_cell(key: str, value: float) -> str:
    return f"{100 * value:.3g} %" if key == "first_frame_variance" else f"{value:.3f}"  # spans 1e-4 to 0.3


def dataset_table(study: Study) -> str:
    rows = [[name, str(s["episodes"]), str(s["frames"]), str(s["patterns"]), str(s["redraws"]),
             str(s["vocabulary_size"]), f"{s['size_mb']} MB"] for name, s in study.datasets.items()]
    return markdown_table(["dataset", "episodes", "frames", "patterns", "re-draws", "vocabulary", "size"], rows)


def timing_table(study: Study) -> tuple[str, float]:
    """Each step's wall time and share of the total; the total (the sum over stages)."""
    total = sum(t["seconds"] for t in study.timings)
    rows = [[t["step"], f"{t['seconds'] / 60:.1f}", f"{100 * t['seconds'] / total:.1f} %"] for t in study.timings]
    rows.append(["**total**", f"**{total / 60:.1f}**", "100 %"])
    return markdown_table(["stage", "minutes", "share"], rows), total


def targets_table(study: Study, total_seconds: float) -> str:
    """The project's targets for a default run, each with our number and whether it is met."""
    rows = []
    for experiment in EXPERIMENTS_1:
        runs = list(our_runs(study, experiment, "pvae-cs").values())
        ours = float(np.mean(runs)) if runs else None
        theirs = paper.TABLE3["pvae-cs"][experiment]["test"][0]
        rows.append([f"PVAE + channel-separated CAE, {experiment} test action→language ≥ the paper's (mean over "
                     f"{len(runs)} runs, as Table 3)", pct(ours), pct(theirs), _met(ours is not None and ours >= theirs)])
    kinds = (study.metrics.get("exp2", {}).get("methods", {}).get("pvae-bert-cs", {}).get("summary", {})
             .get("test", {}).get("description_kinds", {}))
    worst = min((100 * k["language_to_language"]["accuracy_mean"] for k in kinds.values()), default=None)
    rows.append(["PVAE-BERT language→language ≥ 95 % on every Table 5 kind (lowest kind)", pct(worst), "95.00 %",
                 _met(worst is not None and len(kinds) == 7 and worst >= 95)])
    rows.append(["whole `dvc repro` ≤ 2 hours on 2 cores (sum of the stages)", f"{total_seconds / 3600:.2f} h",
                 "2.00 h", _met(total_seconds <= 7200)])
    return markdown_table(["target", "ours", "target value", "met"], rows)


def _met(ok: bool) -> str:
    return "yes" if ok else "**no**"

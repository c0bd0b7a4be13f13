"""Everything the report shows, read from the pipeline's outputs (no training or simulation here)."""

from __future__ import annotations

import csv
import json
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from pipeline import paths
from pipeline.config import Params, parse_params
from pipeline.errors import PipelineError
from pipeline.profiles import apply_profile, load_profile
from pipeline.report.scenes import SCENES, scene_rows
from pipeline.timing import read_timings

EXPERIMENTS_1 = ("exp1a", "exp1b", "exp1c")
FOLD_CAE = paths.FOLD_CAE


class ReportError(PipelineError):
    """A pipeline output the report needs is missing or unreadable; the message names it."""


@dataclass
class FoldCAE:
    """The ablation of CAEs that never saw a test frame: a method on each fold's own CAE against the main study's
    same method on the shared CAE."""

    experiment: str
    dataset: str
    features: str  # the CAE kind of both methods
    method: str  # the per-fold method (methods.<m>.cae: per_fold)
    against: str  # the main study's method of the same model and features on the shared CAE
    metrics: dict  # studies/fold-cae/reports/metrics/<experiment>.json
    probes: dict[int, dict]  # fold -> the probe.json of its CAE


@dataclass
class Study:
    """The pipeline's outputs, by stage."""

    metrics: dict[str, dict]  # experiment -> reports/metrics/<exp>.json
    execution: dict[str, dict]  # experiment -> reports/execution/<exp>.json
    probes: dict[tuple[str, str], dict]  # (dataset, kind) -> probe.json
    datasets: dict[str, dict]  # dataset -> statistics
    timings: list[dict]
    params_text: str
    code_version: str
    experiments: dict[str, dict] = field(default_factory=dict)  # experiment -> its params entry
    steps: dict[str, dict[str, int]] = field(default_factory=dict)  # experiment -> method -> steps trained
    matmul_precision: str = "float32"  # train.matmul_precision of the run
    numerics: str = "portable"  # the params' numerics (the models' sidecars must agree: check_settings)
    corpus: dict[str, dict] = field(default_factory=dict)  # corpus experiment -> corpus/reports/metrics/<exp>.json
    selection: dict[str, dict] = field(default_factory=dict)  # record -> reports/selection/<record>.json
    variants: dict[str, dict[str, dict]] = field(default_factory=dict)  # study -> experiment -> its metrics
    replicates: list[str] = field(default_factory=list)  # the studies that replicate ours with other seeds
    cae_seeds: dict[str | None, int] = field(default_factory=lambda: {None: 0})  # study (None: the main) -> its CAEs' seed
    present_data: dict[str, str] = field(default_factory=dict)  # experiment -> digest of its data in this checkout
    present_settings: dict[str, dict[str, dict]] = field(default_factory=dict)  # experiment -> method -> its settings now
    fold_cae: FoldCAE | None = None  # the ablation, where studies/dvc.yaml has run it
    left_out: dict[str, str] = field(default_factory=dict)  # study -> why the report leaves it out
    corpus_left_out: dict[str, str] = field(default_factory=dict)  # corpus experiment -> why it is left out
    understanding: dict[str, dict] = field(default_factory=dict)  # experiment -> reports/understanding/<exp>.json
    scenes: list = field(default_factory=list)  # the scaling experiment's rows (pipeline.report.scenes.SceneRow)


def load_study(params: dict, params_text: str, root: Path = Path("."), reports: Path | None = None,
               data: bool = True) -> Study:
    """Read every output the report uses (``reports``: the report's own folder, default ``<root>/reports``);
    a missing one is a :class:`ReportError` naming the stage to run. ``data=False`` leaves out what only
    data/ tells (the datasets' statistics), for what renders from the results alone."""
    reports = reports if reports is not None else root / "reports"
    experiments = params.get("experiments", {})
    metrics = {name: _json(paths.metrics(name, reports), f"pvae evaluate {name}") for name in experiments}
    execution = {name: _json(paths.execution(name, reports), f"pvae execute {name}") for name in experiments}
    probes = {}
    for dataset in params.get("datasets", {}):
        for kind in ("regular", "channel_separated"):
            path = paths.cae_reports(dataset, kind, reports) / "probe.json"
            if path.exists():
                probes[(dataset, kind)] = _json(path, f"pvae cae extract {dataset} --kind {kind}")
    datasets = {name: dataset_statistics(root, name) for name in params.get("datasets", {})} if data else {}
    steps = {name: training_steps(paths.train_curves(name, reports)) for name in experiments}
    precision = params.get("train", {}).get("matmul_precision", "float32")
    ablation, why = fold_cae_ablation(params, root)
    return Study(metrics, execution, probes, datasets, read_timings(paths.timings(reports)), params_text,
                 code_version(root), experiments, steps, precision, params.get("numerics", "portable"),
                 corpus_metrics(params, root), selection_records(experiments, reports),
                 *variant_metrics(params, root), fold_cae=ablation, left_out={FOLD_CAE: why} if why else {},
                 understanding=understanding_records(params, root, reports), scenes=scene_rows(root / SCENES))


def selection_records(experiments: dict, reports: Path) -> dict[str, dict]:
    """Every ``pvae select`` record, by its file's stem: each experiment's own, then its named ones
    (``--record``), in experiment order."""
    found = {}
    for name in experiments:
        own = paths.selection(name, reports)
        named = sorted(own.parent.glob(f"{name}-*.json"))
        for path in ([own] if own.exists() else []) + named:
            result = _json(path, f"pvae select {name}")
            if result.get("experiment") == name:  # not the record of another experiment called <name>-...
                found[path.stem] = result
    return found


def variant_metrics(params: dict, root: Path = Path(".")) -> tuple[dict[str, dict[str, dict]], list[str],
                                                                   dict[str | None, int]]:
    """The metrics ``dvc repro studies/dvc.yaml`` has written, per study and experiment (the replicates', then
    the other configurations'), which of them are replicates of ours (``params.yaml: replicates``: CAEs and
    models of other seeds), and the CAE seeds of the runs Table 3 pools: the main study's and each replicate's."""
    found, replicates = {}, []
    cae_seeds: dict[str | None, int] = {None: params.get("cae", {}).get("seed", 0)}
    for name in [*params.get("replicates", []), *params.get("studies", [])]:
        reports = root / paths.study_outputs(name) / "reports"
        metrics = {e: _json(paths.metrics(e, reports), "dvc repro studies/dvc.yaml") for e in params.get("experiments", {})
                   if paths.metrics(e, reports).exists()}
        if metrics:
            found[name] = metrics
            if name in params.get("replicates", []):
                replicates.append(name)
                cae_seeds[name] = load_profile(name, root / "profiles").get("cae", {}).get("seed", cae_seeds[None])
    return found, replicates, cae_seeds


def understanding_records(params: dict, root: Path, reports: Path) -> dict[str, dict]:
    """``pvae understand``'s records: the main study's by experiment, then the other configurations' (params.yaml:
    studies) as '<experiment> (<study>)', each with its study's name under "study"."""
    found = {}
    for study, folder in [(None, reports)] + [(s, root / paths.study_outputs(s) / "reports")
                                              for s in params.get("studies", [])]:
        for experiment in params.get("experiments", {}):
            path = paths.understanding(experiment, folder)
            if path.exists():
                record = _json(path, f"pvae understand {experiment}")
                found[experiment if study is None else f"{experiment} ({study})"] = {**record, "study": study}
    return found


def fold_cae_ablation(params: dict, root: Path = Path(".")) -> tuple[FoldCAE | None, str | None]:
    """What ``dvc repro studies/dvc.yaml`` wrote of the fold_cae ablation, or why it cannot be read (both None
    where it has not run)."""
    section, methods = params.get("fold_cae") or {}, params.get("methods", {})
    experiment = section.get("experiment")
    reports = root / paths.study_outputs(FOLD_CAE) / "reports"
    path = paths.metrics(experiment, reports) if experiment else None
    if experiment not in params.get("experiments", {}) or not path.exists():
        return None, None
    metrics = _json(path, "dvc repro studies/dvc.yaml")
    own = [m for m in metrics.get("methods", {}) if methods.get(m, {}).get("cae") == "per_fold"]
    if not own:
        return None, f"{path}: no method with cae: per_fold (profiles/{FOLD_CAE}.yaml must train one on {experiment})"
    method = methods[own[0]]
    against = next((m for m in params["experiments"][experiment]["methods"]
                    if methods[m]["model"] == method["model"] and methods[m]["features"] == method["features"]
                    and methods[m].get("cae", "shared") == "shared"), None)
    if against is None:
        return None, (f"experiments.{experiment}: no method of model {method['model']} on the shared "
                      f"{method['features']} CAE to set {own[0]} beside")
    probes = {}
    for fold in section.get("folds", []):
        probe = paths.cae_reports(section["dataset"], paths.fold_kind(method["features"], experiment, fold), reports)
        if (probe / "probe.json").exists():
            probes[fold] = _json(probe / "probe.json", "dvc repro studies/dvc.yaml")
    return FoldCAE(experiment, section["dataset"], method["features"], own[0], against, metrics, probes), None


def cae_draws(study: Study) -> int:
    """How many CAE draws the pooled runs rest on: the main study's and each replicate's, by seed."""
    return len({seed for name, seed in study.cae_seeds.items() if name is None or name in study.replicates})


def check_settings(study: Study, params: Params, params_path: Path, root: Path = Path(".")) -> None:
    """Hold every evaluation to the settings the params give now (``trained_with``, written by ``pvae
    evaluate`` from the models' sidecars). The main study's must agree, or this is a :class:`ReportError`;
    a study under ``studies/`` (the params with its profile) or a corpus experiment that does not is left
    out of ``study``, with the reason in ``study.left_out`` / ``corpus_left_out``, so no table mixes runs of
    two settings."""
    for experiment, metrics in study.metrics.items():
        problem = _stale(metrics, params)
        if problem:
            raise ReportError(f"{paths.metrics(experiment, root / 'reports')}: {problem}; run `dvc repro`")
    for name in list(study.variants):
        profiled = parse_params(apply_profile(params_path, name, root / "profiles"), source=f"profile {name}")
        problems = [f"{e}: {p}" for e, m in study.variants[name].items() if (p := _stale(m, profiled))]
        if problems:
            study.left_out[name] = f"{problems[0]}; run `dvc repro studies/dvc.yaml`"
            del study.variants[name]
            study.replicates = [s for s in study.replicates if s != name]
    if study.fold_cae is not None:
        profiled = parse_params(apply_profile(params_path, FOLD_CAE, root / "profiles"), source=f"profile {FOLD_CAE}")
        problem = _stale(study.fold_cae.metrics, profiled)
        if problem:
            study.left_out[FOLD_CAE] = f"{study.fold_cae.experiment}: {problem}; run `dvc repro studies/dvc.yaml`"
            study.fold_cae = None
    for experiment in list(study.corpus):
        problem = _stale(study.corpus[experiment], params)
        if problem:
            study.corpus_left_out[experiment] = f"{problem}; run `dvc repro corpus/dvc.yaml`"
            del study.corpus[experiment]


def _stale(metrics: dict, params: Params) -> str | None:
    """Why an experiment's evaluation is not of the models ``params`` trains now (None: it is)."""
    from pipeline.learn.runs import settings_differences, training_settings

    for method, entry in metrics.get("methods", {}).items():
        if method not in params.methods:
            return f"{method} is no longer a method of the params"
        if "trained_with" not in entry:
            return f"{method} records no training settings (evaluated before they were recorded)"
        differences = settings_differences(entry["trained_with"], training_settings(params, method))
        if differences:
            return f"{method} was trained with other settings than the params give now ({'; '.join(differences)})"
    return None


def corpus_metrics(params: dict, root: Path = Path(".")) -> dict[str, dict]:
    """The metrics of the authors'-corpus experiments that ``dvc repro corpus/dvc.yaml`` has written (none
    where the corpus was never given: that pipeline is not part of the main one)."""
    reports = root / paths.CORPUS_STUDY / "reports"
    names = params.get("corpus", {}).get("experiments", {})
    return {name: _json(paths.metrics(name, reports), "dvc repro corpus/dvc.yaml") for name in names
            if paths.metrics(name, reports).exists()}


def training_steps(curve: Path) -> dict[str, int]:
    """Method -> the last step in an experiment's loss curve (``pvae train``'s CSV): the steps its runs trained."""
    if not curve.exists():
        return {}
    steps: dict[str, int] = {}
    with open(curve, newline="") as handle:
        for row in csv.DictReader(handle):
            steps[row["method"]] = max(steps.get(row["method"], 0), int(row["step"]))
    return steps


def dataset_statistics(root: Path, name: str) -> dict:
    """Episodes, frames, re-draws and size of a simulated and converted dataset."""
    dataset = paths.dataset(name, root / "data")
    info = _json(dataset / "meta" / "info.json", f"pvae convert {name}")
    manifest_path = paths.raw(name, root / "data") / "manifest.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    vocabulary = _json(dataset / "meta" / "pvae.json", f"pvae convert {name}").get("vocabulary", [])
    size = sum(p.stat().st_size for p in dataset.rglob("*") if p.is_file())
    return {"episodes": info.get("total_episodes"), "frames": info.get("total_frames"), "fps": info.get("fps"),
            "objects": vocabulary[1:], "size_mb": round(size / 1e6, 1),
            "redraws": manifest.get("total_redraws"), "patterns": manifest.get("num_patterns"),
            "vocabulary_size": len(vocabulary)}


def code_version(root: Path) -> str:
    """The git commit the outputs were made with (``+ local changes`` when the tree differs)."""
    try:
        commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=root, capture_output=True,
                                text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "pipeline", "dvc.yaml"],
                               cwd=root, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return commit + (" + local changes to the code" if dirty else "")


def _json(path: Path, stage: str) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ReportError(f"{path}: missing; run `{stage}` (or `dvc repro`) first") from None
    except json.JSONDecodeError as err:
        raise ReportError(f"{path}: not valid JSON ({err})") from None

"""Where every stage reads and writes: one template per output, relative to its top folder.

The top folders are ``data/`` (recorded, converted and derived data), ``models/`` (trained weights)
and ``reports/`` (metrics, curves, figures, the report), each under the project folder. Every stage,
the command line and the report build their paths here; ``dvc.yaml`` writes the same paths (a test
checks each of its outputs against these templates).
"""

from __future__ import annotations

from pathlib import Path

DATA, MODELS, REPORTS = Path("data"), Path("models"), Path("reports")
CORPUS_STUDY = Path("corpus")  # the study on the authors' corpus runs in here (corpus/dvc.yaml), with the same layout


STUDIES = Path("studies")  # variants of the study (studies/dvc.yaml), each with models/ and reports/ of its own
FOLD_CAE = "fold-cae"  # the study of the ablation of CAEs without test frames (params.yaml: fold_cae)


def study_outputs(name: str) -> Path:
    """Where the variant ``name`` of the study writes its models/ and reports/."""
    return STUDIES / name


# under data/
RAW = "raw/{dataset}"  # the MCAP episodes and manifest.json of `pvae simulate`
DATASET = "lerobot/{dataset}"  # the LeRobot dataset of `pvae convert`
FEATURES = "features/{dataset}/{kind}.parquet"  # the CAE features of `pvae cae extract`
PUBLISH = "publish/{name}"  # the folder `pvae publish` uploads
# under models/
CAE_WEIGHTS = "cae/{dataset}/{kind}.safetensors"
EXPERIMENT_MODELS = "{experiment}"  # every run of an experiment, and its checkpoints
RUN_WEIGHTS = "{experiment}/{method}/fold-{fold}.safetensors"
# under reports/
CAE_REPORTS = "cae/{dataset}/{kind}"  # loss curve, reconstructions, object probe
TRAIN_CURVES = "train/{experiment}.csv"
METRICS = "metrics/{experiment}.json"
LATENTS = "latents/{experiment}"
EXECUTION = "execution/{experiment}.json"
UNDERSTANDING = "understanding/{experiment}.json"  # each run's refusal rule and free-form benchmark (pvae understand)
RESULTS = "results/{experiment}.json"  # the headline numbers of evaluate: the DVC metrics
EXECUTION_RESULTS = "results/{experiment}-execution.json"  # and of execute
TIMINGS = "timings"  # one {name}.json per step (`pvae --timing NAME`)
REPORT = "report.md"
SCENES_REPORT = "scenes.md"  # the scaling experiment's table (scenes/dvc.yaml: pvae scenes-report)
FIGURES = "figures"


def fold_kind(kind: str, experiment: str, fold: int) -> str:
    """The name, in place of ``kind`` in every CAE path, of the CAE of ``kind`` trained without a frame of
    ``experiment``'s fold ``fold`` test patterns (``methods.<m>.cae: per_fold``)."""
    return f"{kind}-{experiment}-fold-{fold}"


def raw(dataset: str, data: Path | None = None) -> Path:
    return (data or DATA) / RAW.format(dataset=dataset)


def dataset(name: str, data: Path | None = None) -> Path:
    return (data or DATA) / DATASET.format(dataset=name)


def features(dataset: str, kind: str, data: Path | None = None) -> Path:
    return (data or DATA) / FEATURES.format(dataset=dataset, kind=kind)


def publish(name: str, data: Path | None = None) -> Path:
    return (data or DATA) / PUBLISH.format(name=name)


def cae_weights(dataset: str, kind: str, models: Path | None = None) -> Path:
    return (models or MODELS) / CAE_WEIGHTS.format(dataset=dataset, kind=kind)


def experiment_models(experiment: str, models: Path | None = None) -> Path:
    return (models or MODELS) / EXPERIMENT_MODELS.format(experiment=experiment)


def run_weights(experiment: str, method: str, fold: int, models: Path | None = None) -> Path:
    return (models or MODELS) / RUN_WEIGHTS.format(experiment=experiment, method=method, fold=fold)


def cae_reports(dataset: str, kind: str, reports: Path | None = None) -> Path:
    return (reports or REPORTS) / CAE_REPORTS.format(dataset=dataset, kind=kind)


def train_curves(experiment: str, reports: Path | None = None) -> Path:
    return (reports or REPORTS) / TRAIN_CURVES.format(experiment=experiment)


def metrics(experiment: str, reports: Path | None = None) -> Path:
    return (reports or REPORTS) / METRICS.format(experiment=experiment)


def latents(experiment: str, reports: Path | None = None) -> Path:
    return (reports or REPORTS) / LATENTS.format(experiment=experiment)


def execution(experiment: str, reports: Path | None = None) -> Path:
    return (reports or REPORTS) / EXECUTION.format(experiment=experiment)


def understanding(experiment: str, reports: Path | None = None) -> Path:
    return (reports or REPORTS) / UNDERSTANDING.format(experiment=experiment)


def results(experiment: str, reports: Path | None = None) -> Path:
    return (reports or REPORTS) / RESULTS.format(experiment=experiment)


def execution_results(experiment: str, reports: Path | None = None) -> Path:
    return (reports or REPORTS) / EXECUTION_RESULTS.format(experiment=experiment)


def timings(reports: Path | None = None) -> Path:
    return (reports or REPORTS) / TIMINGS


def timing(name: str, reports: Path | None = None) -> Path:
    return timings(reports) / f"{name}.json"


def selection_models(experiment: str, models: Path | None = None) -> Path:
    """The models of ``pvae select`` for an experiment: <candidate>/steps-<n>/ below this folder."""
    return (models or MODELS) / "selection" / experiment


def selection(experiment: str, reports: Path | None = None, record: str | None = None) -> Path:
    """What ``pvae select`` read on validation, and what it chose: the experiment's record, or a named one
    beside it (``--record``: a narrower question, such as two candidates over more seeds)."""
    return (reports or REPORTS) / "selection" / (f"{experiment}-{record}.json" if record else f"{experiment}.json")

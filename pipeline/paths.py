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
RESULTS = "results/{experiment}.json"  # the headline numbers of evaluate: the DVC metrics
EXECUTION_RESULTS = "results/{experiment}-execution.json"  # and of execute
TIMINGS = "timings"  # one {name}.json per step (`pvae --timing NAME`)
REPORT = "report.md"
FIGURES = "figures"


def raw(dataset: str, data: Path = DATA) -> Path:
    return data / RAW.format(dataset=dataset)


def dataset(name: str, data: Path = DATA) -> Path:
    return data / DATASET.format(dataset=name)


def features(dataset: str, kind: str, data: Path = DATA) -> Path:
    return data / FEATURES.format(dataset=dataset, kind=kind)


def publish(name: str, data: Path = DATA) -> Path:
    return data / PUBLISH.format(name=name)


def cae_weights(dataset: str, kind: str, models: Path = MODELS) -> Path:
    return models / CAE_WEIGHTS.format(dataset=dataset, kind=kind)


def experiment_models(experiment: str, models: Path = MODELS) -> Path:
    return models / EXPERIMENT_MODELS.format(experiment=experiment)


def run_weights(experiment: str, method: str, fold: int, models: Path = MODELS) -> Path:
    return models / RUN_WEIGHTS.format(experiment=experiment, method=method, fold=fold)


def cae_reports(dataset: str, kind: str, reports: Path = REPORTS) -> Path:
    return reports / CAE_REPORTS.format(dataset=dataset, kind=kind)


def train_curves(experiment: str, reports: Path = REPORTS) -> Path:
    return reports / TRAIN_CURVES.format(experiment=experiment)


def metrics(experiment: str, reports: Path = REPORTS) -> Path:
    return reports / METRICS.format(experiment=experiment)


def latents(experiment: str, reports: Path = REPORTS) -> Path:
    return reports / LATENTS.format(experiment=experiment)


def execution(experiment: str, reports: Path = REPORTS) -> Path:
    return reports / EXECUTION.format(experiment=experiment)


def results(experiment: str, reports: Path = REPORTS) -> Path:
    return reports / RESULTS.format(experiment=experiment)


def execution_results(experiment: str, reports: Path = REPORTS) -> Path:
    return reports / EXECUTION_RESULTS.format(experiment=experiment)


def timings(reports: Path = REPORTS) -> Path:
    return reports / TIMINGS


def timing(name: str, reports: Path = REPORTS) -> Path:
    return timings(reports) / f"{name}.json"


def selection_models(experiment: str, models: Path = MODELS) -> Path:
    """The models of ``pvae select`` for an experiment: <candidate>/steps-<n>/ below this folder."""
    return models / "selection" / experiment


def selection(experiment: str, reports: Path = REPORTS) -> Path:
    """What ``pvae select`` read on validation, and what it chose."""
    return reports / "selection" / f"{experiment}.json"

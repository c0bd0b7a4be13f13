"""An experiment's runs: one (method, fold) each, with its data, split and normalisation.

``plan_runs`` turns ``experiments.<name>`` of the params into runs; every path a run reads or
writes is derived here, so the CLI, DVC stages and the report agree on where things are:

    data/lerobot/<dataset>/                       the converted dataset (or an imported corpus)
    data/features/<dataset>/<features>.parquet    its visual features
    models/<experiment>/<method>/fold-<k>.safetensors (+ .json sidecar)
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import paths
from pipeline.config import ConfigError, ExperimentConfig, MethodConfig, ModelConfig, Params
from pipeline.learn.data import EpisodeSet, Normaliser, load_episodes
from pipeline.learn.splits import Split, make_splits, select_objects, validation_split


@dataclass
class Run:
    """One model to train: a method on one fold of an experiment."""

    experiment: str
    method: str
    config: MethodConfig
    split: Split
    normaliser: Normaliser
    iterations: int
    lr: float
    seed: int

    @property
    def fold(self) -> int:
        return self.split.fold

    @property
    def features(self) -> str:
        """The feature kind the run reads: its method's, or that of its fold's own CAE (``cae: per_fold``)."""
        return feature_kind(self.config, self.experiment, self.fold)

    @property
    def key(self) -> str:
        return f"{self.method}/fold-{self.fold}"

    @property
    def variational(self) -> bool:
        return self.config.model != "prae"

    @property
    def uses_bert(self) -> bool:
        return self.config.model == "pvae-bert"

    def weights_path(self, models: Path) -> Path:
        return paths.run_weights(self.experiment, self.method, self.fold, models)


def feature_kind(config: MethodConfig, experiment: str, fold: int) -> str:
    """The feature kind a method's run on ``fold`` of ``experiment`` reads (:attr:`Run.features`)."""
    return paths.fold_kind(config.features, experiment, fold) if config.cae == "per_fold" else config.features


def load_experiment_data(params: Params, experiment: str, data: Path = paths.DATA,
                         features_data: Path | None = None) -> EpisodeSet:
    """The episodes of an experiment (its dataset under ``data``, restricted to its objects) with every feature
    kind its runs read (under ``features_data``, default ``data``: a replicate's CAE features are its own)."""
    config = params.experiment(experiment)
    kinds = sorted({feature_kind(params.methods[m], experiment, k) for m in config.methods for k in config.fold_numbers()})
    features = {kind: paths.features(config.dataset, kind, features_data or data) for kind in kinds}
    episodes = load_episodes(paths.dataset(config.dataset, data), features)
    return select_objects(episodes, config.objects)


def check_fold(params: Params, experiment: str, fold: int) -> ExperimentConfig:
    """The experiment, once ``fold`` is one of its folds (else one line naming both)."""
    config = params.experiment(experiment)
    folds = config.fold_numbers()
    if fold not in folds:
        raise ConfigError(f"--fold {experiment}:{fold}: experiment {experiment} has folds {folds[0]}..{folds[-1]}")
    return config


def test_episodes(params: Params, experiment: str, fold: int, data: Path = paths.DATA) -> set[int]:
    """The dataset's episode indices of ``fold``'s test patterns: what a CAE of that fold must never see."""
    config = check_fold(params, experiment, fold)
    episodes = select_objects(load_episodes(paths.dataset(config.dataset, data), {}), config.objects)
    split = make_splits(episodes, config.split, config.folds, config.fold_seed)[fold]
    return set(episodes.episode_index[split.test].tolist())


def plan_runs(params: Params, experiment: str, episodes: EpisodeSet, methods: list[str] | None = None,
              folds: list[int] | None = None, validation: int | None = None) -> list[Run]:
    """The runs of ``experiment`` (optionally only some methods / folds), in method-then-fold order.

    With ``validation`` (parts), each fold's split is its training patterns split into training and
    validation (:func:`validation_split`): runs that never see the fold's test episodes, for choosing.
    """
    config: ExperimentConfig = params.experiment(experiment)
    chosen = methods or config.methods
    for method in chosen:
        if method not in config.methods:
            raise ConfigError(f"--method {method!r}: not a method of experiment {experiment} "
                              f"(its methods: {', '.join(config.methods)})")
    splits = make_splits(episodes, config.split, config.folds, config.fold_seed)
    if folds is not None:
        bad = [k for k in folds if not 0 <= k < len(splits)]
        if bad:
            raise ConfigError(f"--fold {bad[0]}: experiment {experiment} has folds 0..{len(splits) - 1}")
        splits = [s for s in splits if s.fold in folds]
    if validation:
        splits = [validation_split(episodes, s, validation, config.fold_seed) for s in splits]
    runs = []
    for method in chosen:
        method_config = params.methods[method]
        for split in splits:
            train = episodes.subset(split.train)
            kind = feature_kind(method_config, experiment, split.fold)
            runs.append(Run(experiment, method, method_config, split, Normaliser.fit(train, kind),
                            method_config.iterations or params.train.iterations, method_config.lr or params.train.lr,
                            run_seed(params.train.seed, method_config.seed_as or method, split.fold)))
    return runs


# Settings written only where they differ from these (so the metrics of the default study keep their bytes), and
# what a run recorded before they existed was trained with: features of shared CAEs of seed 0.
UNRECORDED = {"cae_seed": 0, "cae": "shared"}


def _recorded_only_if_set(settings: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in settings.items() if k not in UNRECORDED or v != UNRECORDED[k]}


def training_settings(params: Params, method: str) -> dict[str, Any]:
    """What ``method``'s runs train with as ``params`` set it: the model settings (its own alpha and reading
    order in place of the shared ones), lr, steps, the numerics, the CAEs whose features it reads (their seed; shared
    or per fold) and, for PVAE-BERT, the BERT settings. ``pvae evaluate``
    stores what the models were trained with in the same form (:func:`recorded_settings`), so whoever reads
    the metrics can tell models trained with other settings than the params give now."""
    config = params.methods[method]
    return _recorded_only_if_set({
        "model": config.model_settings(params.model).model_dump(mode="json"),
        "lr": config.lr or params.train.lr, "iterations": config.iterations or params.train.iterations,
        "bert": params.bert.model_dump(mode="json") if config.model == "pvae-bert" else None,
        "numerics": params.numerics, "cae_seed": params.cae.seed, "cae": config.cae})


BERT_ADDED: dict[str, Any] = {"paraphrases": False}
"""BERT settings added after models recorded theirs, each with the value that trains as those models did."""


def _model_defaults() -> dict[str, Any]:
    """Each model setting's default: what a run recorded before the setting existed was trained with."""
    return {k: field.default for k, field in ModelConfig.model_fields.items()}


def recorded_settings(sidecar: dict[str, Any]) -> dict[str, Any]:
    """:func:`training_settings` as a trained run's sidecar records them."""
    return _recorded_only_if_set({
        "model": {**_model_defaults(), **{k: sidecar["model"][k] for k in ModelConfig.model_fields
                                          if k in sidecar["model"]}},
        "lr": sidecar["training"]["lr"], "iterations": sidecar["training"]["iterations"], "bert": sidecar["bert"],
        # models from before the setting existed were trained with each library's own kernels
        "numerics": sidecar["training"].get("numerics", "native"),
        **{key: sidecar["training"].get(key, default) for key, default in UNRECORDED.items()}})


def settings_differences(recorded: dict[str, Any], expected: dict[str, Any]) -> list[str]:
    """``key recorded -> expected`` for every setting that differs (dotted keys; empty when they agree)."""
    out = []
    for key in [*expected, *(k for k in UNRECORDED if k in recorded and k not in expected)]:
        got, want = recorded.get(key, UNRECORDED.get(key)), expected.get(key, UNRECORDED.get(key))
        if isinstance(want, dict) and isinstance(got, dict):
            got = {**_model_defaults(), **got} if key == "model" else {**BERT_ADDED, **got} if key == "bert" else got
            out += [f"{key}.{k} {got.get(k)!r} -> {v!r}" for k, v in want.items() if got.get(k) != v]
        elif got != want:
            out.append(f"{key} {got!r} -> {want!r}")
    return out


def run_seed(seed: int, method: str, fold: int) -> int:
    """A stable per-run seed, so a run's initialisation and draws do not depend on which runs train beside it."""
    return zlib.crc32(f"{seed}/{method}/{fold}".encode()) & 0x7FFFFFFF


def run_arrays(run: Run, episodes: EpisodeSet) -> dict[str, np.ndarray]:
    """Normalised, zero-padded model inputs of every episode for ``run``: vision, joints, mask."""
    mask = episodes.mask
    vision = run.normaliser.vision(episodes.vision[run.features]) * mask[..., None]
    joints = run.normaliser.joints(episodes.joints) * mask[..., None]
    return {"vision": vision.astype(np.float32), "joints": joints.astype(np.float32), "mask": mask}

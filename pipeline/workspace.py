"""Where a run reads and writes, and the params it runs with: one value handed to every stage.

A :class:`Workspace` holds the three top folders (``data/``, ``models/``, ``reports/``), the params
file and a study's profile (``pvae --study NAME``: the params with ``profiles/NAME.yaml`` applied,
models/ and reports/ under ``studies/NAME/``; a study that trains CAEs of its own, a replicate or the
fold_cae ablation, has its CAE features there too, in ``studies/NAME/data/features/``). The command line builds one per command; a test or a
notebook builds its own. Nothing about it lives in a process-wide global, so two workspaces can be
used side by side in one process.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pipeline import paths
from pipeline.config import ConfigError, Params, load_params, read_yaml


@dataclass(frozen=True)
class Workspace:
    """The output roots and the params of one run of the pipeline."""

    data: Path = paths.DATA
    features_data: Path | None = None  # the data/ folder holding features/ (None: ``data``); a replicate's own
    models: Path = paths.MODELS
    reports: Path = paths.REPORTS
    params_file: Path = Path("params.yaml")
    profile: dict[str, Any] = field(default_factory=dict)  # overrides applied to every params load
    study: str | None = None

    @classmethod
    def for_study(cls, name: str, params_file: Path = Path("params.yaml")) -> Workspace:
        """The variant ``name`` of the study: its profile applied, models/ and reports/ of its own, and CAE
        features of its own where it trains CAEs of its own (a replicate, the fold_cae ablation)."""
        from pipeline.profiles import load_profile

        root, profile = paths.study_outputs(name), load_profile(name)
        replicates = (read_yaml(params_file) or {}).get("replicates", []) if Path(params_file).exists() else []
        if name in replicates and "seed" not in (profile.get("cae") or {}):
            raise ConfigError(f"profiles/{name}.yaml: a replicate must set cae.seed (its CAEs are its own)")
        # other CAEs are other features: they must not overwrite (or be read as) the main study's
        own = name in replicates or name == paths.FOLD_CAE
        return cls(features_data=root / "data" if own else None, models=root / "models", reports=root / "reports",
                   params_file=params_file, profile=profile, study=name)

    def with_params(self, params_file: Path) -> Workspace:
        """The same workspace reading another params file."""
        return replace(self, params_file=Path(params_file))

    def params(self, overrides: dict[str, Any] | None = None) -> Params:
        """The validated params (the study's profile applied, then ``overrides``: dotted keys -> values)."""
        return load_params(self.params_file, overrides, profile=self.profile)

    # under data/
    def raw(self, dataset: str) -> Path:
        return paths.raw(dataset, self.data)

    def dataset(self, name: str) -> Path:
        return paths.dataset(name, self.data)

    def features(self, dataset: str, kind: str) -> Path:
        return paths.features(dataset, kind, self.features_data or self.data)

    def publish(self, name: str) -> Path:
        return paths.publish(name, self.data)

    # under models/
    def cae_weights(self, dataset: str, kind: str) -> Path:
        return paths.cae_weights(dataset, kind, self.models)

    def experiment_models(self, experiment: str) -> Path:
        return paths.experiment_models(experiment, self.models)

    def run_weights(self, experiment: str, method: str, fold: int) -> Path:
        return paths.run_weights(experiment, method, fold, self.models)

    def selection_models(self, experiment: str) -> Path:
        return paths.selection_models(experiment, self.models)

    # under reports/
    def cae_reports(self, dataset: str, kind: str) -> Path:
        return paths.cae_reports(dataset, kind, self.reports)

    def train_curves(self, experiment: str) -> Path:
        return paths.train_curves(experiment, self.reports)

    def metrics(self, experiment: str) -> Path:
        return paths.metrics(experiment, self.reports)

    def latents(self, experiment: str) -> Path:
        return paths.latents(experiment, self.reports)

    def execution(self, experiment: str) -> Path:
        return paths.execution(experiment, self.reports)

    def understanding(self, experiment: str) -> Path:
        return paths.understanding(experiment, self.reports)

    def results(self, experiment: str) -> Path:
        return paths.results(experiment, self.reports)

    def execution_results(self, experiment: str) -> Path:
        return paths.execution_results(experiment, self.reports)

    def timing(self, name: str) -> Path:
        return paths.timing(name, self.reports)

    def selection(self, experiment: str, record: str | None = None) -> Path:
        return paths.selection(experiment, self.reports, record)

"""Typed, validated configuration loaded from ``params.yaml``.

Every knob of the pipeline lives in ``params.yaml`` once, and every default here is the value written
there (tested), so a params file that leaves a key out runs the study's value. Loading rejects unknown keys, wrong
types and out-of-range values with a :class:`ConfigError` that names the offending key, e.g.
``datasets.colours.repetitions: must be greater than or equal to 1 (got -2)``.

The sections live by side: ``recording`` (simulate, datasets and their randomisation, convert), ``learning`` (cae,
model, bert, train, methods, experiments, execute, select, corpus), ``base`` (what they share); this module holds the
whole file and its loading, and every name is imported from here (``from pipeline.config import DatasetConfig``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar, Literal

from pydantic import Field, ValidationError, model_validator

from pipeline import registry
from pipeline.config.base import (  # noqa: F401 (re-exported: pipeline.config is the import path)
    RUNTIME_FIELDS,
    ConfigError,
    Engine,
    Range,
    Strict,
    fingerprint,
    read_yaml,
    validation_message,
)
from pipeline.config.learning import (  # noqa: F401 (re-exported: pipeline.config is the import path)
    BertConfig,
    CAETrainConfig,
    CorpusConfig,
    CorpusDatasetConfig,
    ExecuteConfig,
    ExperimentConfig,
    FoldCAEConfig,
    MethodConfig,
    ModelConfig,
    RobustnessConfig,
    SelectConfig,
    ShiftConfig,
    TrainConfig,
)
from pipeline.config.recording import (  # noqa: F401 (re-exported: pipeline.config is the import path)
    EPISODES_PER_SHARD,
    NUMBER_WORDS,
    POSITIONS,
    CameraConfig,
    CheckConfig,
    ConvertConfig,
    DatasetConfig,
    PhysicsConfig,
    RandomiseConfig,
    SceneConfig,
    Side,
    SimulateConfig,
    Speed,
    TrajectoryConfig,
    Verb,
    position_index,
    positions_of,
)


class Params(Strict):
    """The whole ``params.yaml``."""

    verbs: dict[str, registry.VerbSpec] = Field(default_factory=dict, description="verbs of the project's own, "
                                                "besides push, pull and slide: each by its motion and its synonym "
                                                "(pipeline/registry.py, docs/simulation.md)")
    colours: dict[str, registry.ColourSpec] = Field(default_factory=dict, description="colours of the project's own")
    shapes: dict[str, registry.ShapeSpec] = Field(default_factory=dict, description="shapes of the project's own: "
                                                  "pybullet primitives, or a URDF file")
    numerics: Literal["portable", "native"] = Field(
        "portable", description="portable: the same bytes on every x86-64-v3 machine, whatever its CPU and core "
        "count (pipeline/numerics.py); native: each library's fastest path for this CPU")
    simulate: SimulateConfig = SimulateConfig()
    convert: ConvertConfig = ConvertConfig()
    cae: CAETrainConfig = CAETrainConfig()
    model: ModelConfig = ModelConfig()
    bert: BertConfig = BertConfig()
    train: TrainConfig = TrainConfig()
    datasets: dict[str, DatasetConfig] = Field(default_factory=dict)
    methods: dict[str, MethodConfig] = Field(default_factory=dict)
    experiments: dict[str, ExperimentConfig] = Field(default_factory=dict)
    execute: ExecuteConfig = ExecuteConfig()
    select: SelectConfig = SelectConfig()
    corpus: CorpusConfig = CorpusConfig()
    fold_cae: FoldCAEConfig = FoldCAEConfig()
    replicates: list[str] = Field(default_factory=list, description="profiles that replicate the whole study "
                                  "under other seeds, each training CAEs (cae.seed) and models (train.seed) of its "
                                  "own (studies/dvc.yaml: studies/<name>/); Table 3 pools them with the main study")
    studies: list[str] = Field(default_factory=list, description="profiles run as other configurations of the "
                               "study on the main study's CAE features (studies/dvc.yaml: studies/<name>/)")

    ADDED: ClassVar[dict[str, Any]] = {table: {} for table in registry.TABLES}

    @model_validator(mode="before")
    @classmethod
    def _declare(cls, data: Any) -> Any:
        """The project's verbs, colours and shapes join the registry before any dataset is checked against it."""
        if isinstance(data, dict):
            tables = {table: data.get(table) for table in registry.TABLES}
            if all(isinstance(t, dict | None) for t in tables.values()):  # else the fields' own error names it
                try:
                    registry.declare(**tables)
                except registry.RegistryError as err:
                    raise ValueError(str(err)) from None
        return data

    @model_validator(mode="after")
    def _fold_cae_folds(self) -> Params:
        experiment = self.experiments.get(self.fold_cae.experiment)
        if experiment is None:  # a params file without the experiment runs no ablation of it
            return self
        if experiment.dataset != self.fold_cae.dataset:
            raise ValueError(f"fold_cae.dataset: {self.fold_cae.dataset!r}, but experiment {self.fold_cae.experiment} "
                             f"is on {experiment.dataset!r}")
        if self.fold_cae.folds != experiment.fold_numbers():  # every fold: the experiment trains them all
            raise ValueError(f"fold_cae.folds: {self.fold_cae.folds} must list every fold of experiment "
                             f"{self.fold_cae.experiment}, {experiment.fold_numbers()} (DVC runs a stage per entry)")
        return self

    @model_validator(mode="after")
    def _robustness_experiments(self) -> Params:
        robustness = self.execute.robustness
        if "experiments" not in robustness.model_fields_set:  # the default names the study's: none here, no curve
            return self
        for name in robustness.experiments:
            if name not in self.experiments:
                raise ValueError(f"execute.robustness.experiments: unknown experiment {name!r} "
                                 f"(defined: {', '.join(self.experiments) or 'none'})")
        return self

    @model_validator(mode="after")
    def _one_kind_of_study(self) -> Params:
        both = sorted(set(self.replicates) & set(self.studies))
        if both:
            raise ValueError(f"studies: {both[0]!r} is also in replicates (a study is either a replicate, with CAEs "
                             "of its own, or a configuration on the main study's CAEs)")
        return self

    @model_validator(mode="after")
    def _portable_products(self) -> Params:
        if self.numerics == "portable" and self.train.matmul_precision == "bfloat16":
            raise ValueError("train.matmul_precision: bfloat16 runs on oneDNN's AMX / AVX-512 BF16 kernels, which "
                             "numerics: portable holds at AVX2; set numerics: native with it")
        return self

    @model_validator(mode="after")
    def _fixed_threads(self) -> Params:
        for section, config in (("cae", self.cae), ("train", self.train)):
            if self.numerics == "portable" and config.threads == 0:
                raise ValueError(f"{section}.threads: 0 (one per core) makes the bytes depend on the machine; "
                                 "numerics: portable needs a fixed count (e.g. 2), or set numerics: native")
        return self

    @model_validator(mode="after")
    def _seeded_as_a_method(self) -> Params:
        for name, method in self.methods.items():
            if method.seed_as is not None and method.seed_as not in self.methods:
                raise ValueError(f"methods.{name}.seed_as: unknown method {method.seed_as!r}")
        return self

    @model_validator(mode="after")
    def _experiment_methods(self) -> Params:
        for section, experiments in (("experiments", self.experiments), ("corpus.experiments", self.corpus.experiments)):
            for name, experiment in experiments.items():
                for method in experiment.methods:
                    if method not in self.methods:
                        known = ", ".join(self.methods) or "none"
                        raise ValueError(f"{section}.{name}.methods: unknown method {method!r} (defined: {known})")
        clash = sorted(set(self.experiments) & set(self.corpus.experiments))
        if clash:
            raise ValueError(f"corpus.experiments.{clash[0]}: also a name in experiments (one name, one experiment)")
        return self

    def experiment(self, name: str) -> ExperimentConfig:
        """The experiment called ``name`` (of ``experiments`` or ``corpus.experiments``), with a clear error
        listing the defined ones."""
        found = self.experiments.get(name) or self.corpus.experiments.get(name)
        if found is None:
            known = ", ".join([*self.experiments, *self.corpus.experiments]) or "none"
            raise ConfigError(f"experiments.{name}: no such experiment in the params (defined: {known})")
        return found

    def dataset(self, name: str) -> DatasetConfig:
        """The dataset called ``name``, with a clear error listing the defined ones."""
        if name not in self.datasets:
            known = ", ".join(self.datasets) or "none"
            raise ConfigError(f"datasets.{name}: no such dataset in the params (defined: {known})")
        return self.datasets[name]


def merged(params: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``params`` with ``overrides`` merged in, mapping by mapping (lists and values replace)."""
    out = dict(params)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged(out[key], value)
        else:
            out[key] = value
    return out


def load_params(path: str | Path = "params.yaml", overrides: dict[str, Any] | None = None,
                profile: dict[str, Any] | None = None) -> Params:
    """Load and validate ``path`` with ``profile`` (a study's nested overrides) merged in; ``overrides`` maps
    dotted keys (``datasets.x.seed``) to values."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"--params {path}: is a folder, not a params file")
    try:
        raw = read_yaml(path)
    except FileNotFoundError:
        raise ConfigError(f"--params {path}: no such file (run from the project folder, give --params PATH, or "
                          "write one to start from with `pvae init`); no stage runs on built-in defaults") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"--params {path}: cannot be read ({err})") from None
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections")
    raw = merged(raw, profile or {})
    for key, value in (overrides or {}).items():
        _set_dotted(raw, key, value)
    return parse_params(raw, source=str(path))


def parse_params(raw: dict[str, Any], source: str = "params") -> Params:
    """Validate a params mapping, raising :class:`ConfigError` naming the first bad keys."""
    try:
        return Params.model_validate(raw)
    except ValidationError as err:
        raise ConfigError(f"{source}: {validation_message(err)}") from None


def _set_dotted(raw: dict[str, Any], key: str, value: Any) -> None:
    node = raw
    *parents, leaf = key.split(".")
    for part in parents:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ConfigError(f"{key}: cannot set a field below a value that is not a mapping")
    node[leaf] = value



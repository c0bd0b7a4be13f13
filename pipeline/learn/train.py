"""The training loop: an experiment's runs trained as batched ensembles, resumable, with loss curves.

Runs that share a schedule and α and use the LSTM language encoder (PRAE, PVAE — every fold, every
method) train as *one* ensemble model (``train.ensemble``), each in its own reading order
(``group_runs``): each member has its own weights, its own batches (from its own fold's training
episodes), its own random streams and, through Adam's per-element updates, exactly the
optimisation it would get alone. PVAE-BERT runs train one by one.

Per step and member: ``batch_size`` training episodes (a fresh permutation each epoch), a random
one of the 8 alternatives per sample, the loss of ``pipeline.nets.pvae``. The learning rate warms
up linearly, then follows the schedule. Every ``checkpoint_every`` steps the whole state is saved;
a new call with the same params resumes from it and ends with the same weights as an uninterrupted
run.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline import kernels, numerics, paths
from pipeline.config import ConfigError, MethodConfig, Params, fingerprint
from pipeline.learn.checkpoint import build_model, load_checkpoint, save_checkpoint, save_member, sidecar_for
from pipeline.learn.data import EpisodeSet
from pipeline.learn.paraphrases import CHOICES, FRAMES, paraphrase
from pipeline.learn.runs import Run, run_arrays
from pipeline.learn.variants import FILLER_PREFIXES, FILLER_SUFFIXES, with_fillers
from pipeline.nets import fused
from pipeline.nets.fused import available as fused_available
from pipeline.nets.fused import bfloat16_kernel, matmul_precision
from pipeline.nets.pvae import PairedAutoencoders, PVAEConfig, use_fused

TERMS = ("total", "language", "action", "binding", "kl")
Progress = Callable[[int, int, dict[str, float]], None]


@dataclass
class TrainResult:
    """What one ensemble's training produced."""

    runs: list[str]
    steps: int
    seconds: float
    seconds_per_step: float
    final: dict[str, dict[str, float]]  # run key -> loss terms at the last step
    weights: list[Path]


def model_config(params: Params, vocabulary: int, vision: int, method: MethodConfig | None = None,
                 words: int = 5) -> PVAEConfig:
    """PVAE sizes from the params and the data's vocabulary, feature and description sizes (``words``: tokens
    per description, BOS and EOS included), with ``method``'s own settings (its alpha, its reading order) where it
    has them."""
    model = method.model_settings(params.model) if method else params.model
    return PVAEConfig(vocabulary=vocabulary, vision=vision, words=words, **model.model_dump())


def group_runs(runs: list[Run], ensemble: bool) -> list[list[Run]]:
    """Runs that can train as one batched model: same schedule, model settings and input width, LSTM language
    encoder. The reading order may differ: it is each member's own (``LSTMEncoder.reverse``)."""
    groups: dict[tuple, list[Run]] = {}
    for run in runs:
        width = len(run.normaliser.vision_mean)
        shared = {k: v for k, v in run.config.own_model_settings().items() if k not in MethodConfig.MEMBER_FIELDS}
        key = ("bert", run.key) if run.uses_bert or not ensemble else \
            ("lstm", run.iterations, run.lr, tuple(sorted(shared.items())), width)
        groups.setdefault(key, []).append(run)
    return list(groups.values())


def pick_device(choice: str) -> torch.device:
    if choice == "cuda" or (choice == "auto" and torch.cuda.is_available()):
        if not torch.cuda.is_available():
            raise ConfigError("train.device: cuda asked for, but torch sees no CUDA device")
        return torch.device("cuda")
    return torch.device("cpu")


class EnsembleTrainer:
    """Trains one group of runs (see :func:`group_runs`) as one model."""

    def __init__(self, runs: list[Run], episodes: EpisodeSet, params: Params, device: torch.device) -> None:
        self.runs, self.episodes, self.params, self.device = runs, episodes, params, device
        vision = episodes.vision[runs[0].features].shape[-1]
        # one config per member: they share every setting but those a member sets alone (group_runs)
        self.configs = [model_config(params, len(episodes.vocabulary), vision, r.config, episodes.tokens.shape[-1]) for r in runs]
        self.config = self.configs[0]
        self.bert = params.bert if runs[0].uses_bert else None
        kernels.install_products()  # portable numerics: the products in an order fixed by their shapes
        self.model = self._initial_model().to(device)
        self.fused = device.type == "cpu" and params.train.fused and use_fused(self.model)
        if device.type == "cpu" and params.train.fused and not self.fused and numerics.in_force() == "portable":
            # the eager cell computes the same function, not the same bytes: portable must not switch silently
            raise numerics.NumericsError(f"train.fused: the fused kernels cannot be built here "
                                         f"({fused.unavailable_reason()}); set train.fused: false for the eager "
                                         "cell's bytes (the same on every machine, slower), or install a C++ "
                                         "compiler with OpenMP")
        # fused: one kernel per parameter for the whole update (the same Adam; about 3x faster than
        # the per-tensor loop, which cost 1.6-1.9 ms a step per model on 2 cores)
        self.optimizer = torch.optim.Adam(self._param_groups(), lr=runs[0].lr, fused=True)
        self.generators = [torch.Generator().manual_seed(run.seed) for run in runs]
        arrays = [run_arrays(run, episodes) for run in runs]
        self.vision = torch.from_numpy(np.stack([a["vision"] for a in arrays]))
        self.joints = torch.from_numpy(np.stack([a["joints"] for a in arrays]))
        self.mask = torch.from_numpy(np.stack([a["mask"] for a in arrays]))
        self.tokens = torch.from_numpy(episodes.tokens)
        # with fillers or paraphrases each batch is tokenised as it is drawn; without, every alternative once here
        self.augmented = bool(self.bert) and (params.bert.fillers or params.bert.paraphrases)
        self.bert_tokens = self._bert_tokens() if self.bert and not self.augmented else None
        self.order = [np.empty(0, np.int64) for _ in runs]  # current epoch's remaining episodes per member

    def _initial_model(self) -> PairedAutoencoders:
        """Each member initialised from its own seed, as it would be alone."""
        torch.manual_seed(self.runs[0].seed)
        model = build_model(self.config, [r.variational for r in self.runs], self.bert,
                            [c.reverse_input for c in self.configs])
        if len(self.runs) == 1:
            return model
        state = model.state_dict()
        for e, run in enumerate(self.runs):
            torch.manual_seed(run.seed)
            single = PairedAutoencoders(self.configs[e], [run.variational]).state_dict()
            for name, value in single.items():
                state[name][e] = value[0]
        model.load_state_dict(state)
        return model

    def _param_groups(self) -> list[dict]:
        """The pretrained encoder's weights at ``bert.lr`` (a fine-tuning rate), everything else at the run's lr."""
        trainable = [(n, p) for n, p in self.model.named_parameters() if p.requires_grad]
        pretrained = [p for n, p in trainable if n.startswith("language_encoder.bert.")]
        rest = [p for n, p in trainable if not n.startswith("language_encoder.bert.")]
        groups = [{"params": rest, "scale": 1.0}]
        if pretrained:
            groups.append({"params": pretrained, "scale": self.params.bert.lr / self.runs[0].lr})
        return groups

    def _bert_tokens(self) -> dict[str, torch.Tensor]:
        """Every alternative of every episode tokenised once: (N * 8, L)."""
        texts = [text for alternatives in self.episodes.texts for text in alternatives]
        return self.model.language_encoder.tokenize(texts)

    def _batch_rows(self, member: int) -> np.ndarray:
        """The next ``batch_size`` training episodes of a member, epoch by epoch without replacement."""
        run, size = self.runs[member], self.params.train.batch_size
        train = run.split.train
        taken = []
        while sum(len(t) for t in taken) < size:
            if not len(self.order[member]):
                perm = torch.randperm(len(train), generator=self.generators[member]).numpy()
                self.order[member] = train[perm]
            need = size - sum(len(t) for t in taken)
            taken.append(self.order[member][:need])
            self.order[member] = self.order[member][need:]
        return np.concatenate(taken)

    def batch(self) -> dict:
        """One step's inputs for every member, trimmed to the batch's longest episode.

        Each member's rows are put longest first, so that the recurrences stop computing the
        episodes that have ended (``pipeline.nets.peephole.row_segments``); every loss term is a
        mean over the batch, so the order changes nothing but float summation order.
        """
        rows = np.stack([self._batch_rows(e) for e in range(len(self.runs))])  # (E, B)
        choice = torch.stack([torch.randint(0, 8, (rows.shape[1],), generator=g) for g in self.generators])
        other = None
        if self.params.train.language_target == "random":  # meaning only: which synonyms were read is not asked back
            other = torch.stack([torch.randint(0, 8, (rows.shape[1],), generator=g) for g in self.generators])
        members = torch.arange(len(self.runs)).unsqueeze(1)
        index = torch.from_numpy(rows)
        order = torch.argsort(-self.mask[members, index].sum(-1), dim=1, stable=True)
        index, choice = index.gather(1, order), choice.gather(1, order)
        mask = self.mask[members, index]
        steps = int(mask.sum(-1).max())
        language = targets = self.tokens[index, choice]  # (E, B, 5)
        if other is not None:
            targets = self.tokens[index, other.gather(1, order)]
        if self.augmented:
            language = self._augmented_tokens(index, choice, order)
        elif self.bert_tokens is not None:
            flat = index * 8 + choice
            language = {k: v[flat] for k, v in self.bert_tokens.items()}
            language = {k: v[..., :int(language["attention_mask"].sum(-1).max())] for k, v in language.items()}
        on = lambda t: t.to(self.device)  # noqa: E731
        language = {k: on(v) for k, v in language.items()} if isinstance(language, dict) else on(language)
        return {"language": language, "targets": on(targets), "vision": on(self.vision[members, index, :steps]),
                "joints": on(self.joints[members, index, :steps]), "mask": on(mask[..., :steps])}

    def _augmented_tokens(self, index: torch.Tensor, choice: torch.Tensor, order: torch.Tensor
                          ) -> dict[str, torch.Tensor]:
        """Token ids of each row's description as the encoder reads it in training: with ``bert.fillers``, three
        in four get a random filler after, before or on both sides; with ``bert.paraphrases``, each part (verb,
        speed, frame) is said in a random phrase of pipeline/learn/paraphrases.py half the time."""
        rows = index.shape[1]
        fill = self.params.bert.fillers
        draws = [self._draws(g, rows, fill, self.params.bert.paraphrases) for g in self.generators]  # (parts, B) each
        draws = torch.stack(draws).gather(2, order.unsqueeze(1).expand(-1, draws[0].shape[0], -1))
        texts = []
        for e in range(index.shape[0]):
            for b in range(rows):
                text = self.episodes.texts[int(index[e, b])][int(choice[e, b])]
                drawn = draws[e, :, b].tolist()
                if self.params.bert.paraphrases:
                    on, verb, speed, frame = drawn[-4:]
                    text = paraphrase(text, verb if on & 1 else None, speed if on & 2 else None,
                                      frame % len(FRAMES) if on & 4 else None)
                if fill:
                    mode, before, after = drawn[:3]
                    text = with_fillers(text, FILLER_PREFIXES[before] if mode >= 2 else None,
                                        FILLER_SUFFIXES[after] if mode in (1, 3) else None)
                texts.append(text)
        tokens = self.model.language_encoder.tokenize(texts)
        return {k: v.view(*index.shape, -1) for k, v in tokens.items()}

    @staticmethod
    def _draws(g: torch.Generator, rows: int, fillers: bool, paraphrases: bool) -> torch.Tensor:
        """One member's random choices for a batch: the fillers' (mode 0 none, 1 after, 2 before, 3 both; the
        words), then the paraphrases' (a bit per part, the phrases), drawn in that order from its generator."""
        parts = []
        if fillers:
            parts += [torch.randint(0, 4, (rows,), generator=g), torch.randint(0, len(FILLER_PREFIXES), (rows,), generator=g),
                      torch.randint(0, len(FILLER_SUFFIXES), (rows,), generator=g)]
        if paraphrases:
            parts += [torch.randint(0, 8, (rows,), generator=g), torch.randint(0, CHOICES, (rows,), generator=g),
                      torch.randint(0, CHOICES, (rows,), generator=g), torch.randint(0, len(FRAMES), (rows,), generator=g)]
        return torch.stack(parts)

    def schedule_length(self) -> int:
        """Steps the cosine / wsd schedule is laid over: ``train.schedule_steps``, at least the run's iterations."""
        return max(self.runs[0].iterations, self.params.train.schedule_steps)

    def lr(self, step: int) -> float:
        """The learning rate at ``step`` (0-based): linear warm-up, then constant, cosine or wsd (see TrainConfig)."""
        run, train = self.runs[0], self.params.train
        if step < train.warmup:
            return run.lr * (step + 1) / train.warmup
        if train.lr_schedule == "constant":
            return run.lr
        length = self.schedule_length()
        start = train.warmup if train.lr_schedule == "cosine" else length * (1 - train.decay)
        start = max(start, train.warmup)
        progress = max(0.0, (step - start) / max(1, length - start))
        return run.lr * 0.5 * (1 + math.cos(math.pi * progress))

    def step(self, step: int) -> dict[str, torch.Tensor]:
        for group in self.optimizer.param_groups:
            group["lr"] = self.lr(step) * group["scale"]
        self.model.train()
        # the global generator drives BERT's dropout: seeded per step, a resumed run draws the same masks
        torch.manual_seed(self.runs[0].seed * 100_003 + step)
        batch = self.batch()
        with matmul_precision(self.params.train.matmul_precision):
            terms = self.model.losses(batch["language"], batch["targets"], batch["vision"], batch["joints"],
                                      batch["mask"], self.generators)
            self.optimizer.zero_grad(set_to_none=True)
            terms["total"].sum().backward()  # members share no weights: the sum gives each its own gradient
        self.optimizer.step()
        return {k: v.detach().cpu() for k, v in terms.items()}


def warn_emulated_bfloat16(precision: str, fused: bool, device: torch.device) -> None:
    """The fused kernels' bfloat16 products on a CPU without oneDNN's bfloat16 kernel are rounded, then done
    in float32: say so, as they then train no faster than float32 (docs/notes/log.md, *An AVX2 machine*)."""
    if precision == "bfloat16" and fused and device.type == "cpu" and fused_available() and not bfloat16_kernel():
        warnings.warn("train.matmul_precision: bfloat16, but this CPU has no bfloat16 kernel (AMX or AVX-512 BF16): "
                      "the products take bfloat16-rounded inputs and run in float32, no faster than float32",
                      stacklevel=2)


def train_group(runs: list[Run], episodes: EpisodeSet, params: Params, models: Path,
                progress: Progress | None = None, stop_after: int | None = None,
                snapshots: dict[int, Path] | None = None) -> TrainResult:
    """Train one group of runs to the end (or, for tests of resuming, until ``stop_after`` steps).

    ``snapshots`` maps steps to model folders: at each such step every run's weights are also written
    there, as a run of that many steps would have written them (the schedule does not depend on
    where a run stops), so one run gives the models of several step counts.
    """
    device = pick_device(params.train.device)
    warn_emulated_bfloat16(params.train.matmul_precision, params.train.fused, device)
    trainer = EnsembleTrainer(runs, episodes, params, device)
    iterations, train = runs[0].iterations, params.train
    checkpoint = paths.experiment_models(runs[0].experiment, models) / f".checkpoint-{_group_id(runs, params)}.safetensors"
    curve: list[dict] = []
    start, elapsed = 0, 0.0
    if checkpoint.exists():
        meta = load_checkpoint(checkpoint, trainer.model, trainer.optimizer, trainer.generators)
        start, elapsed, curve = meta["step"], meta["seconds"], meta["curve"]
        trainer.order = [np.array(o, np.int64) for o in meta["order"]]
    begun = time.perf_counter()
    last: dict[str, torch.Tensor] = {}
    for step in range(start, iterations):
        last = trainer.step(step)
        done = step + 1
        if done % train.log_every == 0 or done == iterations:
            curve.extend(_curve_rows(done, runs, last))
            if progress:
                progress(done, iterations, {k: float(v.mean()) for k, v in last.items()})
        if snapshots and done in snapshots and done < iterations:  # its curve ends at its step, as a run's does
            ended = curve if curve and curve[-1]["step"] == done else [*curve, *_curve_rows(done, runs, last)]
            _save_runs(trainer, snapshots[done], ended, done)
            trainer.model.to(device)  # saving moved it to the CPU; its parameters stay those the optimiser holds
        if done % train.checkpoint_every == 0 and done < iterations:
            meta = {"step": done, "seconds": elapsed + time.perf_counter() - begun, "curve": curve,
                    "order": [o.tolist() for o in trainer.order]}
            save_checkpoint(checkpoint, trainer.model, trainer.optimizer, trainer.generators, meta)
        if stop_after is not None and done >= stop_after and done < iterations:
            return TrainResult([r.key for r in runs], done, elapsed, 0.0, {}, [])
    seconds = elapsed + time.perf_counter() - begun
    weights = _save_runs(trainer, models, curve, iterations)
    if snapshots and iterations in snapshots:
        _save_runs(trainer, snapshots[iterations], curve, iterations)
    checkpoint.unlink(missing_ok=True)
    final = {r.key: {k: float(last[k][e]) for k in TERMS} for e, r in enumerate(runs)} if last else {}
    return TrainResult([r.key for r in runs], iterations, seconds, seconds / max(1, iterations - start), final, weights)


def _curve_rows(step: int, runs: list[Run], terms: dict[str, torch.Tensor]) -> list[dict]:
    return [{"step": step, "method": r.method, "fold": r.fold, **{k: round(float(terms[k][e]), 6) for k in TERMS}}
            for e, r in enumerate(runs)]


def _save_runs(trainer: EnsembleTrainer, models: Path, curve: list[dict], iterations: int) -> list[Path]:
    paths = []
    model = trainer.model.cpu()
    for e, run in enumerate(trainer.runs):
        # no wall time here: the same params give the same bytes (it is in reports/timings/)
        training = {"iterations": iterations, "lr": run.lr, "seed": run.seed,
                    "ensemble_members": len(trainer.runs), "threads": torch.get_num_threads(), "fused": trainer.fused,
                    "numerics": numerics.in_force(),
                    "schedule": trainer.params.train.lr_schedule,
                    "schedule_steps": trainer.schedule_length(),
                    "batch_size": trainer.params.train.batch_size,
                    "curve": [row for row in curve if row["method"] == run.method and row["fold"] == run.fold]}
        if trainer.params.train.matmul_precision != "float32":  # absent: float32, as before the setting existed
            training["matmul_precision"] = trainer.params.train.matmul_precision
        if trainer.params.cae.seed:  # absent: the features of CAEs of seed 0, as before the setting was recorded
            training["cae_seed"] = trainer.params.cae.seed
        if run.config.cae != "shared":  # absent: a shared CAE's features, as before per-fold CAEs existed
            training["cae"] = run.config.cae
        sidecar = sidecar_for(run, trainer.configs[e], trainer.episodes.vocabulary, trainer.episodes.dataset,
                              trainer.bert, training)
        path = run.weights_path(models)
        save_member(model, e, path, sidecar)
        paths.append(path)
    return paths


def _group_id(runs: list[Run], params: Params) -> str:
    """Changes whenever anything that shapes this group's training changes, so stale checkpoints are ignored."""
    # device and checkpoint spacing do not change the result; the thread count and the numerics change its
    # bytes (pipeline/numerics.py), so a checkpoint is resumed only under the same; the normalisers stand for the data
    train = {**params.train.model_dump(exclude={"threads", "device", "checkpoint_every", "engine", "address"}),
             "threads": torch.get_num_threads(), "numerics": numerics.in_force()}
    blob = json.dumps({"runs": [r.key for r in runs], "seeds": [r.seed for r in runs], "lr": runs[0].lr,
                       "iterations": runs[0].iterations, "train_episodes": [r.split.train.tolist() for r in runs],
                       "data": [r.normaliser.to_dict() for r in runs], "features": [r.features for r in runs],
                       "train": train,
                       "params": [fingerprint(r.config.model_settings(params.model), params.bert) for r in runs]},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]

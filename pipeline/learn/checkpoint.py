"""Trained models on disk, and resumable training state.

A trained run is ``fold-<k>.safetensors`` (weights only; loading never unpickles code) with a JSON
sidecar that says how to rebuild and use it: model sizes, method, BERT settings, normalisation,
vocabulary, split. A training checkpoint holds every member's weights, Adam's moments, each
member's random-generator state and the loss curve so far, so a killed run resumes exactly.
Both are written to a temporary file and renamed.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from pydantic import ValidationError
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from pipeline.config import BertConfig, validation_message
from pipeline.errors import PipelineError
from pipeline.files import atomic_path, atomic_text
from pipeline.learn.data import Normaliser
from pipeline.nets.pvae import PairedAutoencoders, PVAEConfig


class CheckpointError(PipelineError):
    """A model or checkpoint file that is missing or does not fit; the message names the file."""


def sidecar_path(weights: Path) -> Path:
    return weights.with_suffix(".json")


def build_model(config: PVAEConfig, variational: list[bool], bert: BertConfig | None = None,
                reverse: Sequence[bool] | None = None) -> PairedAutoencoders:
    """The model of a sidecar or run: an LSTM ensemble, or one PVAE-BERT member (``bert`` settings);
    ``reverse``: each member's reading order (None: ``config.reverse_input``)."""
    encoder = None
    if bert is not None:
        from pipeline.nets.bert import BertLanguageEncoder

        encoder = BertLanguageEncoder(bert.model, config.latent, bert.pooling, bert.freeze_layers)
    return PairedAutoencoders(config, variational, encoder, reverse)


def member_state(model: PairedAutoencoders, member: int) -> dict[str, torch.Tensor]:
    """Weights of one member of an ensemble, shaped as a one-member model."""
    state = model.state_dict()
    if model.members == 1:
        return {k: v.detach().contiguous() for k, v in state.items()}
    return {k: v[member:member + 1].detach().clone().contiguous() for k, v in state.items()}


def save_member(model: PairedAutoencoders, member: int, path: Path, sidecar: dict[str, Any]) -> None:
    """Write one member's weights and sidecar atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_tensors(member_state(model, member), path)
    atomic_text(sidecar_path(path), json.dumps(sidecar, indent=1, sort_keys=True))


def load_member(path: str | Path) -> tuple[PairedAutoencoders, dict[str, Any]]:
    """A trained model (in eval mode) and its sidecar."""
    path = Path(path)
    try:
        sidecar = json.loads(sidecar_path(path).read_text())
        state = load_file(path)
    except FileNotFoundError as err:
        raise CheckpointError(f"{err.filename or path}: trained model not found; run `pvae train` first") from None
    except (json.JSONDecodeError, SafetensorError, OSError) as err:
        raise CheckpointError(f"{path}: not a readable trained model ({err})") from None
    try:  # a sidecar is written from validated params, but may be edited by hand: name the bad value
        config = PVAEConfig(**sidecar["model"])
        bert = BertConfig(**sidecar["bert"]) if sidecar.get("bert") else None
    except ValidationError as err:
        raise CheckpointError(f"{sidecar_path(path)}: the sidecar's model settings are not valid "
                              f"({validation_message(err, 'model')})") from None
    model = build_model(config, [sidecar["variational"]], bert)
    missing, unexpected = model.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise CheckpointError(f"{path}: weights do not fit the sidecar's model (missing {missing[:3]}, "
                              f"unexpected {unexpected[:3]})")
    return model.eval(), sidecar


def sidecar_for(run, config: PVAEConfig, vocabulary: list[str], dataset: str, bert: BertConfig | None,
                training: dict[str, Any]) -> dict[str, Any]:
    """Everything needed to rebuild and use a trained run."""
    return {
        "experiment": run.experiment, "method": run.method, "fold": run.fold, "model_kind": run.config.model,
        "features": run.features, "variational": run.variational, "dataset": dataset,
        "model": config.model_dump(), "bert": bert and bert.model_dump(), "normaliser": run.normaliser.to_dict(), "vocabulary": vocabulary,
        "train_episodes": run.split.train.tolist(), "test_episodes": run.split.test.tolist(), "training": training,
    }


def save_checkpoint(path: Path, model: torch.nn.Module, optimizer: torch.optim.Optimizer,
                    generators: list[torch.Generator], meta: dict[str, Any]) -> None:
    """Everything needed to continue training exactly where it stopped."""
    tensors = {f"model.{k}": v.detach().contiguous() for k, v in model.state_dict().items()}
    for i, state in optimizer.state_dict()["state"].items():
        for name, value in state.items():
            tensors[f"optim.{i}.{name}"] = torch.as_tensor(value).detach().contiguous()
    for i, g in enumerate(generators):
        tensors[f"rng.{i}"] = g.get_state()
    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_tensors(tensors, path, {"meta": json.dumps(meta, sort_keys=True)})


def load_checkpoint(path: Path, model: torch.nn.Module, optimizer: torch.optim.Optimizer,
                    generators: list[torch.Generator]) -> dict[str, Any]:
    """Restore a checkpoint written by :func:`save_checkpoint`; returns its metadata."""
    from safetensors import safe_open

    with safe_open(path, "pt") as handle:
        meta = json.loads(handle.metadata()["meta"])
    tensors = load_file(path)
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
    state = optimizer.state_dict()
    for key, value in tensors.items():
        if key.startswith("optim."):
            _, index, name = key.split(".", 2)
            state["state"].setdefault(int(index), {})[name] = value
    optimizer.load_state_dict(state)
    for i, g in enumerate(generators):
        g.set_state(tensors[f"rng.{i}"])
    return meta


def normaliser_of(sidecar: dict[str, Any]) -> Normaliser:
    return Normaliser.from_dict(sidecar["normaliser"])


def _atomic_tensors(tensors: dict[str, torch.Tensor], path: Path, metadata: dict[str, str] | None = None) -> None:
    with atomic_path(path) as tmp:
        save_file(tensors, tmp, metadata=metadata)

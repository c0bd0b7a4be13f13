"""Train a CAE on a dataset's frames; save weights (safetensors + JSON sidecar), loss curve, reconstructions.

With held-out frames (:mod:`pipeline.vision.held_out`) the CAE trains on the other episodes' frames
only, is measured on the held-out ones every ``cae.validate_every`` steps, and keeps the weights of
the step the rule picks; the measures are columns of the loss curve (empty where not measured)."""

from __future__ import annotations

import copy
import csv
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from PIL import Image
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from pipeline import kernels, numerics
from pipeline.config import CAETrainConfig
from pipeline.files import atomic_path
from pipeline.formats.lerobot import read_episodes
from pipeline.threads import set_threads
from pipeline.vision.cae import CAE, CAEConfig, CaeError, normalise_kind
from pipeline.vision.frames import sample_frames
from pipeline.vision.held_out import MEASURES, HeldOut, chosen, exhausted, measure


@dataclass(frozen=True)
class TrainResult:
    """What a training run produced."""

    weights: Path
    final_loss: float
    seconds: float
    frames: int
    step: int = 0  # the step whose weights were kept
    held_out: dict | None = None  # the held-out measures at that step


def model_config(kind: str, config: CAETrainConfig) -> CAEConfig:
    """The architecture of ``kind`` with the params' bottleneck sizes."""
    kind = normalise_kind(kind)
    bottleneck = config.bottleneck_per_channel if kind == "channel_separated" else config.bottleneck_regular
    return CAEConfig(kind, bottleneck)


def train_cae(dataset_root: str | Path, kind: str, config: CAETrainConfig, weights: str | Path,
              curve: str | Path, reconstructions: str | Path,
              progress: Callable[[int, float], None] | None = None, held_out: HeldOut | None = None,
              excluded: set[int] = frozenset()) -> TrainResult:
    """Train ``kind`` on ``dataset_root`` without the ``excluded`` episodes (a fold's test patterns; with
    ``held_out``, its own); writes the weights, the loss curve CSV (with ``held_out``, the held-out measures
    beside the loss) and a reconstruction PNG."""
    torch.manual_seed(config.seed)
    set_threads(config.threads)
    kernels.install_products()  # portable numerics: the products in an order fixed by their shapes
    if held_out is not None:
        training = held_out.training
    else:  # None: every episode, as before a fold's episodes could be left out
        training = set(range(len(read_episodes(dataset_root)))) - set(excluded) if excluded else None
    images = sample_frames(dataset_root, config.frames_per_episode, training)
    model = CAE(model_config(kind, config))
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    generator = torch.Generator().manual_seed(config.seed)
    rows, measured, kept, start = [], [], None, time.perf_counter()
    for step in range(1, config.iterations + 1):
        batch = images[torch.randint(len(images), (config.batch_size,), generator=generator)].float().div_(255)
        optimiser.zero_grad(set_to_none=True)
        loss = model.backward(batch)
        optimiser.step()
        validate = held_out is not None and (step % config.validate_every == 0 or step == config.iterations)
        if validate:
            measured.append({"step": step, **measure(model, held_out)})
            if chosen(measured) is measured[-1]:
                kept = copy.deepcopy(model.state_dict())
        if validate or step % config.log_every == 0 or step == config.iterations:
            rows.append({"step": step, "loss": f"{loss:.6f}", **(measured[-1] if validate else {})})
            progress and progress(step, loss)
        if validate and exhausted(measured, config.patience, config.min_improvement):
            break
    seconds = time.perf_counter() - start
    best = chosen(measured) if measured else None
    kept_measures = {k: best[k] for k in MEASURES} if best else None
    if kept is not None:
        model.load_state_dict(kept)
    training_facts = {"dataset": str(dataset_root), "iterations": config.iterations, "batch_size": config.batch_size,
                      "lr": config.lr, "frames": len(images), "final_loss": float(rows[-1]["loss"]), "seed": config.seed,
                      # CPU sums depend on the thread count and the numerics: same seed + both = same bytes
                      "threads": torch.get_num_threads(), "numerics": numerics.in_force()}
    if best is not None:
        training_facts |= {"step": best["step"], "stopped_at": measured[-1]["step"], "held_out": kept_measures,
                           "held_out_episodes": int(held_out.held_out.sum())}
    if excluded:  # absent: trained on every episode's frames (a shared CAE)
        training_facts["excluded_episodes"] = len(excluded)
    save_cae(model, weights, training_facts)
    _write_curve(curve, rows)
    showcase = held_out.images if held_out is not None else images
    save_reconstructions(model, showcase[_showcase(len(showcase))], reconstructions)
    return TrainResult(Path(weights), float(rows[-1]["loss"]), seconds, len(images),
                       best["step"] if best else config.iterations, kept_measures)


def save_cae(model: CAE, path: str | Path, training: dict) -> None:
    """Weights as safetensors and ``<path>.json`` with the architecture and training facts (atomic)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {name: t.contiguous() for name, t in model.state_dict().items()}
    sidecar = path.with_suffix(".json")
    text = json.dumps({"model": model.config.to_dict(), "training": training}, indent=2) + "\n"
    # The architecture also travels inside the weights file, so the pair can be checked on load.
    # One metadata key only: safetensors writes a metadata map in no fixed order.
    with atomic_path(sidecar) as sidecar_tmp, atomic_path(path) as tmp:
        sidecar_tmp.write_text(text)
        save_file(tensors, str(tmp), metadata={"config": json.dumps(model.config.to_dict(), sort_keys=True)})


def load_cae(path: str | Path) -> CAE:
    """A CAE from its safetensors file and JSON sidecar (no pickled code is ever loaded)."""
    path = Path(path)
    sidecar = path.with_suffix(".json")
    if not path.exists() or not sidecar.exists():
        raise CaeError(f"{path}: CAE weights or their .json sidecar not found; run `pvae cae train` first")
    try:
        config = CAEConfig(**json.loads(sidecar.read_text())["model"])
        with safe_open(str(path), "pt") as weights:
            stored = (weights.metadata() or {}).get("config")
        if stored is not None and CAEConfig(**json.loads(stored)) != config:
            raise CaeError(f"{sidecar} describes {config}, but {path} holds a {stored} model")
        model = CAE(config)
        model.load_state_dict(load_file(str(path)))
    except (OSError, KeyError, TypeError, RuntimeError, json.JSONDecodeError, SafetensorError) as err:
        raise CaeError(f"{path}: not loadable CAE weights ({type(err).__name__}: {err})") from None
    return model.eval()


def save_reconstructions(model: CAE, images: torch.Tensor, path: str | Path) -> None:
    """A PNG grid: input frames on top, reconstructions below; for the channel-separated CAE also
    each channel's input and reconstruction as grey rows (R, G, B)."""
    with torch.no_grad():
        output = model(images.float() / 255)
    inputs = images.permute(0, 2, 3, 1).numpy()
    outputs = (output.clamp(0, 1) * 255).round().byte().permute(0, 2, 3, 1).numpy()
    rows = [np.concatenate(list(inputs), 1), np.concatenate(list(outputs), 1)]
    if model.config.kind == "channel_separated":
        for c in range(3):
            for source in (inputs, outputs):
                grey = np.concatenate([frame[..., c] for frame in source], 1)
                rows.append(np.repeat(grey[..., None], 3, axis=2))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate(rows, 0)).save(path)


def _showcase(count: int, shown: int = 4) -> torch.Tensor:
    return torch.linspace(0, count - 1, shown).round().long()


def _write_curve(path: str | Path, rows: list[dict]) -> None:
    """step, loss and the held-out measures (empty where a step was not measured)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as stream:
        writer = csv.DictWriter(stream, ["step", "loss", *MEASURES], restval="")
        writer.writeheader()
        writer.writerows(rows)

"""Evaluation of trained runs in every translation direction, on the training and the test episodes.

- action→language: the action's latent mean decoded greedily; correct only if verb, object, speed
  and EOS all match one of the episode's 8 alternatives. Wrong sentences are also counted by
  which word is wrong (``wrong_words``), against the alternative they come closest to.
- language→language: one description per episode (a fixed random alternative, the same for
  every model) encoded and decoded; same criterion.
- language→action and action→action: the action decoder fed the recorded vision and its own
  joints from the true first pose; mean squared error in the model's [-1, 1] joint space and
  normalised RMSE (RMSE / the joint's training range), overall, per joint and per time step.
  Fed the recorded episode's frames, the decoder sees the arm move as it should (the regular CAE's
  features are mostly the arm), so this is a replay, a ceiling of the protocol.
- language→action from the first frame (``language_to_action_first_frame``): the same decoder fed
  only the scene before the motion (the first frame's features, held) for as many steps as the speed
  the model itself decodes from the description takes; after them the arm holds its last pose. A
  model that did not understand the command cannot read the motion off the frames here.

The latent means of the test episodes are returned for the report's PCA.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pipeline.learn.data import EpisodeSet, Normaliser, encode
from pipeline.learn.variants import KINDS, phrase, readable
from pipeline.nets.pvae import PairedAutoencoders, first_frame_held

EVAL_SEED = 1234  # which alternative each episode is described with in language→* directions
BATCH = 256


@dataclass
class Translations:
    """Model outputs for a set of episodes."""

    from_action: np.ndarray  # (N, 4) greedy words (verb, object, speed, EOS) from the action latent
    from_language: np.ndarray  # (N, 4) from the language latent
    joints_from_language: np.ndarray  # (N, T, J) in [-1, 1], fed the recorded frames
    joints_from_action: np.ndarray
    joints_first_frame: np.ndarray  # (N, T, J) in [-1, 1] from the language latent, fed the first frame only
    lengths_first_frame: np.ndarray  # (N,) the steps of the speed decoded from the language latent
    language_latent: np.ndarray  # (N, Z)
    action_latent: np.ndarray


def speed_lengths(episodes: EpisodeSet) -> dict[int, int]:
    """Speed word (token id) -> the steps its episodes last, from ``episodes`` (the training episodes)."""
    found: dict[int, int] = {}
    for tokens, length in zip(episodes.tokens, episodes.lengths, strict=True):
        for word in np.unique(tokens[:, 3]):
            found[int(word)] = max(found.get(int(word), 0), int(length))
    return found


def decoded_lengths(words: np.ndarray, lengths: dict[int, int], steps: int) -> np.ndarray:
    """(N,) the steps each generated sentence's speed word takes (its third word); a sentence whose third
    word is no speed gets the longest motion. At most ``steps``."""
    longest = max(lengths.values(), default=steps)
    return np.array([min(lengths.get(int(w), longest), steps) for w in words[:, 2]], np.int64)


def held_after(joints: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(N, T, J) with every step from ``lengths[i]`` on holding the pose of step ``lengths[i] - 1``."""
    steps = np.arange(joints.shape[1])
    last = np.minimum(steps[None], np.maximum(lengths, 1)[:, None] - 1)  # (N, T): the step each one shows
    return np.take_along_axis(joints, last[..., None], axis=1)


def description_choice(episodes: EpisodeSet) -> np.ndarray:
    """The alternative each episode is described with for evaluation (fixed per episode index)."""
    rng = np.random.default_rng(EVAL_SEED)
    table = rng.integers(0, 8, int(episodes.episode_index.max()) + 1)
    return table[episodes.episode_index]


def language_input(model: PairedAutoencoders, episodes: EpisodeSet, rows: np.ndarray, choice: np.ndarray | None,
                   texts: list[str] | None = None):
    """The language encoder's input for episodes ``rows`` described by alternative ``choice`` (or by ``texts``)."""
    if hasattr(model.language_encoder, "tokenize"):
        said = [texts[r] for r in rows] if texts is not None else [episodes.texts[r][c] for r, c in zip(rows, choice, strict=True)]
        return model.language_encoder.tokenize(said)
    if texts is not None:
        return torch.tensor([[encode(texts[r], episodes.vocabulary) for r in rows]])
    return torch.from_numpy(episodes.tokens[rows, choice]).unsqueeze(0)


def episode_descriptions(episodes: EpisodeSet, kind: str = "standard") -> list[str]:
    """Each episode's evaluation alternative, said as description ``kind`` (Table 5)."""
    choice = description_choice(episodes)
    out = []
    for texts, c, meta in zip(episodes.texts, choice, episodes.meta, strict=True):
        target = meta[f"{meta['side']}_object"]
        shape = meta.get(f"{meta['side']}_shape")
        out.append(phrase(kind, texts[c], shape if shape and shape not in target.split() else None))
    return out


@torch.no_grad()
def translate(model: PairedAutoencoders, episodes: EpisodeSet, normaliser: Normaliser, kind: str,
              texts: list[str] | None = None, lengths: dict[int, int] | None = None) -> Translations:
    """Run every direction on every episode (in batches); ``kind`` is the feature kind the model sees.

    The language side reads each episode's evaluation alternative, or ``texts`` (one per episode).
    ``lengths``: :func:`speed_lengths` of the training episodes (default: of ``episodes``).
    """
    model.eval()
    lengths = speed_lengths(episodes) if lengths is None else lengths
    choice = description_choice(episodes)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in Translations.__dataclass_fields__}
    mask_all = episodes.mask
    for start in range(0, len(episodes), BATCH):
        rows = np.arange(start, min(start + BATCH, len(episodes)))
        mask = torch.from_numpy(mask_all[rows]).unsqueeze(0)
        vision = torch.from_numpy(normaliser.vision(episodes.vision[kind][rows]) * mask_all[rows, :, None]).unsqueeze(0)
        joints = torch.from_numpy(normaliser.joints(episodes.joints[rows]) * mask_all[rows, :, None]).unsqueeze(0)
        language_mean, _ = model.language_encoder(language_input(model, episodes, rows, choice[rows], texts))
        action_mean, _ = model.encode_action(vision, joints, mask)
        first = joints[:, :, 0]
        from_language = model.language_decoder(language_mean).argmax(-1)
        steps = decoded_lengths(from_language[0].numpy(), lengths, vision.shape[2])
        scene = first_frame_held(vision)  # no frame of the motion
        outputs = {
            "from_action": model.language_decoder(action_mean).argmax(-1), "from_language": from_language,
            "joints_from_language": model.action_decoder(language_mean, vision, first),
            "joints_from_action": model.action_decoder(action_mean, vision, first),
            "joints_first_frame": model.action_decoder(language_mean, scene, first),
            "language_latent": language_mean, "action_latent": action_mean,
        }
        for key, value in outputs.items():
            parts[key].append(value[0].numpy())
        parts["lengths_first_frame"].append(steps)
    out = {k: np.concatenate(v) for k, v in parts.items()}
    out["joints_first_frame"] = held_after(out["joints_first_frame"], out["lengths_first_frame"])
    return Translations(**out)


@torch.no_grad()
def read_sentences(model: PairedAutoencoders, episodes: EpisodeSet, normaliser: Normaliser, kind: str,
                   texts: list[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The sentences of :func:`translate` alone (action→language, language→language), without generating
    motion: what choosing on validation reads, at a fraction of the cost (tested equal to ``translate``)."""
    model.eval()
    choice = description_choice(episodes)
    from_action, from_language = [], []
    mask_all = episodes.mask
    for start in range(0, len(episodes), BATCH):
        rows = np.arange(start, min(start + BATCH, len(episodes)))
        mask = torch.from_numpy(mask_all[rows]).unsqueeze(0)
        vision = torch.from_numpy(normaliser.vision(episodes.vision[kind][rows]) * mask_all[rows, :, None]).unsqueeze(0)
        joints = torch.from_numpy(normaliser.joints(episodes.joints[rows]) * mask_all[rows, :, None]).unsqueeze(0)
        language_mean, _ = model.language_encoder(language_input(model, episodes, rows, choice[rows], texts))
        action_mean, _ = model.encode_action(vision, joints, mask)
        from_action.append(model.language_decoder(action_mean).argmax(-1)[0].numpy())
        from_language.append(model.language_decoder(language_mean).argmax(-1)[0].numpy())
    return np.concatenate(from_action), np.concatenate(from_language)


@torch.no_grad()
def read_descriptions(model: PairedAutoencoders, episodes: EpisodeSet, texts: list[str]) -> np.ndarray:
    """language→language alone: the sentences decoded from ``texts`` (one per episode), without the action
    side (tested equal to :func:`translate`'s)."""
    model.eval()
    out = []
    for start in range(0, len(episodes), BATCH):
        rows = np.arange(start, min(start + BATCH, len(episodes)))
        mean, _ = model.language_encoder(language_input(model, episodes, rows, None, texts))
        out.append(model.language_decoder(mean).argmax(-1)[0].numpy())
    return np.concatenate(out)


def sentence_correct(generated: np.ndarray, episodes: EpisodeSet) -> np.ndarray:
    """(N,) bool: the 4 generated tokens equal one of the episode's alternatives (words + EOS)."""
    return (generated[:, None, :] == episodes.tokens[:, :, 1:]).all(-1).any(-1)


SLOTS = ("verb", "object", "speed", "eos")


def wrong_words(generated: np.ndarray, episodes: EpisodeSet) -> dict[str, int]:
    """How many wrong sentences got each word wrong, against the alternative they come closest to.

    A sentence with two wrong words counts under both; a correct one is its own nearest alternative,
    so it counts nowhere.
    """
    alternatives = episodes.tokens[:, :, 1:]  # (N, 8, L - 1)
    hits = generated[:, None, :] == alternatives
    nearest = alternatives[np.arange(len(generated)), hits.sum(-1).argmax(-1)]  # (N, L - 1)
    wrong = generated != nearest  # the object's slot: its one word, or either of its colour and shape
    by_slot = (wrong[:, 0], wrong[:, 1:-2].any(1), wrong[:, -2], wrong[:, -1])
    return {slot: int(n.sum()) for slot, n in zip(SLOTS, by_slot, strict=True)}


def joint_errors(predicted: np.ndarray, episodes: EpisodeSet, normaliser: Normaliser) -> dict:
    """MSE in [-1, 1] space and normalised RMSE (overall, per joint, per time step) over valid steps."""
    mask = episodes.mask
    target = normaliser.joints(episodes.joints)
    squared = (predicted - target) ** 2 * mask[..., None]
    valid = mask.sum()
    per_joint_mse = squared.sum((0, 1)) / valid
    per_step_mse = squared.sum((0, 2)) / np.maximum(mask.sum(0), 1) / predicted.shape[-1]
    # [-1, 1] has width 2: RMSE / 2 is the error as a fraction of the joint's training range
    return {
        "mse": float(squared.sum() / (valid * predicted.shape[-1])),
        "nrmse": float(np.sqrt(per_joint_mse.mean()) / 2),
        "nrmse_per_joint": (np.sqrt(per_joint_mse) / 2).round(6).tolist(),
        "nrmse_per_step": (np.sqrt(per_step_mse) / 2).round(6).tolist(),
    }


def evaluate_side(translations: Translations, episodes: EpisodeSet, normaliser: Normaliser) -> dict:
    """Every direction's numbers for one side (train or test) of a split."""
    result = {}
    for name, generated in (("action_to_language", translations.from_action),
                            ("language_to_language", translations.from_language)):
        correct = sentence_correct(generated, episodes)
        result[name] = {"accuracy": float(correct.mean()), "true": int(correct.sum()), "false": int((~correct).sum()),
                        "wrong_words": wrong_words(generated, episodes)}
    result["language_to_action"] = joint_errors(translations.joints_from_language, episodes, normaliser)
    result["language_to_action_first_frame"] = {
        **joint_errors(translations.joints_first_frame, episodes, normaliser),
        "length_correct": float((translations.lengths_first_frame == episodes.lengths).mean())}
    result["action_to_action"] = joint_errors(translations.joints_from_action, episodes, normaliser)
    return result


def evaluate_run(weights, episodes: EpisodeSet) -> tuple[dict, dict[str, np.ndarray]]:
    """Metrics of one trained run on its own train and test episodes, and its test latents with labels."""
    from pipeline.learn.checkpoint import load_member, normaliser_of

    model, sidecar = load_member(weights)
    normaliser = normaliser_of(sidecar)
    lengths = speed_lengths(episodes.subset(np.array(sidecar["train_episodes"], np.int64)))
    metrics, latents = {}, {}
    for side in ("train", "test"):
        rows = np.array(sidecar[f"{side}_episodes"], np.int64)
        subset = episodes.subset(rows)
        translations = translate(model, subset, normaliser, sidecar["features"], lengths=lengths)
        metrics[side] = evaluate_side(translations, subset, normaliser)
        if side == "test":
            metrics[side]["description_kinds"] = evaluate_kinds(model, subset, normaliser, sidecar["features"],
                                                                lengths)
            latents = {"language": translations.language_latent, "action": translations.action_latent,
                       "episode_index": subset.episode_index,
                       **{key: np.array([m[key] for m in subset.meta]) for key in ("verb", "side", "speed")},
                       "action_name": np.array([m["action"] for m in subset.meta]),
                       "object": np.array([m[f"{m['side']}_object"] for m in subset.meta])}
    return metrics, latents


def description_kinds(model: PairedAutoencoders) -> list[str]:
    """The Table 5 kinds a model can read: all with a pretrained encoder, the vocabulary-only ones otherwise."""
    return [k for k in KINDS if hasattr(model.language_encoder, "tokenize") or readable(k)]


def evaluate_kinds(model: PairedAutoencoders, episodes: EpisodeSet, normaliser: Normaliser, features: str,
                   lengths: dict[int, int] | None = None) -> dict:
    """language→language and language→action (replayed and from the first frame) with the episodes
    described in each kind of Table 5."""
    result = {}
    for kind in description_kinds(model):
        translations = translate(model, episodes, normaliser, features, episode_descriptions(episodes, kind), lengths)
        correct = sentence_correct(translations.from_language, episodes)
        errors = joint_errors(translations.joints_from_language, episodes, normaliser)
        first = joint_errors(translations.joints_first_frame, episodes, normaliser)
        result[kind] = {"language_to_language": {"accuracy": float(correct.mean()), "true": int(correct.sum()),
                                                 "false": int((~correct).sum())},
                        "language_to_action": {k: errors[k] for k in ("mse", "nrmse")},
                        "language_to_action_first_frame": {k: first[k] for k in ("mse", "nrmse")}}
    return result


def summarise(folds: dict[str, dict]) -> dict:
    """Mean and std over folds of every accuracy and error (population std, as over the 4 folds)."""
    summary: dict = {}
    for side in ("train", "test"):
        summary[side] = {}
        for direction, keys in (("action_to_language", ("accuracy",)), ("language_to_language", ("accuracy",)),
                                ("language_to_action", ("mse", "nrmse")),
                                ("language_to_action_first_frame", ("mse", "nrmse", "length_correct")),
                                ("action_to_action", ("mse", "nrmse"))):
            entry = {}
            for key in keys:
                values = np.array([f[side][direction][key] for f in folds.values()])
                entry[f"{key}_mean"], entry[f"{key}_std"] = float(values.mean()), float(values.std())
            if "accuracy" in keys:
                entry["true"] = int(sum(f[side][direction]["true"] for f in folds.values()))
                entry["false"] = int(sum(f[side][direction]["false"] for f in folds.values()))
                entry["wrong_words"] = {slot: sum(f[side][direction]["wrong_words"][slot] for f in folds.values())
                                        for slot in SLOTS}
            summary[side][direction] = entry
    summary["test"]["description_kinds"] = _summarise_kinds([f["test"].get("description_kinds", {}) for f in folds.values()])
    return summary


HEADLINE = {"action_to_language": "accuracy", "language_to_language": "accuracy", "language_to_action": "nrmse",
            "language_to_action_first_frame": "nrmse"}


def headline(result: dict) -> dict:
    """The results table of an evaluation, as DVC metrics: per method and direction, the test mean and std
    over folds (accuracy, or nRMSE for language→action). The per-fold detail stays in the full result."""
    return {method: {f"{direction}_{key}": {side: round(entry["summary"]["test"][direction][f"{key}_{side}"], 6)
                                           for side in ("mean", "std")}
                     for direction, key in HEADLINE.items()}
            for method, entry in result["methods"].items()}


def _summarise_kinds(folds: list[dict]) -> dict:
    """Mean and std over folds of each description kind's numbers (kinds every fold has)."""
    kinds = [k for k in KINDS if folds and all(k in f for f in folds)]
    out = {}
    for kind in kinds:
        accuracy = np.array([f[kind]["language_to_language"]["accuracy"] for f in folds])
        out[kind] = {"language_to_language": {"accuracy_mean": float(accuracy.mean()), "accuracy_std": float(accuracy.std()),
                                              "true": sum(f[kind]["language_to_language"]["true"] for f in folds),
                                              "false": sum(f[kind]["language_to_language"]["false"] for f in folds)}}
        for direction in ("language_to_action", "language_to_action_first_frame"):
            nrmse = np.array([f[kind][direction]["nrmse"] for f in folds])
            out[kind][direction] = {"nrmse_mean": float(nrmse.mean()), "nrmse_std": float(nrmse.std())}
    return out

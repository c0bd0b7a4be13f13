"""The report's figures as small PNGs: Figure 4 (language→action), Figure 5 (latent PCA), loss curves.

Figures are drawn with matplotlib's Agg backend and saved without a timestamp, so the same
outputs give the same bytes.
"""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.files import atomic_path  # noqa: E402
from pipeline.report.paper import METHOD_TITLES  # noqa: E402

DPI = 72
FIGURE4_VARIANTS = ("standard", "changed_order_full_command_please", "polite_request")


def save(fig, path: Path) -> Path:
    """Save without volatile metadata, then close."""
    try:
        with atomic_path(path, suffix=".tmp.png") as tmp:  # matplotlib picks the format by the ending
            fig.savefig(tmp, dpi=DPI, metadata={"Software": None}, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path


def figure4(traces: dict, joint_names: list[str], path: Path) -> Path:
    """Ground truth vs generated joints (PUSH- and PULL-LEFT-SLOWLY), error per step, description variants.

    ``traces``: ``push`` / ``pull`` -> {"truth": (T, J), "bert": (T, J), "pvae": (T, J), "action": name},
    ``variants`` -> {kind: (T, J)} (PVAE-BERT) of action ``variants_action``; joints in radians.
    """
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    colours = plt.cm.tab10(np.arange(len(joint_names)))
    for ax, key in ((axes[0, 0], "push"), (axes[0, 1], "pull")):
        trace = traces[key]
        title = trace["action"]
        for j, name in enumerate(joint_names):
            ax.plot(trace["truth"][:, j], color=colours[j], lw=2, label=name)
            ax.plot(trace["bert"][:, j], color=colours[j], lw=1.2, ls="--")
        ax.set_title(f"{title}: recorded (solid) vs PVAE-BERT (dashed)")
        ax.set_ylabel("joint angle (rad)")
    axes[0, 0].legend(fontsize=7, loc="best")
    push = traces["push"]
    for key, label in (("pvae", METHOD_TITLES["pvae-cs"]), ("bert", METHOD_TITLES["pvae-bert-cs"])):
        axes[1, 0].plot(np.abs(push[key] - push["truth"]).sum(1), label=label)
    axes[1, 0].set_title(f"{push['action']}: summed absolute error of the 5 joints")
    axes[1, 0].set_ylabel("error (rad)")
    axes[1, 0].legend(fontsize=7)
    styles = ("-", "--", ":")
    for (kind, joints), style in zip(traces["variants"].items(), styles, strict=False):
        for j in range(len(joint_names)):
            axes[1, 1].plot(joints[:, j], color=colours[j], ls=style, lw=1.4, label=kind if j == 0 else None)
    axes[1, 1].set_title(f"{traces['variants_action']} by PVAE-BERT, three kinds of description")
    axes[1, 1].legend(fontsize=7)
    for ax in axes.flat:
        ax.set_xlabel("time step")
    fig.tight_layout()
    return save(fig, path)


def figure5(latents: dict[str, np.ndarray], title: str, path: Path) -> Path:
    """Joint PCA of the language and action latents of the test items, marked by verb, object and speed."""
    language, action = latents["language"], latents["action"]
    both = np.concatenate([language, action])
    centred = both - both.mean(0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    projected = centred @ vt[:2].T
    n = len(language)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.3))
    for ax, key in zip(axes, ("verb", "object", "speed"), strict=True):
        labels = np.asarray(latents[key]).astype(str)
        for i, value in enumerate(sorted(set(labels))):
            rows = np.flatnonzero(labels == value)
            colour = plt.cm.tab10(i % 10)
            ax.scatter(*projected[rows].T, s=14, color=colour, marker="o", label=f"{value}")
            ax.scatter(*projected[n + rows].T, s=18, color=colour, marker="x")
        ax.set_title(f"by {key} (o language, x action)")
        ax.set_xlabel("PC 1")
        ax.set_ylabel("PC 2")
        ax.legend(fontsize=7, markerscale=1.2)
    fig.suptitle(title)
    fig.tight_layout()
    return save(fig, path)


def loss_curves(curves: dict[str, Path], path: Path) -> Path:
    """Total training loss per method (mean over folds), one panel per experiment."""
    fig, axes = plt.subplots(1, len(curves), figsize=(4 * len(curves), 3.2), squeeze=False)
    for ax, (experiment, csv_path) in zip(axes[0], curves.items(), strict=True):
        with csv_path.open() as handle:
            rows = list(csv.DictReader(handle))
        for method in sorted({r["method"] for r in rows}):
            steps = sorted({int(r["step"]) for r in rows if r["method"] == method})
            mean = [np.mean([float(r["total"]) for r in rows if r["method"] == method and int(r["step"]) == s])
                    for s in steps]
            ax.plot(steps, mean, label=method)
        ax.set_yscale("log")
        ax.set_title(experiment)
        ax.set_xlabel("step")
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("total loss")
    fig.tight_layout()
    return save(fig, path)


CAE_MEASURES = (("object_error", "held-out error on the objects' pixels (MSE)"),
                ("probe", "held-out object probe (accuracy)"), ("held_out_loss", "held-out loss (BCE)"))


def cae_curves(curves: dict[tuple[str, str], Path], path: Path) -> Path | None:
    """The CAEs' held-out measures against the step (the columns of their loss curves), one panel per
    measure, a line per (dataset, kind); None when no curve holds them."""
    lines = {}
    for (dataset, kind), csv_path in curves.items():
        with csv_path.open() as handle:
            rows = [r for r in csv.DictReader(handle) if r.get("object_error")]
        if rows:
            lines[f"{dataset}, {kind.replace('_', '-')}"] = rows
    if not lines:
        return None
    fig, axes = plt.subplots(1, len(CAE_MEASURES), figsize=(4.2 * len(CAE_MEASURES), 3.2), squeeze=False)
    for ax, (key, title) in zip(axes[0], CAE_MEASURES, strict=True):
        for label, rows in lines.items():
            ax.plot([int(r["step"]) for r in rows], [float(r[key]) for r in rows], marker=".", label=label)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("step")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)


def robustness_curves(curves: dict[str, dict[str, dict[tuple[float, float], dict]]], path: Path) -> Path | None:
    """Closed-loop success against the scenes' shift (mean ± std over folds), one panel per experiment, a line
    per method; None when no experiment drove shifted scenes."""
    if not curves:
        return None
    fig, axes = plt.subplots(1, len(curves), figsize=(4.6 * len(curves), 3.2), squeeze=False)
    for ax, (experiment, methods) in zip(axes[0], curves.items(), strict=True):
        for method, points in methods.items():
            shifts = list(points)
            ax.errorbar([100 * s[0] for s in shifts], [100 * points[s]["success_mean"] for s in shifts],
                        yerr=[100 * points[s]["success_std"] for s in shifts], marker="o", capsize=3,
                        label=METHOD_TITLES.get(method, method))
        ticks = sorted({s for points in methods.values() for s in points})
        ax.set_xticks([100 * s[0] for s in ticks], [f"{100 * s[0]:g} cm\n{s[1]:g}°" for s in ticks], fontsize=8)
        _label(ax, experiment, "objects moved, turned")
    return _finish(fig, axes, "closed-loop success (%)", path)


def refusal_curves(curves: dict[str, dict[str, dict]], path: Path) -> Path | None:
    """The free-form benchmark's trade-off: positives right against negatives refused as each method's threshold
    moves (fold 0), the chosen rule marked; one panel per experiment. None when no record holds a curve."""
    if not curves:
        return None
    fig, axes = plt.subplots(1, len(curves), figsize=(4.6 * len(curves), 3.4), squeeze=False)
    for ax, (experiment, methods) in zip(axes[0], curves.items(), strict=True):
        for method, found in methods.items():
            points = found["curve"]
            line, = ax.plot([100 * p["negatives_refused"] for p in points], [100 * p["positives_right"] for p in points],
                            label=f"{METHOD_TITLES.get(method, method)} ({found['measure']})")
            ax.plot(100 * found["chosen"][0], 100 * found["chosen"][1], "o", color=line.get_color())
        ax.set_xlim(0, 100)
        _label(ax, experiment, "negatives refused (%)")
    return _finish(fig, axes, "positives right (%)", path)


def _label(ax, title: str, xlabel: str) -> None:
    """A percentage panel's y range, title and x label."""
    ax.set_ylim(0, 100)
    ax.set_title(title)
    ax.set_xlabel(xlabel)


def _finish(fig, axes, ylabel: str, path: Path) -> Path:
    """The first panel's y label and legend, then the figure saved."""
    axes[0, 0].set_ylabel(ylabel)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)

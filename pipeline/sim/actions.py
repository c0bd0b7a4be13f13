"""The actions' Cartesian primitives: PUSH / PULL / SLIDE x LEFT / RIGHT x SLOWLY / FAST, and a project's verbs.

Each verb is declared by its motion (``pipeline.registry``: direction, travel, the stroke's timing). Each action has a start point and an end point relative to its target object (the hand waits just
off the object's near face and travels through it); every repetition draws a Gaussian deviation
around both. The hand reaches the start through a hover point above it, so it never sweeps
through an object on its way in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline import registry
from pipeline.config import TrajectoryConfig
from pipeline.schema import ActionSpec


@dataclass(frozen=True)
class Stroke:
    """The drawn Cartesian primitive of one repetition, in world coordinates (m)."""

    hover: np.ndarray
    start: np.ndarray
    end: np.ndarray


def draw_stroke(action: ActionSpec, target_xy: np.ndarray, half_extents: tuple[float, float, float],
                hand_radius: float, table_height: float, config: TrajectoryConfig,
                rng: np.random.Generator) -> Stroke:
    """Start and end points for ``action`` on an object at ``target_xy``, with Gaussian deviation."""
    d = action.direction
    travel = registry.VERB_SPECS[action.verb].travel or config.travel
    reach = abs(d[0]) * half_extents[0] + abs(d[1]) * half_extents[1] + hand_radius
    start_xy = target_xy - d * (reach + config.contact_gap)
    end_xy = start_xy + d * (config.contact_gap + travel)
    z = table_height + config.push_height
    start = np.array([*start_xy, z]) + rng.normal(0.0, config.waypoint_std, 3) * (1, 1, 0.5)
    end = np.array([*end_xy, z]) + rng.normal(0.0, config.waypoint_std, 3) * (1, 1, 0.5)
    hover = start + np.array([0.0, 0.0, config.hover_height - config.push_height])
    return Stroke(hover=hover, start=start, end=end)


def fingertip_path(stroke: Stroke, home: np.ndarray, steps: int, config: TrajectoryConfig,
                   profile: registry.Profile = "min_jerk") -> np.ndarray:
    """Fingertip targets for the ``steps`` commands of an episode, shape (steps, 3).

    Command t aims at the path point at time (t + 1) / steps: home -> hover -> start -> end, each
    segment with smooth (minimum-jerk) timing, the stroke (start -> end) with the verb's ``profile``,
    then holding still at the end.
    """
    knots = np.cumsum([0.0, config.approach_fraction, config.descend_fraction, config.stroke_fraction])
    points = np.stack([home, stroke.hover, stroke.start, stroke.end])
    s = np.arange(1, steps + 1) / steps
    out = np.empty((steps, 3))
    for i, si in enumerate(s):
        seg = min(int(np.searchsorted(knots, si, side="right")) - 1, 2)
        if si >= knots[-1]:
            out[i] = points[-1]
            continue
        u = (si - knots[seg]) / (knots[seg + 1] - knots[seg])
        timing = u if seg == 2 and profile == "constant" else _min_jerk(u)
        out[i] = points[seg] + timing * (points[seg + 1] - points[seg])
    return out


def _min_jerk(u: float) -> float:
    return u**3 * (10 - 15 * u + 6 * u**2)

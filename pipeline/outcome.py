"""The outcome check every recorded episode must pass, shared by the recorder, the Gymnasium
environment and the converter (the datasets' per-frame ``next.success``). Imports no simulator."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.config import CheckConfig
from pipeline.schema import ActionSpec


@dataclass(frozen=True)
class CheckResult:
    """The outcome check: did the target move as commanded while the other object stayed put?"""

    target_displacement: float
    other_displacement: float
    passed: bool


def check_outcome(action: ActionSpec, start: np.ndarray, end: np.ndarray, check: CheckConfig) -> CheckResult:
    """Judge object poses (left to right) before and after: the target moved along the action's direction by at
    least ``check.min_displacement`` and every other object by less than ``check.max_other_displacement`` (the
    largest of their displacements is the one kept)."""
    target = action.target(len(start))
    moved = end[:, :2] - start[:, :2]
    along = float(moved[target] @ action.direction)
    other = max(float(np.linalg.norm(end[i, :3] - start[i, :3])) for i in range(len(start)) if i != target)
    passed = along >= check.min_displacement and other <= check.max_other_displacement
    return CheckResult(along, other, passed)


def frame_successes(action: ActionSpec, poses: np.ndarray, final: CheckResult, check: CheckConfig) -> np.ndarray:
    """Per frame of an episode, whether the check passes once that frame's command has been carried out.

    ``poses`` (T, N, 7) are the objects' poses observed at each frame, before its command, so frame t
    is judged on frame t + 1's poses, and the last frame on the recorder's own verdict ``final`` (the
    poses after the settling time). Shape (T,), bool: a dataset's ``next.success``."""
    out = np.empty(len(poses), bool)
    for t in range(len(poses) - 1):
        out[t] = check_outcome(action, poses[0], poses[t + 1], check).passed
    out[-1] = final.passed
    return out


def check_record(check: CheckConfig) -> dict[str, Any]:
    """The check's thresholds as a raw dataset's manifest keeps them (what ``next.success`` is judged by)."""
    return {"min_displacement": check.min_displacement, "max_other_displacement": check.max_other_displacement}


def recorded_outcome(target_displacement: float, other_displacement: float, check: CheckConfig) -> CheckResult:
    """The verdict on an episode from the displacements its record holds."""
    passed = target_displacement >= check.min_displacement and other_displacement <= check.max_other_displacement
    return CheckResult(target_displacement, other_displacement, passed)

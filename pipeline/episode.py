"""The in-memory episode: what the recorder produces, the MCAP log stores and later stages read."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class EpisodeRecord:
    """Everything known about one episode besides its time series (the ``/episode`` message)."""

    dataset: str
    episode_index: int
    pattern_index: int
    repetition: int
    named_by: str
    left: str  # object word of the object on the robot's far left
    right: str  # ... on its far right
    objects: dict[str, dict[str, str]]  # position (left, ..., right) -> {"word", "shape", "colour"}, left to right
    action: str  # e.g. PUSH-LEFT-SLOWLY
    verb: str
    side: str
    speed: str
    description: str
    alternatives: list[str]
    fps: int
    num_frames: int
    seed: int
    attempt: int  # 0 for the first draw; re-draws count up
    target_displacement: float  # along the commanded direction (m)
    other_displacement: float  # norm (m)
    config_hash: str
    randomisation: dict[str, Any] | None = None  # the drawn light, table, camera and objects (pipeline/sim/randomise.py)

    @property
    def arrangement(self) -> str:
        """The objects' words left to right joined by ``+``, e.g. ``red+blue``."""
        return "+".join(o["word"] for o in self.objects.values())

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (the field order is stable); ``randomisation`` only where the episode has one, so an
        episode without it is stored as it was before randomisation existed."""
        out = dict(self.__dict__)
        if out["randomisation"] is None:
            del out["randomisation"]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EpisodeRecord:
        """The inverse of :meth:`to_dict`; unknown keys are an error."""
        return cls(**data)


@dataclass
class Episode:
    """One recorded episode: time series plus its record. ``T`` frames, 5 joints, ``L`` links."""

    record: EpisodeRecord
    times_ns: np.ndarray  # (T,) int64 simulation time of each frame
    images: np.ndarray  # (T, H, W, 3) uint8 egocentric RGB
    joint_positions: np.ndarray  # (T, 5) measured angles (rad)
    joint_velocities: np.ndarray  # (T, 5) measured velocities (rad/s)
    joint_commands: np.ndarray  # (T, 5) position targets sent after frame t (rad)
    link_poses: np.ndarray  # (T, L, 7) world poses of the robot links (x, y, z, qx, qy, qz, qw)
    object_poses: np.ndarray  # (T, N, 7) world poses of the objects, left to right
    joint_names: list[str] = field(default_factory=list)
    link_names: list[str] = field(default_factory=list)
    link_parents: list[str | None] = field(default_factory=list)
    urdf: str = ""

    @property
    def num_frames(self) -> int:
        """Number of recorded time steps."""
        return int(self.times_ns.shape[0])

"""What the simulator, the file formats and the viewers all speak of: the robot's joints and
description, and the actions (the study's 12, and a project's verbs, ``pipeline.registry``). Below both ``sim``
and ``formats``; imports no simulator."""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from itertools import product

import numpy as np

from pipeline import registry
from pipeline.config import POSITIONS, Side, Speed, Verb, position_index
from pipeline.language import SPEED_OF

ARM_JOINTS: tuple[str, ...] = ("l_shoulder_z", "l_shoulder_y", "l_arm_x", "l_elbow_y", "l_wrist_z")
"""The five joints of the left arm the study uses, in the order of every joint vector."""


def urdf_path() -> str:
    """Path of the robot's URDF inside the installed package."""
    return str(resources.files("pipeline.sim") / "assets" / "nico.urdf")


def urdf_text() -> str:
    """The robot's URDF, as logged to ``/robot_description``."""
    return (resources.files("pipeline.sim") / "assets" / "nico.urdf").read_text()


RANDOMISATION_FACTS: tuple[str, ...] = (
    "light_direction", "light_intensity", "light_colour", "table_colour", "table_texture", "camera_position",
    "camera_rotation", "object_scale", "object_mass", "object_friction",
)
"""What a randomised episode drew of its scene (``pipeline.sim.randomise.Randomisation``'s fields), as its record and
its dataset's ``pvae.*`` columns name them."""

VERB_ORDER: tuple[Verb, ...] = tuple(v for v in registry.VERB_SPECS if registry.is_built_in("verbs", v))
"""The built-in verbs, in the original corpus's order (a project's own follow them in ``registry.VERB_SPECS``)."""
SIDE_ORDER: tuple[Side, ...] = POSITIONS[2]
SPEED_ORDER: tuple[Speed, ...] = ("slow", "fast")


@dataclass(frozen=True)
class ActionSpec:
    """One of the 12 actions, e.g. ``ActionSpec("push", "left", "slow")`` = PUSH-LEFT-SLOWLY."""

    verb: Verb
    side: Side
    speed: Speed

    @property
    def name(self) -> str:
        """The action as the paper writes it, e.g. ``PUSH-LEFT-SLOWLY``."""
        return f"{self.verb}-{self.side}-{SPEED_OF[self.speed]}".upper()

    @property
    def direction(self) -> np.ndarray:
        """Unit vector (x, y) in which the target object must move: the verb's direction (``pipeline.registry``).

        Away from the robot is +x (PUSH), towards it -x (PULL), left +y. Outwards (SLIDE) is away from the row's
        middle: the left object further left, the right one further right, never into the other; in a row of
        more, an object of the left half (and the middle one) goes left, one of the right half right. Inwards is
        the opposite.
        """
        motion = registry.VERB_SPECS[self.verb].direction
        if motion in _FIXED:
            return np.array(_FIXED[motion])
        outwards = 1.0 if self.side in SLIDES_LEFT else -1.0
        return np.array([0.0, outwards if motion == "outwards" else -outwards])

    def target(self, objects: int) -> int:
        """Which of ``objects`` objects in a row (0: the robot's left) the action moves."""
        return position_index(self.side, objects)


SLIDES_LEFT = frozenset({"left", "centre-left", "middle"})
_FIXED = {"away": (1.0, 0.0), "towards": (-1.0, 0.0), "left": (0.0, 1.0), "right": (0.0, -1.0)}


def all_actions(verbs=None, sides=SIDE_ORDER, speeds=SPEED_ORDER) -> list[ActionSpec]:
    """Actions in the original corpus's order: speed, then side, then verb (``verbs`` None: every verb of the
    registry, the built-in ones first)."""
    return [ActionSpec(v, s, sp) for sp, s, v in product(speeds, sides, tuple(registry.VERB_SPECS) if verbs is None
                                                          else verbs)]

"""The objects on the table: a shape of the registry in a colour of the registry.

A shape is built from pybullet primitives (boxes, cylinders, spheres), so scenes need no mesh files and render
quickly, or loaded from a URDF file (``pipeline.registry.ShapeSpec``). A primitive shape has a visual model (what
the camera sees) and a collision box that stays upright when pushed (a toy duck must slide, not roll); a URDF's
own collision model moves it. The built-in shapes are sized like NICO's toys: a few centimetres, about 4 cm tall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

from pipeline import language, registry
from pipeline.errors import PipelineError
from pipeline.registry import Part
from pipeline.sim.bullet import pybullet as p

RGBA = tuple[float, float, float, float]


@dataclass(frozen=True)
class ObjectSpec:
    """A concrete object: its shape and colour, and the word that names it in descriptions."""

    word: str
    shape: str
    colour: str
    scale: float = 1.0  # size factor of the shape (domain randomisation)

    @classmethod
    def named(cls, word: str, named_by: language.NamedBy, shape: str = "cube", colour: str = "yellow") -> ObjectSpec:
        """The object a description's name stands for (``red`` -> red cube, ``duck`` -> yellow duck, ``red cup``)."""
        colour, shape = language.object_parts(word, named_by, shape=shape, colour=colour)
        return cls(word=word, shape=shape, colour=colour)

    @property
    def half_extents(self) -> tuple[float, float, float]:
        """Half extents of the upright collision box, or of a URDF's bounding box, at rest (m)."""
        shape = registry.SHAPE_SPECS[self.shape]
        if shape.urdf is not None:
            return self._urdf().half
        return tuple(h * self.scale for h in shape.collision)

    @property
    def centre_offset(self) -> tuple[float, float, float] | None:
        """Where a URDF's bounding box centre sits from the position pybullet reports for it (its base's centre of
        mass), in the body's frame; None for a primitive shape, whose box centre is that position."""
        return self._urdf().centre if registry.SHAPE_SPECS[self.shape].urdf is not None else None

    def _urdf(self) -> UrdfBox:
        shape = registry.SHAPE_SPECS[self.shape]
        return _urdf_box(str(shape.urdf_file), shape.scale * self.scale)

    def parts(self) -> tuple[Part, ...]:
        """The visual parts of a primitive shape at the object's scale."""
        visual = tuple(registry.SHAPE_SPECS[self.shape].parts)
        if self.scale == 1.0:
            return visual
        k = self.scale
        return tuple(part.model_copy(update={part.kind: [v * k for v in part.size], "at": [v * k for v in part.at]})
                     for part in visual)


def spawn(client: int, spec: ObjectSpec, xy: tuple[float, float], yaw: float, table_height: float,
          mass: float, friction: float) -> int:
    """Create the object on the table top and return its body id."""
    rgba = registry.COLOUR_SPECS[spec.colour].rgba
    if registry.SHAPE_SPECS[spec.shape].urdf is not None:
        body = _spawn_urdf(client, spec, xy, yaw, table_height, mass, rgba)
    else:
        body = _spawn_parts(client, spec, xy, yaw, table_height, mass, rgba)
    p.changeDynamics(body, -1, lateralFriction=friction, spinningFriction=0.001, physicsClientId=client)
    return body


def _spawn_parts(client: int, spec: ObjectSpec, xy: tuple[float, float], yaw: float, table_height: float,
                 mass: float, rgba: RGBA) -> int:
    parts = spec.parts()
    hx, hy, hz = spec.half_extents
    # The body's origin is the collision box's centre; visual parts are given from the table top.
    visual = p.createVisualShapeArray(
        shapeTypes=[_GEOM[part.kind] for part in parts],
        halfExtents=[part.size if part.kind == "box" else (0, 0, 0) for part in parts],
        radii=[part.size[0] if part.kind != "box" else 0 for part in parts],
        lengths=[part.size[1] if part.kind == "cylinder" else 0 for part in parts],
        rgbaColors=[_shade(rgba, part.shade) for part in parts],
        visualFramePositions=[(x, y, z - hz) for x, y, z in (part.at for part in parts)],
        visualFrameOrientations=[p.getQuaternionFromEuler(part.euler) for part in parts],
        physicsClientId=client,
    )
    collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=spec.half_extents, physicsClientId=client)
    return p.createMultiBody(
        baseMass=mass,
        baseCollisionShapeIndex=collision,
        baseVisualShapeIndex=visual,
        basePosition=(xy[0], xy[1], table_height + hz),
        baseOrientation=p.getQuaternionFromEuler((0.0, 0.0, yaw)),
        physicsClientId=client,
    )


def _spawn_urdf(client: int, spec: ObjectSpec, xy: tuple[float, float], yaw: float, table_height: float,
                mass: float, rgba: RGBA) -> int:
    """A URDF shape, its bounding box centred on ``xy`` and resting on the table, in the object's colour."""
    shape = registry.SHAPE_SPECS[spec.shape]
    cx, cy, bottom = spec._urdf().origin
    c, s = math.cos(yaw), math.sin(yaw)  # the origin's offset from the box's centre turns with the object
    position = (xy[0] - (c * cx - s * cy), xy[1] - (s * cx + c * cy), table_height - bottom)
    body = p.loadURDF(str(shape.urdf_file), basePosition=position, baseOrientation=p.getQuaternionFromEuler(
        (0.0, 0.0, yaw)), globalScaling=shape.scale * spec.scale, physicsClientId=client)
    p.changeDynamics(body, -1, mass=mass, physicsClientId=client)
    for link in range(-1, p.getNumJoints(body, physicsClientId=client)):
        p.changeVisualShape(body, link, rgbaColor=rgba, physicsClientId=client)
    return body


class ShapeError(PipelineError):
    """A shape's URDF file that pybullet cannot load (the file and pybullet's reason named)."""


@dataclass(frozen=True)
class UrdfBox:
    """A URDF measured at one scale, at rest at the origin (m)."""

    half: tuple[float, float, float]  # half extents of its bounding box
    origin: tuple[float, float, float]  # the box centre's x, y and the box bottom's z, from the URDF's origin
    centre: tuple[float, float, float]  # the box centre from the base's centre of mass (what pybullet reports)


@cache
def _urdf_box(urdf: str, scale: float) -> UrdfBox:
    """Measured once per file and scale, in a client of its own (Bullet's collision margin does not scale, so
    each scale is measured, not scaled)."""
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(urdf, globalScaling=scale, physicsClientId=client)
        low, high = p.getAABB(body, physicsClientId=client)
        mass_centre, _ = p.getBasePositionAndOrientation(body, physicsClientId=client)
    except p.error as err:
        raise ShapeError(f"{urdf}: pybullet cannot load it ({str(err).strip().splitlines()[0]})") from None
    finally:
        p.disconnect(client)
    centre = tuple((lo + h) / 2 for lo, h in zip(low, high, strict=True))
    return UrdfBox(tuple((h - lo) / 2 for lo, h in zip(low, high, strict=True)), (centre[0], centre[1], low[2]),
                   tuple(c - m for c, m in zip(centre, mass_centre, strict=True)))


_GEOM = {"box": p.GEOM_BOX, "cylinder": p.GEOM_CYLINDER, "sphere": p.GEOM_SPHERE}


def _shade(rgba: RGBA, factor: float) -> RGBA:
    r, g, b, a = rgba
    return (r * factor, g * factor, b * factor, a)

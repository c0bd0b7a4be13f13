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
        """The object a description word stands for (``red`` -> red cube, ``duck`` -> yellow duck)."""
        if named_by == "colour":
            return cls(word=word, shape=shape, colour=word)
        return cls(word=word, shape=word, colour=colour)

    @property
    def half_extents(self) -> tuple[float, float, float]:
        """Half extents of the upright collision box, or of a URDF's bounding box, at rest (m)."""
        shape = registry.SHAPES[self.shape]
        if shape.urdf is not None:
            return tuple(h * self.scale for h in _urdf_box(str(shape.urdf_file), shape.scale)[0])
        return tuple(h * self.scale for h in shape.collision)

    def parts(self) -> tuple[Part, ...]:
        """The visual parts of a primitive shape at the object's scale."""
        visual = tuple(registry.SHAPES[self.shape].parts)
        if self.scale == 1.0:
            return visual
        k = self.scale
        return tuple(part.model_copy(update={part.kind: [v * k for v in part.size], "at": [v * k for v in part.at]})
                     for part in visual)


def spawn(client: int, spec: ObjectSpec, xy: tuple[float, float], yaw: float, table_height: float,
          mass: float, friction: float) -> int:
    """Create the object on the table top and return its body id."""
    rgba = registry.COLOURS[spec.colour].rgba
    if registry.SHAPES[spec.shape].urdf is not None:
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
    shape = registry.SHAPES[spec.shape]
    _, (cx, cy, bottom) = _urdf_box(str(shape.urdf_file), shape.scale)
    k = spec.scale
    c, s = math.cos(yaw), math.sin(yaw)  # the origin's offset from the box's centre turns with the object
    position = (xy[0] - k * (c * cx - s * cy), xy[1] - k * (s * cx + c * cy), table_height - k * bottom)
    body = p.loadURDF(str(shape.urdf_file), basePosition=position, baseOrientation=p.getQuaternionFromEuler(
        (0.0, 0.0, yaw)), globalScaling=shape.scale * k, physicsClientId=client)
    p.changeDynamics(body, -1, mass=mass, physicsClientId=client)
    for link in range(-1, p.getNumJoints(body, physicsClientId=client)):
        p.changeVisualShape(body, link, rgbaColor=rgba, physicsClientId=client)
    return body


@cache
def _urdf_box(urdf: str, scale: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """A URDF's half extents at ``scale``, and where its origin sits from the box: the box centre's x, y and its
    bottom's z, each relative to the origin (measured once per file in a client of its own)."""
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(urdf, globalScaling=scale, physicsClientId=client)
        low, high = p.getAABB(body, physicsClientId=client)
    finally:
        p.disconnect(client)
    half = tuple((h - lo) / 2 for lo, h in zip(low, high, strict=True))
    return half, ((low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2])


_GEOM = {"box": p.GEOM_BOX, "cylinder": p.GEOM_CYLINDER, "sphere": p.GEOM_SPHERE}


def _shade(rgba: RGBA, factor: float) -> RGBA:
    r, g, b, a = rgba
    return (r * factor, g * factor, b * factor, a)

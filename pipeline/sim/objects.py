"""The objects on the table: colours and compound-primitive shapes.

Every shape is built from pybullet primitives (boxes, cylinders, spheres), so scenes need no
mesh files and render quickly. Each shape has a visual model (what the camera sees) and a
collision model that stays upright when pushed (a toy duck must slide, not roll). Shapes are
sized like NICO's toys: a few centimetres, about 4 cm tall.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline import language
from pipeline.sim.bullet import pybullet as p

RGBA = tuple[float, float, float, float]

COLOUR_RGBA: dict[str, RGBA] = {
    "red": (0.85, 0.10, 0.10, 1.0),
    "green": (0.10, 0.70, 0.15, 1.0),
    "blue": (0.10, 0.20, 0.85, 1.0),
    "yellow": (0.95, 0.85, 0.10, 1.0),
    "cyan": (0.10, 0.80, 0.85, 1.0),
    "violet": (0.55, 0.15, 0.80, 1.0),
    "orange": (0.95, 0.50, 0.05, 1.0),
    "pink": (0.95, 0.45, 0.65, 1.0),
    "white": (0.95, 0.95, 0.95, 1.0),
    "black": (0.08, 0.08, 0.08, 1.0),
    "brown": (0.45, 0.25, 0.10, 1.0),
    "grey": (0.50, 0.50, 0.50, 1.0),
}


@dataclass(frozen=True)
class Part:
    """One primitive of a shape, placed in the object's frame (origin on the table, z up)."""

    kind: str  # "box" (size = half extents), "cylinder" (radius, height), "sphere" (radius,)
    size: tuple[float, ...]
    position: tuple[float, float, float]
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shade: float = 1.0  # multiplies the object's colour, to give parts contrast


@dataclass(frozen=True)
class Shape:
    """A toy: visual parts and an upright collision box (half extents) resting on the table."""

    visual: tuple[Part, ...]
    half_extents: tuple[float, float, float]


def _box(hx: float, hy: float, hz: float, x: float = 0.0, y: float = 0.0, z: float = 0.0, **kw) -> Part:
    return Part("box", (hx, hy, hz), (x, y, z), **kw)


def _cyl(r: float, h: float, x: float = 0.0, y: float = 0.0, z: float = 0.0, **kw) -> Part:
    return Part("cylinder", (r, h), (x, y, z), **kw)


def _ball(r: float, x: float = 0.0, y: float = 0.0, z: float = 0.0, **kw) -> Part:
    return Part("sphere", (r,), (x, y, z), **kw)


_AXLE_X = (0.0, 1.5708, 0.0)  # a cylinder turned onto its side, axle along x

SHAPES: dict[str, Shape] = {
    "cube": Shape((_box(0.02, 0.02, 0.02, z=0.02),), (0.02, 0.02, 0.02)),
    "car": Shape(  # broadside to the camera: its length runs left-right
        (
            _box(0.018, 0.030, 0.009, z=0.017),
            _box(0.016, 0.016, 0.008, y=-0.003, z=0.034, shade=0.8),
            *(_cyl(0.008, 0.006, x=sx * 0.019, y=sy * 0.018, z=0.008, euler=_AXLE_X, shade=0.35)
              for sx in (-1, 1) for sy in (-1, 1)),
        ),
        (0.022, 0.030, 0.021),
    ),
    "duck": Shape(
        (
            _ball(0.019, z=0.019),
            _ball(0.012, x=0.010, z=0.043),
            _box(0.007, 0.005, 0.003, x=0.024, z=0.042, shade=0.6),
            _box(0.008, 0.004, 0.004, x=-0.020, z=0.026),
        ),
        (0.020, 0.019, 0.027),
    ),
    "cup": Shape(
        (
            _cyl(0.019, 0.036, z=0.018),
            _cyl(0.016, 0.002, z=0.0365, shade=0.5),
            _box(0.004, 0.003, 0.012, y=-0.023, z=0.020),
        ),
        (0.019, 0.026, 0.018),
    ),
    "glass": Shape(
        (
            _cyl(0.013, 0.004, z=0.002),
            _cyl(0.004, 0.018, z=0.013),
            _cyl(0.016, 0.030, z=0.037, shade=0.85),
        ),
        (0.016, 0.016, 0.026),
    ),
    "house": Shape(
        (
            _box(0.020, 0.020, 0.016, z=0.016),
            _box(0.0142, 0.023, 0.0142, z=0.032, euler=(0.0, 0.7854, 0.0), shade=0.55),  # ridge left-right
            _box(0.001, 0.006, 0.010, x=-0.0205, z=0.010, shade=0.4),  # door, facing the robot
        ),
        (0.021, 0.023, 0.022),
    ),
    "lego": Shape(
        (
            _box(0.031, 0.016, 0.012, z=0.012),
            *(_cyl(0.0048, 0.006, x=-0.0235 + 0.0157 * i, y=sy * 0.0079, z=0.027)
              for i in range(4) for sy in (-1, 1)),
        ),
        (0.031, 0.016, 0.015),
    ),
    "can": Shape((_cyl(0.018, 0.045, z=0.0225), _cyl(0.0182, 0.003, z=0.044, shade=0.6)), (0.018, 0.018, 0.0225)),
}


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
        """Half extents of the upright collision box (m)."""
        return tuple(h * self.scale for h in SHAPES[self.shape].half_extents)

    def parts(self) -> tuple[Part, ...]:
        """The visual parts at the object's scale."""
        if self.scale == 1.0:
            return SHAPES[self.shape].visual
        k = self.scale
        return tuple(Part(part.kind, tuple(v * k for v in part.size), tuple(v * k for v in part.position), part.euler,
                          part.shade) for part in SHAPES[self.shape].visual)


def spawn(client: int, spec: ObjectSpec, xy: tuple[float, float], yaw: float, table_height: float,
          mass: float, friction: float) -> int:
    """Create the object on the table top and return its body id."""
    parts = spec.parts()
    rgba = COLOUR_RGBA[spec.colour]
    hx, hy, hz = spec.half_extents
    # The body's origin is the collision box's centre; visual parts are given from the table top.
    visual = p.createVisualShapeArray(
        shapeTypes=[_GEOM[part.kind] for part in parts],
        halfExtents=[part.size if part.kind == "box" else (0, 0, 0) for part in parts],
        radii=[part.size[0] if part.kind != "box" else 0 for part in parts],
        lengths=[part.size[1] if part.kind == "cylinder" else 0 for part in parts],
        rgbaColors=[_shade(rgba, part.shade) for part in parts],
        visualFramePositions=[(x, y, z - hz) for x, y, z in (part.position for part in parts)],
        visualFrameOrientations=[p.getQuaternionFromEuler(part.euler) for part in parts],
        physicsClientId=client,
    )
    collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=spec.half_extents, physicsClientId=client)
    body = p.createMultiBody(
        baseMass=mass,
        baseCollisionShapeIndex=collision,
        baseVisualShapeIndex=visual,
        basePosition=(xy[0], xy[1], table_height + hz),
        baseOrientation=p.getQuaternionFromEuler((0.0, 0.0, yaw)),
        physicsClientId=client,
    )
    p.changeDynamics(body, -1, lateralFriction=friction, spinningFriction=0.001, physicsClientId=client)
    return body


_GEOM = {"box": p.GEOM_BOX, "cylinder": p.GEOM_CYLINDER, "sphere": p.GEOM_SPHERE}


def _shade(rgba: RGBA, factor: float) -> RGBA:
    r, g, b, a = rgba
    return (r * factor, g * factor, b * factor, a)

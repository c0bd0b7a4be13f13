"""Domain randomisation: the light, the table, the camera and the objects' size, mass and friction of one episode.

An episode draws each setting of its dataset's ``randomise`` (:class:`~pipeline.config.RandomiseConfig`) from its
own seed, each in a random stream of its own, apart from the stream of the objects' pose jitter and the stroke's
deviation: a dataset without randomisation records the bytes it did before randomisation existed, and turning one
setting on leaves every other draw of every episode as it was. The drawn values are kept in the episode's record
(MCAP) and in the dataset's ``pvae.*`` columns; every value is a float32 number, so the columns hold it exactly and
a replay from the dataset builds the very scene that was recorded.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from pipeline.config import RandomiseConfig
from pipeline.errors import PipelineError

LIGHT_DIRECTION = (0.4, 0.6, 1.0)  # TinyRenderer's light, towards it from the scene
LIGHT_PARTS = {"lightAmbientCoeff": 0.6, "lightDiffuseCoeff": 0.35, "lightSpecularCoeff": 0.05}  # pybullet's defaults
TEXTURE_SIZE = 128  # pixels of a side of the table's wood grain

Vector = tuple[float, ...]


@dataclass(frozen=True)
class Randomisation:
    """The drawn values of one episode (None: not randomised, the scene's fixed value)."""

    light_direction: Vector | None = None  # unit vector towards the light
    light_intensity: float | None = None  # factor on the light's ambient, diffuse and specular parts
    light_colour: Vector | None = None  # RGB in [0, 1]
    table_colour: Vector | None = None  # RGB in [0, 1]
    table_texture: int | None = None  # the seed of the table's wood grain
    camera_position: Vector | None = None  # offset of the head camera in the world (m)
    camera_rotation: Vector | None = None  # turn about the camera's forward, left and up axes (degrees)
    object_scale: Vector | None = None  # per object, in the scene's order
    object_mass: Vector | None = None  # per object (kg)
    object_friction: Vector | None = None  # per object

    def facts(self) -> dict[str, Any]:
        """The drawn values as JSON-ready numbers and lists, in field order (the episode's record and columns)."""
        return {key: list(value) if isinstance(value, tuple) else value
                for key, value in asdict(self).items() if value is not None}

    @classmethod
    def from_facts(cls, facts: dict[str, Any] | None, objects: int = 2) -> Randomisation | None:
        """The inverse of :meth:`facts`, from an episode's record or its dataset row (other keys are ignored);
        None where nothing was randomised. A value of the wrong kind or length is a :class:`RandomisationError`."""
        if not facts:
            return None
        values = {}
        for field in fields(cls):
            value = facts.get(field.name)
            if value is not None:
                values[field.name] = _fact(field.name, value, objects)
        return cls(**values) if values else None

    def renderer_light(self) -> dict[str, Any]:
        """The light's keyword arguments of ``getCameraImage`` (all of them: the drawn ones and the defaults)."""
        factor = 1.0 if self.light_intensity is None else self.light_intensity
        return {"lightDirection": list(self.light_direction or LIGHT_DIRECTION),
                "lightColor": list(self.light_colour or (1.0, 1.0, 1.0)),
                **{key: value * factor for key, value in LIGHT_PARTS.items()}}


STREAMS = {"light_direction_deg": 0, "light_intensity": 1, "light_colour": 2, "table_colour": 3, "table_texture": 4,
           "camera_position_m": 5, "camera_rotation_deg": 6, "object_scale": 7, "object_mass": 8, "object_friction": 9}
"""Each setting's random stream (``SeedSequence(seed, spawn_key=(1, id))``): fixed numbers, so adding or moving a
setting leaves every other draw of every episode as it was."""


class RandomisationError(PipelineError):
    """An episode's recorded randomisation that cannot be a scene's (a damaged record or dataset row)."""


SCALARS = ("light_intensity", "table_texture")
PER_OBJECT = ("object_scale", "object_mass", "object_friction")


def _fact(name: str, value: Any, objects: int) -> float | int | Vector:
    want = 1 if name in SCALARS else objects if name in PER_OBJECT else 3
    values = list(value) if isinstance(value, list | tuple | np.ndarray) else [value]
    if len(values) != want or (name in SCALARS) != (not isinstance(value, list | tuple | np.ndarray)) or not all(
            isinstance(v, int | float | np.number) and not isinstance(v, bool) for v in values):
        raise RandomisationError(f"randomisation.{name}: {value!r} is not {want} number(s)")
    if name == "table_texture":
        return int(values[0])
    return float(values[0]) if name in SCALARS else tuple(float(v) for v in values)


def draw(config: RandomiseConfig | None, seed: int, objects: int, table_rgb: Vector) -> Randomisation | None:
    """The randomisation of the episode drawn with ``seed``, for ``objects`` objects on a table of ``table_rgb``;
    None when ``config`` randomises nothing.

    The arithmetic is Python's floats and libm's functions (as pybullet's own), never numpy's vectorised
    transcendentals or BLAS, whose kernels differ by CPU: the draws are the same bytes on every machine."""
    if config is None or not config.active:
        return None

    def stream(name: str) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1, STREAMS[name])))

    def uniform(name: str, low: float, high: float, size: int) -> list[float]:
        return [float(v) for v in stream(name).uniform(low, high, size)]

    out: dict[str, Any] = {}
    if config.light_direction_deg is not None:
        azimuth, elevation = (v * config.light_direction_deg for v in uniform("light_direction_deg", -1, 1, 2))
        out["light_direction"] = _turned(LIGHT_DIRECTION, azimuth, elevation)
    if config.light_intensity is not None:
        out["light_intensity"] = uniform("light_intensity", *config.light_intensity, 1)[0]
    if config.light_colour is not None:
        out["light_colour"] = [1.0 - v for v in uniform("light_colour", 0, config.light_colour, 3)]
    if config.table_colour is not None:
        shifts = uniform("table_colour", -1, 1, 3)
        out["table_colour"] = [min(max(c + v * config.table_colour, 0.0), 1.0) for c, v in zip(table_rgb, shifts, strict=True)]
    if config.table_texture:
        out["table_texture"] = int(stream("table_texture").integers(2**31))
    if config.camera_position_m is not None:
        out["camera_position"] = [v * config.camera_position_m for v in uniform("camera_position_m", -1, 1, 3)]
    if config.camera_rotation_deg is not None:
        out["camera_rotation"] = [v * config.camera_rotation_deg for v in uniform("camera_rotation_deg", -1, 1, 3)]
    for name in PER_OBJECT:
        if getattr(config, name) is not None:
            out[name] = uniform(name, *getattr(config, name), objects)
    return Randomisation(**{key: value if key == "table_texture" else _f32(value) for key, value in out.items()})


def wood_grain(seed: int, rgb: Vector) -> np.ndarray:
    """A table top's texture: wavy grain lines in shades of ``rgb``, (size, size, 3) uint8, drawn from ``seed``
    (its sines by libm, as :func:`draw`'s)."""
    rng = np.random.default_rng(seed)
    size = TEXTURE_SIZE
    wobble = np.cumsum(rng.normal(0, 1, size)) / math.sqrt(size) * rng.uniform(0.02, 0.1)
    frequency, phase = rng.uniform(6, 20), rng.uniform()
    noise = rng.normal(0, 0.03, (size, size))
    lines = np.array([[math.sin(2 * math.pi * (frequency * (j / (size - 1) + float(wobble[i])) + phase))
                       for j in range(size)] for i in range(size)])
    shade = 0.8 + 0.2 * lines + noise
    return (np.clip(shade[..., None] * np.asarray(rgb), 0, 1) * 255).round().astype(np.uint8)


def camera_frame(eye: np.ndarray, rotation: np.ndarray, randomisation: Randomisation | None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The head camera's position (moved along the world's axes) and rotation (columns forward, left, up; turned
    about its own axes) after the drawn jitter."""
    if randomisation is None:
        return eye, rotation
    if randomisation.camera_position is not None:
        eye = eye + np.asarray(randomisation.camera_position)
    if randomisation.camera_rotation is not None:
        rotation = np.array(_product(rotation.tolist(), _rotation(*(math.radians(v) for v in randomisation.camera_rotation))))
    return eye, rotation


def _turned(direction: Vector, azimuth_deg: float, elevation_deg: float) -> list[float]:
    """``direction`` turned in azimuth and elevation, the elevation kept within 10-90 degrees (a light from above)."""
    x, y, z = direction
    norm = math.sqrt(x * x + y * y + z * z)
    azimuth = math.atan2(y, x) + math.radians(azimuth_deg)
    elevation = min(max(math.asin(z / norm) + math.radians(elevation_deg), math.radians(10)), math.radians(90))
    return [math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation)]


def _rotation(roll: float, pitch: float, yaw: float) -> list[list[float]]:
    """Rotation about x (forward), then y (left), then z (up), in the camera's own frame."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    rx = [[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]]
    ry = [[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]]
    rz = [[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]]
    return _product(rz, _product(ry, rx))


def _product(a: list[list[float]], b: list[list[float]]) -> list[list[float]]:
    """3x3 matrix product in Python floats, summed in a fixed order (no BLAS kernel chosen by the CPU)."""
    return [[a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j] for j in range(3)] for i in range(3)]


def _f32(value: Any) -> float | Vector:
    """Rounded to the nearest float32 (what the dataset's columns hold): a float, or a tuple of them."""
    rounded = np.asarray(value, np.float32)
    return tuple(float(v) for v in rounded) if rounded.ndim else float(rounded)

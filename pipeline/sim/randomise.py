"""Domain randomisation: the light, the table, the camera and the objects' size, mass and friction of one episode.

An episode draws each setting of its dataset's ``randomise`` (:class:`~pipeline.config.RandomiseConfig`) from its
own seed, each in a random stream of its own, apart from the stream of the objects' pose jitter and the stroke's
deviation: a dataset without randomisation records the bytes it did before randomisation existed, and turning one
setting on leaves every other draw of every episode as it was. The drawn values are kept in the episode's record
(MCAP) and in the dataset's ``pvae.*`` columns; every value is a float32 number, so the columns hold it exactly and
a replay from the dataset builds the very scene that was recorded.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from pipeline.config import RandomiseConfig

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

    @property
    def lights(self) -> bool:
        """Whether any part of the light is randomised (then every light setting is passed to the renderer)."""
        return any(v is not None for v in (self.light_direction, self.light_intensity, self.light_colour))

    def facts(self) -> dict[str, Any]:
        """The drawn values as JSON-ready numbers and lists, in field order (the episode's record and columns)."""
        return {key: list(value) if isinstance(value, tuple) else value
                for key, value in asdict(self).items() if value is not None}

    @classmethod
    def from_facts(cls, facts: dict[str, Any] | None) -> Randomisation | None:
        """The inverse of :meth:`facts`, from an episode's record or its dataset row (other keys are ignored);
        None where nothing was randomised."""
        if not facts:
            return None
        values = {}
        for field in fields(cls):
            value = facts.get(field.name)
            if value is not None:
                values[field.name] = int(value) if field.name == "table_texture" else (
                    tuple(float(v) for v in value) if isinstance(value, list | tuple | np.ndarray) else float(value))
        return cls(**values) if values else None

    def renderer_light(self) -> dict[str, Any]:
        """The light's keyword arguments of ``getCameraImage`` (all of them: the drawn ones and the defaults)."""
        factor = 1.0 if self.light_intensity is None else self.light_intensity
        return {"lightDirection": list(self.light_direction or LIGHT_DIRECTION),
                "lightColor": list(self.light_colour or (1.0, 1.0, 1.0)),
                **{key: value * factor for key, value in LIGHT_PARTS.items()}}


def draw(config: RandomiseConfig | None, seed: int, objects: int, table_rgb: Vector) -> Randomisation | None:
    """The randomisation of the episode drawn with ``seed``, for ``objects`` objects on a table of ``table_rgb``;
    None when ``config`` randomises nothing."""
    if config is None or not config.active:
        return None
    streams = {name: np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1, i)))
               for i, name in enumerate(type(config).model_fields)}
    uniform = lambda name, low, high, size=None: streams[name].uniform(low, high, size)  # noqa: E731
    out: dict[str, Any] = {}
    if config.light_direction_deg is not None:
        out["light_direction"] = _turned(LIGHT_DIRECTION, *uniform("light_direction_deg", -1, 1, 2)
                                         * config.light_direction_deg)
    if config.light_intensity is not None:
        out["light_intensity"] = uniform("light_intensity", *config.light_intensity)
    if config.light_colour is not None:
        out["light_colour"] = 1.0 - uniform("light_colour", 0, config.light_colour, 3)
    if config.table_colour is not None:
        out["table_colour"] = np.clip(np.asarray(table_rgb) + uniform("table_colour", -1, 1, 3) * config.table_colour,
                                      0, 1)
    if config.table_texture:
        out["table_texture"] = int(streams["table_texture"].integers(2**31))
    if config.camera_position_m is not None:
        out["camera_position"] = uniform("camera_position_m", -1, 1, 3) * config.camera_position_m
    if config.camera_rotation_deg is not None:
        out["camera_rotation"] = uniform("camera_rotation_deg", -1, 1, 3) * config.camera_rotation_deg
    for name in ("object_scale", "object_mass", "object_friction"):
        if getattr(config, name) is not None:
            out[name] = uniform(name, *getattr(config, name), objects)
    return Randomisation(**{key: value if key == "table_texture" else _f32(value) for key, value in out.items()})


def wood_grain(seed: int, rgb: Vector) -> np.ndarray:
    """A table top's texture: wavy grain lines in shades of ``rgb``, (size, size, 3) uint8, drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    size = TEXTURE_SIZE
    across = np.linspace(0, 1, size)
    wobble = np.cumsum(rng.normal(0, 1, (size, 1)), axis=0) / np.sqrt(size) * rng.uniform(0.02, 0.1)
    lines = np.sin(2 * np.pi * (rng.uniform(6, 20) * (across[None, :] + wobble) + rng.uniform()))
    shade = 0.8 + 0.2 * lines + rng.normal(0, 0.03, (size, size))
    return (np.clip(shade[..., None] * np.asarray(rgb), 0, 1) * 255).round().astype(np.uint8)


def camera_frame(eye: np.ndarray, rotation: np.ndarray, randomisation: Randomisation | None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The head camera's position and rotation (columns forward, left, up) after the drawn jitter."""
    if randomisation is None:
        return eye, rotation
    if randomisation.camera_position is not None:
        eye = eye + np.asarray(randomisation.camera_position)
    if randomisation.camera_rotation is not None:
        rotation = rotation @ _rotation(*np.deg2rad(randomisation.camera_rotation))
    return eye, rotation


def _turned(direction: Vector, azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    x, y, z = np.asarray(direction) / np.linalg.norm(direction)
    azimuth = np.arctan2(y, x) + np.deg2rad(azimuth_deg)
    elevation = np.clip(np.arcsin(z) + np.deg2rad(elevation_deg), np.deg2rad(10), np.deg2rad(90))
    return np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation about x (forward), then y (left), then z (up), in the camera's own frame."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _f32(value: Any) -> float | Vector:
    """Rounded to the nearest float32 (what the dataset's columns hold): a float, or a tuple of them."""
    rounded = np.asarray(value, np.float32)
    return tuple(float(v) for v in rounded) if rounded.ndim else float(rounded)

"""The params of the recording side: the simulator, the datasets, their randomisation and the conversion."""

from __future__ import annotations

from typing import Any, ClassVar, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from pipeline import language, registry
from pipeline.config.base import Engine, Range, Strict

Speed = Literal["slow", "fast"]
Verb = str  # a verb of the registry: the built-in push, pull and slide, or one the params declare (pipeline/registry.py)
Side = Literal["left", "centre-left", "middle", "centre-right", "right"]

POSITIONS: dict[int, tuple[str, ...]] = {
    2: ("left", "right"),
    3: ("left", "middle", "right"),
    4: ("left", "centre-left", "centre-right", "right"),
}
"""The position words of the objects in a row of each size, from the robot's left to its right (the action's side)."""
NUMBER_WORDS = {2: "two", 3: "three", 4: "four"}


def position_index(side: str, count: int) -> int:
    """Where position ``side`` stands in a row of ``count`` objects (0: the robot's far left)."""
    return POSITIONS[count].index(side)


def positions_of(arrangement: str) -> tuple[str, ...]:
    """The position words of an arrangement's objects (``red+green+blue``: left, middle, right)."""
    return POSITIONS[len(arrangement.split("+"))]


class CameraConfig(Strict):
    """The egocentric head camera (mounted in the URDF's ``head_camera`` link)."""

    width: int = Field(160, ge=16, le=1920, description="image width in pixels")
    height: int = Field(120, ge=16, le=1080, description="image height in pixels")
    fov_deg: float = Field(48.0, gt=10, lt=170, description="vertical field of view")
    near: float = Field(0.03, gt=0, description="near clipping plane (m)")
    far: float = Field(2.0, gt=0, description="far clipping plane (m)")
    shadows: bool = Field(True, description="render shadows (TinyRenderer shadow map)")

    @model_validator(mode="after")
    def _planes(self) -> CameraConfig:
        if self.far <= self.near:
            raise ValueError("far must be greater than near")
        return self


class PhysicsConfig(Strict):
    """Simulation and recording rates and the arm's position controller."""

    physics_hz: int = Field(240, ge=60, le=2000, description="physics steps per second")
    fps: int = Field(20, ge=1, le=240, description="recorded frames per second")
    motor_force: float = Field(5.0, gt=0, description="max joint torque of the position controller (N m)")
    position_gain: float = Field(0.3, gt=0, le=1, description="position controller gain")
    settle_s: float = Field(0.25, ge=0, description="seconds simulated after the last frame before the check")

    @model_validator(mode="after")
    def _whole_substeps(self) -> PhysicsConfig:
        if self.physics_hz % self.fps:
            raise ValueError(f"physics_hz ({self.physics_hz}) must be a multiple of fps ({self.fps})")
        return self


class SceneConfig(Strict):
    """The table and the objects' nominal poses and their randomisation."""

    table_height: float = Field(0.34, gt=0, description="height of the table top (m)")
    object_x: float = Field(0.22, gt=0, description="nominal distance of the objects in front of the robot (m)")
    object_y: float = Field(0.08, gt=0, description="nominal offset of each of two objects from the midline (m)")
    rows: dict[int, list[float]] = Field({3: [0.12, 0.0, -0.12], 4: [0.165, 0.055, -0.055, -0.165]},
                                         description="nominal y of each object of a row of 3 and of 4, left to right "
                                                     "(m; within the left arm's reach, docs/simulation.md)")

    ADDED: ClassVar[dict[str, Any]] = {"rows": {3: [0.12, 0.0, -0.12], 4: [0.165, 0.055, -0.055, -0.165]}}

    @field_validator("rows")
    @classmethod
    def _rows(cls, rows: dict[int, list[float]]) -> dict[int, list[float]]:
        if sorted(rows) != [3, 4]:
            raise ValueError(f"a row of 3 and a row of 4, no other (got rows of {sorted(rows)})")
        for count, ys in rows.items():
            if len(ys) != count or any(a <= b for a, b in zip(ys, ys[1:], strict=False)):
                raise ValueError(f"row {count}: {count} y values from left to right, each less than the one before")
        return rows

    def object_ys(self, count: int) -> list[float]:
        """Nominal y of each of ``count`` objects (2 to 4; the datasets' ``objects_per_scene``), left to right."""
        return [self.object_y, -self.object_y] if count == 2 else list(self.rows[count])
    position_std: float = Field(0.004, ge=0, description="std of the Gaussian jitter of object x and y (m)")
    yaw_std_deg: float = Field(4.0, ge=0, description="std of the Gaussian jitter of object yaw (degrees)")
    object_mass: float = Field(0.05, gt=0, description="mass of each object (kg)")
    friction: float = Field(0.5, ge=0, description="lateral friction of table and objects")


class TrajectoryConfig(Strict):
    """Cartesian action primitives: where the hand starts and ends relative to the target."""

    steps_slow: int = Field(100, ge=4, description="time steps of a SLOWLY episode")
    steps_fast: int = Field(50, ge=4, description="time steps of a FAST episode")
    home: list[float] = Field(
        [0.0, 0.9, 0.25, 1.3, 0.0], min_length=5, max_length=5, description="start pose of the 5 arm joints (rad)"
    )
    contact_gap: float = Field(0.015, ge=0, description="gap between hand and object at the start point (m)")
    travel: float = Field(0.05, gt=0, description="distance the hand travels past first contact (m)")
    push_height: float = Field(0.022, gt=0, description="height of the hand centre above the table while moving an object (m)")
    hover_height: float = Field(0.10, gt=0, description="height above the table at which the hand approaches (m)")
    waypoint_std: float = Field(0.004, ge=0, description="std of the Gaussian deviation of start and end points (m)")
    approach_fraction: float = Field(0.35, gt=0, lt=1, description="share of the episode spent reaching the hover point")
    descend_fraction: float = Field(0.15, gt=0, lt=1, description="share spent descending to the start point")
    stroke_fraction: float = Field(0.40, gt=0, lt=1, description="share spent moving the object (the rest holds still)")

    @model_validator(mode="after")
    def _fractions(self) -> TrajectoryConfig:
        if self.approach_fraction + self.descend_fraction + self.stroke_fraction > 1:
            raise ValueError("approach_fraction + descend_fraction + stroke_fraction must not exceed 1")
        return self

    def steps(self, speed: Speed) -> int:
        """Time steps of an episode at ``speed``."""
        return self.steps_slow if speed == "slow" else self.steps_fast


class CheckConfig(Strict):
    """The outcome check every recorded episode must pass; a failed episode is re-drawn."""

    min_displacement: float = Field(0.02, gt=0, description="target must move at least this far in the commanded direction (m)")
    max_other_displacement: float = Field(0.005, gt=0, description="the other object must move less than this (m)")
    max_redraws: int = Field(20, ge=0, description="re-draws allowed per episode before the run fails")


EPISODES_PER_SHARD = 100  # convert.shards 0 on Ray: about 20 MB of dataset per task


class SimulateConfig(Strict):
    """Everything the ``simulate`` stage needs besides the dataset definition."""

    # Where episodes run changes no byte of them: these two are left out of the config hash (RUNTIME_FIELDS).
    engine: Engine = Field("local", description="record in local processes or on a Ray cluster")
    address: str | None = Field(None, description="ray: the cluster to join ('auto', 'host:port', 'ray://host:port'); "
                                "null starts a local Ray instance")

    camera: CameraConfig = CameraConfig()
    physics: PhysicsConfig = PhysicsConfig()
    scene: SceneConfig = SceneConfig()
    trajectory: TrajectoryConfig = TrajectoryConfig()
    check: CheckConfig = CheckConfig()


class RandomiseConfig(Strict):
    """Domain randomisation of a dataset's scenes: each setting a range an episode draws from uniformly (by its seed,
    pipeline/sim/randomise.py); left out (null), that part of the scene is the same in every episode."""


    light_direction_deg: float | None = Field(None, ge=0, le=80, description="the light turned from its default "
                                              "direction by up to this in azimuth and in elevation (degrees)")
    light_intensity: Range | None = Field(None, description="factor on the light's ambient, diffuse and specular parts")
    light_colour: float | None = Field(None, ge=0, le=1, description="each channel of the white light lowered by up "
                                       "to this")
    table_colour: float | None = Field(None, ge=0, le=1, description="each channel of the table's colour shifted by "
                                       "up to this either way")
    table_texture: bool = Field(False, description="a wood grain of its own on the table in every episode")
    camera_position_m: float | None = Field(None, ge=0, le=0.05, description="the head camera moved by up to this "
                                            "along each axis (m)")
    camera_rotation_deg: float | None = Field(None, ge=0, le=10, description="the head camera turned by up to this "
                                              "about each of its axes (degrees)")
    object_scale: Range | None = Field(None, description="each object's size multiplied by a factor in this range")
    object_mass: Range | None = Field(None, description="each object's mass (kg), for simulate.scene.object_mass")
    object_friction: Range | None = Field(None, description="each object's lateral friction, for "
                                          "simulate.scene.friction")

    @field_validator("light_intensity", "object_scale", "object_mass", "object_friction")
    @classmethod
    def _range(cls, value: Range | None, info: ValidationInfo) -> Range | None:
        if value is not None and not 0 < value[0] <= value[1]:
            raise ValueError(f"must be [low, high] with 0 < low <= high (got {list(value)})")
        if info.field_name == "object_scale" and value is not None and not 0.5 <= value[0] <= value[1] <= 2.0:
            raise ValueError(f"must lie within [0.5, 2] (got {list(value)})")
        return value

    @classmethod
    def standard(cls) -> RandomiseConfig:
        """Every part of the scene randomised over moderate ranges (``pvae simulate --randomise``)."""
        return cls(light_direction_deg=30.0, light_intensity=[0.8, 1.2], light_colour=0.15, table_colour=0.1,
                   table_texture=True, camera_position_m=0.005, camera_rotation_deg=1.5, object_scale=[0.9, 1.1],
                   object_mass=[0.04, 0.06], object_friction=[0.45, 0.55])

    @property
    def active(self) -> bool:
        """Whether it changes any part of the scene: a texture, a range, or a turn, shift or shade above 0."""
        return any(value is True or isinstance(value, list) or (isinstance(value, float) and value > 0)
                   for value in (getattr(self, name) for name in type(self).model_fields))


# every setting left out of the dumps while off: one added later keeps the config hash of the datasets made before it
RandomiseConfig.ADDED = {name: False if name == "table_texture" else None for name in RandomiseConfig.model_fields}


def _unknown_object(name: str, named_by: language.NamedBy) -> str:
    """The line for an object name outside the registry: which word, and where a new one is declared."""
    if named_by == "both":  # every colour with every shape is known: the name is not one of each
        return (f"unknown object {name!r}: named by both, an object is a colour and a shape ('red cup'; colours: "
                f"{', '.join(sorted(language.COLOURS))}; shapes: {', '.join(sorted(language.SHAPES))})")
    known = language.object_synonyms(named_by)
    return f"unknown {named_by} {name!r}; known: {', '.join(sorted(known))} (a new one is declared in the params' " \
           f"{named_by}s section)"


class DatasetConfig(Strict):
    """One dataset: which objects, how they are grouped and arranged, and how often each pattern is recorded."""

    named_by: language.NamedBy = Field("colour", description="whether descriptions name objects by colour, by shape, or "
                                       "by both ('red cup': objects that differ in colour and in shape)")
    groups: list[list[str]] = Field(description="object groups; an arrangement is different objects of one group "
                                    "in a row")
    objects_per_scene: int = Field(2, ge=2, le=max(POSITIONS), description="objects on the table in every scene, in "
                                   "a row from the robot's left to its right (docs/simulation.md)")
    arrangements: list[str] | None = Field(None, description="explicit arrangements ('left+right', or 'a+b+c' left to "
                                           "right) instead of every ordered choice of each group")
    colour: str = Field("yellow", description="colour of every object when named by shape")
    shape: str = Field("cube", description="shape of every object when named by colour")
    verbs: list[Verb] = Field(["push", "pull", "slide"], min_length=1, description="action types to record: verbs "
                              "of the registry (built-in, or declared in the params' verbs section)")
    sides: list[Side] = Field(["left", "right"], min_length=1, description="target objects to record, by position "
                              "(with more than 2 objects every position unless given)")
    speeds: list[Speed] = Field(["slow", "fast"], min_length=1, description="speeds to record")
    repetitions: int = Field(6, ge=1, description="recordings of each pattern")
    seed: int = Field(0, ge=0, description="base seed of the dataset's random draws")
    randomise: RandomiseConfig | None = Field(None, description="domain randomisation of the scenes (null: none)")

    ADDED: ClassVar[dict[str, Any]] = {"randomise": None, "objects_per_scene": 2}  # after the first recordings

    @model_validator(mode="before")
    @classmethod
    def _every_position_by_default(cls, data: Any) -> Any:
        count = data.get("objects_per_scene", 2) if isinstance(data, dict) else 2
        if isinstance(data, dict) and "sides" not in data and isinstance(count, int) and count in POSITIONS:
            data = {**data, "sides": list(POSITIONS[count])}
        return data

    @field_validator("randomise")
    @classmethod
    def _randomise_only_what_varies(cls, value: RandomiseConfig | None) -> RandomiseConfig | None:
        return value if value is not None and value.active else None  # `randomise: {}` records what none does

    @field_validator("verbs")
    @classmethod
    def _known_verbs(cls, verbs: list[str]) -> list[str]:
        for verb in verbs:
            if verb not in registry.VERB_SPECS:
                raise ValueError(f"unknown verb {verb!r}; known: {', '.join(registry.VERB_SPECS)} (a new one is declared "
                                 "in the params' verbs section)")
        if len(set(verbs)) != len(verbs):
            raise ValueError(f"a verb is given twice ({verbs})")
        return verbs

    @field_validator("groups")
    @classmethod
    def _groups(cls, groups: list[list[str]], info: ValidationInfo) -> list[list[str]]:
        named_by = info.data.get("named_by", "colour")
        known = language.object_synonyms(named_by)
        if not groups:
            raise ValueError("at least one group of objects is needed")
        for i, group in enumerate(groups):
            if len(group) < 2:
                raise ValueError(f"group {i} needs at least two objects (got {group})")
            if len(set(group)) != len(group):
                raise ValueError(f"group {i} names an object twice ({group})")
            for word in group:
                if word not in known:
                    raise ValueError(_unknown_object(word, named_by))
        return groups

    @model_validator(mode="after")
    def _known_objects(self) -> DatasetConfig:
        fixed_kind, fixed, known = (
            ("shape", self.shape, language.SHAPES) if self.named_by == "colour" else ("colour", self.colour, language.COLOURS)
        )
        if self.named_by != "both" and fixed not in known:
            raise ValueError(f"unknown {fixed_kind} {fixed!r}; known: {', '.join(sorted(known))} (a new one is "
                             f"declared in the params' {fixed_kind}s section)")
        for arrangement in self.arrangements or []:
            words = arrangement.split("+")
            if len(words) != self.objects_per_scene or len(set(words)) != len(words) or not set(words) <= set(
                    self.object_words):
                raise ValueError(f"arrangement {arrangement!r} must be {self.objects_per_scene} different objects of "
                                 "the groups joined by '+', from left to right")
        for i, group in enumerate(self.groups):
            if len(group) < self.objects_per_scene:
                raise ValueError(f"groups: group {i} needs at least {NUMBER_WORDS[self.objects_per_scene]} objects, one per "
                                 f"place in the row of objects_per_scene (got {group})")
        wrong = [side for side in self.sides if side not in POSITIONS[self.objects_per_scene]]
        if wrong:
            raise ValueError(f"sides: {wrong[0]!r} is no position of {self.objects_per_scene} objects "
                             f"({', '.join(POSITIONS[self.objects_per_scene])})")
        return self

    @property
    def object_words(self) -> list[str]:
        """Every object word of the dataset, in group order, once each."""
        return list(dict.fromkeys(w for group in self.groups for w in group))


class ConvertConfig(Strict):
    """MCAP episodes -> the LeRobot v3.0 Parquet dataset."""

    # Where and in how many slices it runs changes no byte of the dataset (RUNTIME_FIELDS).
    engine: Engine = Field("local", description="convert in local processes or on a Ray cluster")
    address: str | None = Field(None, description="ray: the cluster to join; null starts a local Ray instance")
    shards: int = Field(0, ge=0, description="slices converted apart, then merged (0: one pass on the local engine, "
                        f"one per {EPISODES_PER_SHARD} episodes on Ray)")
    data_file_size_mb: float = Field(100, gt=0, description="start a new data file once one reaches this size (MB)")
    chunks_size: int = Field(1000, ge=1, description="data files per chunk folder")
    png_compress_level: int = Field(1, ge=0, le=9, description="zlib deflate level (0-9) of the PNG-encoded frames")
    video: bool = Field(False, description="store the camera as AV1 video files (LeRobot's default codec and layout) "
                        "instead of PNG in the frame rows; one pass on the local engine only")

    @model_validator(mode="after")
    def _video_in_one_pass(self) -> ConvertConfig:
        if self.video and (self.shards > 1 or self.engine != "local"):
            raise ValueError("video: a dataset of videos is written in one pass on the local engine (shards 0 or 1, "
                             "engine local); its shards could not be merged into one stream")
        return self



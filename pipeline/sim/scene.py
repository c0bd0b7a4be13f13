"""The tabletop scene: table, robot and a row of objects with randomised poses, and the head camera."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from PIL import Image

from pipeline.config import CameraConfig, RandomiseConfig, SceneConfig, position_index
from pipeline.poses import canonical
from pipeline.sim.bullet import pybullet as p
from pipeline.sim.objects import ObjectSpec, spawn
from pipeline.sim.randomise import Randomisation, camera_frame, draw, wood_grain
from pipeline.sim.robot import Robot

TABLE_RGBA = (0.62, 0.45, 0.30, 1.0)
FLOOR_RGBA = (0.55, 0.55, 0.58, 1.0)


@dataclass(frozen=True, init=False)
class Arrangement:
    """The objects in a row on the table, from the robot's left to its right: ``Arrangement(red, blue)``."""

    objects: tuple[ObjectSpec, ...]

    def __init__(self, *objects: ObjectSpec) -> None:
        object.__setattr__(self, "objects", tuple(objects))

    @property
    def left(self) -> ObjectSpec:
        """The object on the robot's far left."""
        return self.objects[0]

    @property
    def right(self) -> ObjectSpec:
        """The object on the robot's far right."""
        return self.objects[-1]

    @property
    def name(self) -> str:
        """The words left to right joined by ``+``: ``red+blue`` (as in the original corpus), ``red+green+blue``."""
        return "+".join(spec.word for spec in self.objects)

    def at(self, side: str) -> ObjectSpec:
        """The object at position ``side`` (``left``, ``middle``, ...; pipeline.config.POSITIONS)."""
        return self.objects[position_index(side, len(self.objects))]


@dataclass
class Scene:
    """One built scene in a pybullet client."""

    client: int
    robot: Robot
    objects: tuple[int, ...]  # body ids, left to right
    arrangement: Arrangement  # at the drawn scale of each object
    randomisation: Randomisation | None = None  # what the episode drew of the light, table, camera and objects

    def object_poses(self) -> np.ndarray:
        """Poses (x, y, z, qx, qy, qz, qw) of the objects' box centres, left to right; shape (N, 7)."""
        poses = []
        for body, spec in zip(self.objects, self.arrangement.objects, strict=True):
            position, orientation = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            if spec.centre_offset is not None:  # a URDF: pybullet reports its centre of mass, not its box's centre
                position, _ = p.multiplyTransforms(position, orientation, spec.centre_offset, (0, 0, 0, 1))
            poses.append((*position, *orientation))
        return canonical(np.array(poses))

    def place_object(self, index: int, pose: np.ndarray) -> None:
        """Stand object ``index`` (0: the far left) at ``pose``, a box centre's as :meth:`object_poses` gives."""
        position, orientation = pose[:3].tolist(), pose[3:].tolist()
        offset = self.arrangement.objects[index].centre_offset
        if offset is not None:
            position, _ = p.multiplyTransforms(position, orientation, [-v for v in offset], (0, 0, 0, 1))
        p.resetBasePositionAndOrientation(self.objects[index], position, orientation, physicsClientId=self.client)


def build_scene(client: int, arrangement: Arrangement, config: SceneConfig, rng: np.random.Generator,
                physics_hz: int, randomisation: Randomisation | None = None) -> Scene:
    """Reset ``client`` and build the scene, drawing each object's position and yaw jitter; ``randomisation``: the
    episode's drawn table, objects, light and camera (pipeline/sim/randomise.py)."""
    r = randomisation or Randomisation()
    p.resetSimulation(physicsClientId=client)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    p.setPhysicsEngineParameter(fixedTimeStep=1.0 / physics_hz, numSolverIterations=50,
                                deterministicOverlappingPairs=1, physicsClientId=client)
    _static_box(client, (0.0, 0.0, -0.01), (1.5, 1.5, 0.01), FLOOR_RGBA)
    table_half = (0.25, 0.45, 0.02)
    table_rgba = TABLE_RGBA if r.table_colour is None else (*r.table_colour, 1.0)
    table = _static_box(client, (0.31, 0.0, config.table_height - table_half[2]), table_half, table_rgba)
    p.changeDynamics(table, -1, lateralFriction=config.friction, physicsClientId=client)
    if r.table_texture is not None:
        _texture(client, table, wood_grain(r.table_texture, table_rgba[:3]))
    robot = Robot(client)
    specs = [replace(spec, scale=r.object_scale[i]) if r.object_scale else spec
             for i, spec in enumerate(arrangement.objects)]
    bodies = []
    for i, (spec, y) in enumerate(zip(specs, config.object_ys(len(specs)), strict=True)):
        dx, dy = rng.normal(0.0, config.position_std, size=2)
        yaw = np.deg2rad(rng.normal(0.0, config.yaw_std_deg))
        xy = (config.object_x + dx, y + dy)
        mass = config.object_mass if r.object_mass is None else r.object_mass[i]
        friction = config.friction if r.object_friction is None else r.object_friction[i]
        bodies.append(spawn(client, spec, xy, float(yaw), config.table_height, mass, friction))
    return Scene(client, robot, tuple(bodies), Arrangement(*specs), randomisation)


def scene_randomisation(config: RandomiseConfig | None, seed: int, objects: int = 2) -> Randomisation | None:
    """What the episode drawn with ``seed`` randomises of a scene of ``objects`` objects and the table, by ``config``."""
    return draw(config, seed, objects=objects, table_rgb=TABLE_RGBA[:3])


class HeadCamera:
    """Renders the egocentric view from the robot's ``head_camera`` link with TinyRenderer (headless)."""

    def __init__(self, scene: Scene, config: CameraConfig) -> None:
        self.client = scene.client
        self.config = config
        # every light setting, always: pybullet keeps the last ones given on the client across resetSimulation
        self.light = (scene.randomisation or Randomisation()).renderer_light()
        eye, rotation = camera_frame(*scene.robot.camera_pose(), scene.randomisation)
        forward, up = rotation[:, 0], rotation[:, 2]
        self.view = p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist(), physicsClientId=self.client)
        self.projection = p.computeProjectionMatrixFOV(
            config.fov_deg, config.width / config.height, config.near, config.far, physicsClientId=self.client
        )

    def render(self) -> np.ndarray:
        """One RGB frame, uint8 of shape (height, width, 3)."""
        return self._image(p.ER_NO_SEGMENTATION_MASK)[0]

    def render_segmented(self) -> tuple[np.ndarray, np.ndarray]:
        """One RGB frame and which body each pixel shows: (height, width) int32 body ids, -1 for none."""
        rgb, segmentation = self._image(0)
        body = np.asarray(segmentation, dtype=np.int64).reshape(self.config.height, self.config.width)
        return rgb, np.where(body < 0, -1, body & ((1 << 24) - 1)).astype(np.int32)  # the low 24 bits: the body

    def _image(self, flags: int) -> tuple[np.ndarray, object]:
        _, _, rgba, _, segmentation = p.getCameraImage(
            self.config.width, self.config.height, self.view, self.projection,
            shadow=int(self.config.shadows), renderer=p.ER_TINY_RENDERER, flags=flags, physicsClientId=self.client,
            **self.light,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(self.config.height, self.config.width, 4)[..., :3], segmentation


def _texture(client: int, body: int, image: np.ndarray) -> None:
    """Put ``image`` on ``body`` as its texture (pybullet loads textures from files only)."""
    with tempfile.TemporaryDirectory(prefix="pvae-texture-") as folder:
        path = Path(folder) / "texture.png"
        Image.fromarray(image).save(path)
        texture = p.loadTexture(str(path), physicsClientId=client)
    p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=(1.0, 1.0, 1.0, 1.0), physicsClientId=client)


def _static_box(client: int, position, half_extents, rgba) -> int:
    collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half_extents, physicsClientId=client)
    visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half_extents, rgbaColor=rgba, physicsClientId=client)
    return p.createMultiBody(0.0, collision, visual, basePosition=position, physicsClientId=client)

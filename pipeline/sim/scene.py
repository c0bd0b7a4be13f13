"""The tabletop scene: table, robot and two objects with randomised poses, and the head camera."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config import CameraConfig, SceneConfig
from pipeline.poses import canonical
from pipeline.sim.bullet import pybullet as p
from pipeline.sim.objects import ObjectSpec, spawn
from pipeline.sim.robot import Robot

TABLE_RGBA = (0.62, 0.45, 0.30, 1.0)
FLOOR_RGBA = (0.55, 0.55, 0.58, 1.0)


@dataclass(frozen=True)
class Arrangement:
    """Which object stands left and which right of the robot's midline (from the robot's view)."""

    left: ObjectSpec
    right: ObjectSpec

    @property
    def name(self) -> str:
        """``left+right``, e.g. ``red+blue``, as in the original corpus."""
        return f"{self.left.word}+{self.right.word}"


@dataclass
class Scene:
    """One built scene in a pybullet client."""

    client: int
    robot: Robot
    objects: tuple[int, int]  # body ids of (left, right)
    arrangement: Arrangement

    def object_poses(self) -> np.ndarray:
        """Poses (x, y, z, qx, qy, qz, qw) of the (left, right) objects; shape (2, 7)."""
        poses = [p.getBasePositionAndOrientation(body, physicsClientId=self.client) for body in self.objects]
        return canonical(np.array([(*pos, *quat) for pos, quat in poses]))


def build_scene(client: int, arrangement: Arrangement, config: SceneConfig, rng: np.random.Generator,
                physics_hz: int) -> Scene:
    """Reset ``client`` and build the scene, drawing each object's position and yaw jitter."""
    p.resetSimulation(physicsClientId=client)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    p.setPhysicsEngineParameter(fixedTimeStep=1.0 / physics_hz, numSolverIterations=50,
                                deterministicOverlappingPairs=1, physicsClientId=client)
    _static_box(client, (0.0, 0.0, -0.01), (1.5, 1.5, 0.01), FLOOR_RGBA)
    table_half = (0.25, 0.45, 0.02)
    table = _static_box(client, (0.31, 0.0, config.table_height - table_half[2]), table_half, TABLE_RGBA)
    p.changeDynamics(table, -1, lateralFriction=config.friction, physicsClientId=client)
    robot = Robot(client)
    bodies = []
    for spec, side in ((arrangement.left, 1.0), (arrangement.right, -1.0)):
        dx, dy = rng.normal(0.0, config.position_std, size=2)
        yaw = np.deg2rad(rng.normal(0.0, config.yaw_std_deg))
        xy = (config.object_x + dx, side * config.object_y + dy)
        bodies.append(spawn(client, spec, xy, float(yaw), config.table_height, config.object_mass, config.friction))
    return Scene(client, robot, (bodies[0], bodies[1]), arrangement)


class HeadCamera:
    """Renders the egocentric view from the robot's ``head_camera`` link with TinyRenderer (headless)."""

    def __init__(self, scene: Scene, config: CameraConfig) -> None:
        self.client = scene.client
        self.config = config
        eye, rotation = scene.robot.camera_pose()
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
            shadow=int(self.config.shadows), lightDirection=(0.4, 0.6, 1.0),
            renderer=p.ER_TINY_RENDERER, flags=flags, physicsClientId=self.client,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(self.config.height, self.config.width, 4)[..., :3], segmentation


def _static_box(client: int, position, half_extents, rgba) -> int:
    collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half_extents, physicsClientId=client)
    visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half_extents, rgbaColor=rgba, physicsClientId=client)
    return p.createMultiBody(0.0, collision, visual, basePosition=position, physicsClientId=client)

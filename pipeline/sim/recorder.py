"""Record one episode: build the scene, plan the IK trajectory, execute it with physics, check it."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pipeline import registry
from pipeline.config import POSITIONS, RandomiseConfig, SimulateConfig
from pipeline.episode import Episode, EpisodeRecord
from pipeline.outcome import CheckResult, check_outcome
from pipeline.schema import ARM_JOINTS, ActionSpec, urdf_text
from pipeline.sim.actions import draw_stroke, fingertip_path
from pipeline.sim.bullet import pybullet as p
from pipeline.sim.randomise import Randomisation
from pipeline.sim.robot import Robot
from pipeline.sim.scene import Arrangement, HeadCamera, Scene, build_scene, scene_randomisation

HAND_RADIUS = 0.017  # radius of the fingertip's collision sphere in the URDF


@dataclass(frozen=True)
class EpisodeSpec:
    """What to record: one pattern (arrangement x action) in one repetition."""

    dataset: str
    episode_index: int
    pattern_index: int
    repetition: int
    named_by: str
    arrangement: Arrangement
    action: ActionSpec
    description: str
    alternatives: tuple[str, ...]
    randomise: RandomiseConfig | None = None  # the dataset's domain randomisation


class EpisodeRecorder:
    """Records episodes in its own headless pybullet client (one per process)."""

    def __init__(self, config: SimulateConfig, config_hash: str = "") -> None:
        self.config = config
        self.config_hash = config_hash
        self.client = p.connect(p.DIRECT)
        self._urdf = urdf_text()

    def close(self) -> None:
        """Disconnect the physics client."""
        if p.isConnected(self.client):
            p.disconnect(self.client)

    def __enter__(self) -> EpisodeRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def record(self, spec: EpisodeSpec, seed: int, attempt: int = 0) -> tuple[Episode, CheckResult]:
        """Simulate ``spec`` with the random draws of ``seed``; the caller decides on a failed check."""
        cfg = self.config
        rng = np.random.default_rng(seed)
        scene, camera = self._scene(spec, seed, rng)
        robot = scene.robot
        home = np.array(cfg.trajectory.home)
        target = spec.action.target(len(spec.arrangement.objects))
        start_poses = scene.object_poses()
        commands, _ = self.plan(robot, replace(spec, arrangement=scene.arrangement), start_poses[target, :2], rng)  # as built
        robot.reset(home)
        frames = self._execute(scene, camera, commands)
        end_poses = scene.object_poses()
        check = check_outcome(spec.action, start_poses, end_poses, self.config.check)
        record = self._record(spec, seed, attempt, check, len(commands), scene.randomisation)
        episode = Episode(
            record=record, joint_commands=commands, joint_names=list(ARM_JOINTS),
            link_names=[link.name for link in robot.links], link_parents=[link.parent for link in robot.links],
            urdf=self._urdf, **frames,
        )
        return episode, check

    def first_frame(self, spec: EpisodeSpec, seed: int) -> np.ndarray:
        """The camera's view of ``spec``'s scene before the motion, as :meth:`record` draws it (no physics run)."""
        return self._scene(spec, seed, np.random.default_rng(seed))[1].render()

    def _scene(self, spec: EpisodeSpec, seed: int, rng: np.random.Generator) -> tuple[Scene, HeadCamera]:
        """The episode's scene (its pose jitter drawn from ``rng``, its randomisation from ``seed``), the arm at
        home, and its camera."""
        randomisation = scene_randomisation(spec.randomise, seed, len(spec.arrangement.objects))
        scene = build_scene(self.client, spec.arrangement, self.config.scene, rng, self.config.physics.physics_hz,
                            randomisation)
        scene.robot.reset(np.array(self.config.trajectory.home))
        return scene, HeadCamera(scene, self.config.camera)

    def plan(self, robot: Robot, spec: EpisodeSpec, target_xy: np.ndarray,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Joint targets for every step and the fingertip path they follow, shapes (T, 5), (T, 3).

        Draws the stroke's Gaussian deviation from ``rng``; IK is solved kinematically along
        the path (each step seeded from the last), starting from the arm's current pose.
        """
        cfg = self.config
        side = spec.arrangement.at(spec.action.side)
        stroke = draw_stroke(spec.action, target_xy, side.half_extents, HAND_RADIUS,
                             cfg.scene.table_height, cfg.trajectory, rng)
        home = np.array(cfg.trajectory.home)
        path = fingertip_path(stroke, robot.fingertip(), cfg.trajectory.steps(spec.action.speed), cfg.trajectory,
                              registry.VERB_SPECS[spec.action.verb].profile)
        commands = np.empty((len(path), len(ARM_JOINTS)))
        for t, point in enumerate(path):
            commands[t] = robot.solve_ik(point, home)
        return commands, path

    def replay(self, arrangement: Arrangement, action: ActionSpec, seed: int, commands: np.ndarray,
               render: bool = False, randomisation: Randomisation | None = None
               ) -> tuple[dict[str, np.ndarray], CheckResult]:
        """Execute joint targets ``commands`` (T, 5) open-loop in the scene recorded with ``seed``.

        The scene is rebuilt from the same random draws (and the recording's ``randomisation``), so the objects
        stand exactly where they stood in the recording; the outcome is judged by the recorder's own check.
        Physics only unless ``render`` (then the camera frames come back too, for viewing).
        """
        cfg = self.config
        scene = build_scene(self.client, arrangement, cfg.scene, np.random.default_rng(seed), cfg.physics.physics_hz,
                            randomisation)
        scene.robot.reset(np.array(cfg.trajectory.home))
        start = scene.object_poses()
        frames = self._execute(scene, HeadCamera(scene, cfg.camera) if render else None, commands)
        return frames, check_outcome(action, start, scene.object_poses(), cfg.check)

    def _execute(self, scene: Scene, camera: HeadCamera | None, commands: np.ndarray) -> dict[str, np.ndarray]:
        """Observe, command, step physics; returns the recorded time series (no images without a camera)."""
        phys = self.config.physics
        substeps = phys.physics_hz // phys.fps
        steps = len(commands)
        cam = self.config.camera
        out = {
            "times_ns": (np.arange(steps, dtype=np.int64) * 1_000_000_000) // phys.fps,
            "joint_positions": np.empty((steps, len(ARM_JOINTS))),
            "joint_velocities": np.empty((steps, len(ARM_JOINTS))),
            "link_poses": np.empty((steps, len(scene.robot.links), 7)),
            "object_poses": np.empty((steps, len(scene.objects), 7)),
        }
        if camera is not None:
            out["images"] = np.empty((steps, cam.height, cam.width, 3), np.uint8)
        for t in range(steps):
            if camera is not None:
                out["images"][t] = camera.render()
            out["joint_positions"][t], out["joint_velocities"][t] = scene.robot.joint_state()
            out["link_poses"][t] = scene.robot.link_poses()
            out["object_poses"][t] = scene.object_poses()
            scene.robot.command(commands[t], phys.motor_force, phys.position_gain)
            for _ in range(substeps):
                p.stepSimulation(physicsClientId=scene.client)
        for _ in range(round(phys.settle_s * phys.physics_hz)):
            p.stepSimulation(physicsClientId=scene.client)
        return out

    def _record(self, spec: EpisodeSpec, seed: int, attempt: int, check: CheckResult, steps: int,
                randomisation: Randomisation | None) -> EpisodeRecord:
        arr = spec.arrangement
        return EpisodeRecord(
            dataset=spec.dataset, episode_index=spec.episode_index, pattern_index=spec.pattern_index,
            repetition=spec.repetition, named_by=spec.named_by, left=arr.left.word, right=arr.right.word,
            objects={side: {"word": o.word, "shape": o.shape, "colour": o.colour}
                     for side, o in zip(POSITIONS[len(arr.objects)], arr.objects, strict=True)},
            action=spec.action.name, verb=spec.action.verb, side=spec.action.side, speed=spec.action.speed,
            description=spec.description, alternatives=list(spec.alternatives), fps=self.config.physics.fps,
            num_frames=steps, seed=seed, attempt=attempt,
            target_displacement=round(check.target_displacement, 6),
            other_displacement=round(check.other_displacement, 6), config_hash=self.config_hash,
            randomisation=randomisation and randomisation.facts(),
        )

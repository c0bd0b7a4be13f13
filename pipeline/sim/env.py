"""The tabletop as a Gymnasium environment: the recorder's robot, physics, camera and outcome check.

Each episode builds the recorded datasets' scene (a row of objects on the table, two unless
``objects_per_scene`` says more, jittered as ``simulate.scene`` draws them) with the arm at home; a step sends five joint targets to the arm's
position controllers and simulates one recorded frame's worth of physics. Observations are named as
in our LeRobot datasets::

    observation.images.head         (120, 160, 3) uint8, the egocentric camera
    observation.state               (5,) float32, the measured joint angles (rad)
    observation.environment_state   (7 N,) float32, each object's pose (x, y, z, qx, qy, qz, qw), left to right
    task                            the command, e.g. "push red slowly"

The episode terminates when the recorder's check passes (the named object moved at least
``simulate.check.min_displacement`` the named way, the other less than ``max_other_displacement``;
reward 1 then, else 0) and is truncated after ``max_steps``. ``reset(seed=s)`` draws the same scene
for the same ``s``. Registered as ``pvae/Tabletop-v0``::

    import gymnasium as gym
    env = gym.make("pipeline.sim.env:pvae/Tabletop-v0")   # imports this module, which registers it
    obs, info = env.reset(seed=7, options={"arrangement": "red+blue", "task": "pull blue fast"})

``pvae/Tabletop-lerobot-v0`` is the same environment with the observations named as LeRobot's
environments name theirs (``pixels`` {``head``}, ``agent_pos``, ``environment_state``), which LeRobot's
``preprocess_observation`` turns back into our dataset's keys: what ``lerobot-eval --env.type=pvae``
runs (the ``lerobot_env_pvae`` plugin, docs/dataset.md).
"""

from __future__ import annotations

import string
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pydantic import ValidationError

from pipeline import language
from pipeline.config import NUMBER_WORDS, POSITIONS, ConfigError, RandomiseConfig, SimulateConfig, validation_message
from pipeline.errors import PipelineError
from pipeline.formats.lerobot import ENV_KEY, IMAGE_KEY, STATE_KEY
from pipeline.outcome import CheckResult, check_outcome
from pipeline.schema import ARM_JOINTS, ActionSpec, all_actions
from pipeline.sim.bullet import pybullet as p
from pipeline.sim.objects import ObjectSpec
from pipeline.sim.randomise import Randomisation
from pipeline.sim.scene import Arrangement, HeadCamera, Scene, build_scene, scene_randomisation

ENV_ID = "pvae/Tabletop-v0"
LEROBOT_ENV_ID = "pvae/Tabletop-lerobot-v0"
TASK_KEY = "task"
TASK_CHARSET = frozenset(string.ascii_lowercase + string.digits + "- ")
DEFAULT_OBJECTS = {"colour": ("red", "green", "blue", "yellow"), "shape": ("car", "duck", "cup", "house"),
                   "both": ("red cup", "blue cup", "red car", "blue car")}
"""What an episode without an arrangement draws from: the first three words, or as many as the row holds."""


class TaskError(PipelineError):
    """A task or arrangement the environment cannot stage; the message names the word."""


def parse_task(text: str, arrangement: Arrangement, named_by: language.NamedBy) -> ActionSpec:
    """The action a command asks for in ``arrangement``: verb, object and speed, each by its word or synonym."""
    verbs = {**{v: v for v in language.VERBS}, **{s: v for v, s in language.VERBS.items()}}
    speeds = {"slowly": "slow", "fast": "fast", language.SPEEDS["slowly"]: "slow", language.SPEEDS["fast"]: "fast"}
    objects = {o.word: o.word for o in arrangement.objects}
    synonyms = language.object_synonyms(named_by)
    objects |= {synonyms[w]: w for w in list(objects) if w in synonyms}
    words = language.parse(text)
    if words is None:
        raise TaskError(f"task {text!r}: expected a verb, an object and a speed (e.g. 'push red slowly', or 'push "
                        "red cup fast' where objects are named by colour and shape)")
    for word, known, what in zip(words, (verbs, objects, speeds), ("verb", "object in the scene", "speed"), strict=True):
        if word not in known:
            raise TaskError(f"task {text!r}: {word!r} is no {what} ({', '.join(sorted(known))})")
    named = [o.word for o in arrangement.objects].index(objects[words[1]])
    return ActionSpec(verbs[words[0]], POSITIONS[len(arrangement.objects)][named], speeds[words[2]])


class TabletopEnv(gym.Env):
    """The simulated tabletop: five joint targets in, the camera, joints, object poses and task out."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": SimulateConfig().physics.fps}

    def __init__(self, config: SimulateConfig | None = None, objects: tuple[str, ...] | None = None,
                 named_by: language.NamedBy = "colour", shape: str = "cube", colour: str = "yellow",
                 max_steps: int | None = None, shift_m: float = 0.0, yaw_shift_deg: float = 0.0,
                 render_mode: str | None = "rgb_array", randomise: RandomiseConfig | dict | None = None,
                 objects_per_scene: int = 2) -> None:
        """``objects``: the words an episode without an arrangement draws from (default three of the paper's), named
        by colour (each a cube of ``shape``), by shape (each of ``colour``) or by both ("red cup"), as a dataset's
        params say; ``shift_m`` / ``yaw_shift_deg``:
        every object moved this far (in a direction drawn per episode) and turned this much (either way) beyond
        the training jitter, for robustness; ``max_steps``: the truncation (default 1.5 x a SLOWLY episode);
        ``randomise``: the light, table, camera and objects drawn per episode, as a dataset's ``randomise``;
        ``objects_per_scene``: how many objects stand in the row (2 to 4; ``objects`` must offer as many)."""
        if render_mode not in (None, "rgb_array"):
            raise TaskError(f"render_mode {render_mode!r}: only 'rgb_array'")
        self.config = config or SimulateConfig()
        self.named_by, self.shape, self.colour = named_by, shape, colour
        if not isinstance(objects_per_scene, int) or objects_per_scene not in POSITIONS:
            raise TaskError(f"objects_per_scene {objects_per_scene!r}: a whole number from 2 to {max(POSITIONS)}")
        self.objects = tuple(objects or DEFAULT_OBJECTS[named_by][:max(3, objects_per_scene)])
        if len(self.objects) < objects_per_scene:
            raise TaskError(f"objects_per_scene {objects_per_scene}: more than the {len(self.objects)} objects "
                            f"offered ({', '.join(self.objects)})")
        self.count = objects_per_scene
        self.shift_m, self.yaw_shift_deg = float(shift_m), float(yaw_shift_deg)
        self.randomise = _randomise(randomise)
        self.max_steps = max_steps or round(1.5 * self.config.trajectory.steps_slow)
        self.render_mode = render_mode
        self.client = p.connect(p.DIRECT)
        cam = self.config.camera
        scene = self._build(self._arrangement(self.objects[:self.count]), np.random.default_rng(0))
        self.observation_space = spaces.Dict({
            IMAGE_KEY: spaces.Box(0, 255, (cam.height, cam.width, 3), np.uint8),
            STATE_KEY: spaces.Box(-np.inf, np.inf, (len(ARM_JOINTS),), np.float32),  # measured: may pass a limit
            ENV_KEY: spaces.Box(-np.inf, np.inf, (7 * self.count,), np.float32),
            TASK_KEY: spaces.Text(64, charset=TASK_CHARSET),
        })
        self.action_space = spaces.Box(scene.robot.lower.astype(np.float32), scene.robot.upper.astype(np.float32))
        self.scene: Scene | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """A new scene: ``options`` may name the ``arrangement`` ("red+blue") and the ``task`` (a command) or the
        ``action`` ("PULL-RIGHT-FAST"), and ``scene_seed``, a recorded episode's seed, to stand the objects
        exactly where they stood in that recording (and, with ``randomise``, to draw its light, table, camera and
        objects); what they leave out is drawn from the episode's seed."""
        super().reset(seed=seed)
        options = options or {}
        rng = np.random.default_rng(int(self.np_random.integers(0, 2**63 - 1)))
        if "arrangement" in options:
            arrangement = self._arrangement(tuple(str(options["arrangement"]).split("+")))
        else:
            arrangement = self._arrangement(tuple(str(w) for w in rng.choice(self.objects, self.count, replace=False)))
        self.action = self._action(options, arrangement, rng)
        target = arrangement.at(self.action.side)
        self.task = language.description(self.action.verb, target.word, self.action.speed)
        scene_seed = options.get("scene_seed")
        randomisation = None
        if self.randomise is not None and self.randomise.active:  # no draw from rng otherwise: the scenes stay as before
            seed_drawn = int(rng.integers(0, 2**63 - 1)) if scene_seed is None else int(scene_seed)
            randomisation = scene_randomisation(self.randomise, seed_drawn, self.count)
        self.scene = self._build(arrangement, rng if scene_seed is None else np.random.default_rng(int(scene_seed)),
                                 randomisation)
        self._shift(rng)
        self.camera = HeadCamera(self.scene, self.config.camera)
        self.start = self.scene.object_poses()
        self.steps = 0
        return self._observation(), self._info(check_outcome(self.action, self.start, self.start, self.config.check))

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        """Send ``action`` (five joint targets, rad) and simulate one frame."""
        if self.scene is None:
            raise TaskError("step before reset: call reset() first")
        physics = self.config.physics
        self.scene.robot.command(np.clip(np.asarray(action, np.float64), self.action_space.low, self.action_space.high),
                                 physics.motor_force, physics.position_gain)
        for _ in range(physics.physics_hz // physics.fps):
            p.stepSimulation(physicsClientId=self.client)
        self.steps += 1
        check = check_outcome(self.action, self.start, self.scene.object_poses(), self.config.check)
        truncated = self.steps >= self.max_steps and not check.passed
        return self._observation(), float(check.passed), check.passed, truncated, self._info(check)

    def render(self) -> np.ndarray | None:
        """The camera's view now, (height, width, 3) uint8."""
        if self.render_mode is None or self.scene is None:
            return None
        return self.camera.render()

    def close(self) -> None:
        if p.isConnected(self.client):
            p.disconnect(self.client)

    def _arrangement(self, words: tuple[str, ...]) -> Arrangement:
        known = language.object_synonyms(self.named_by)
        if len(words) != self.count or len(set(words)) != len(words) or not all(w in known for w in words):
            raise TaskError(f"arrangement {'+'.join(map(str, words))!r}: {NUMBER_WORDS[self.count]} different {self.named_by} words "
                            f"joined by '+' ({', '.join(sorted(known))})")
        return Arrangement(*(ObjectSpec.named(str(w), self.named_by, shape=self.shape, colour=self.colour) for w in words))

    def _action(self, options: dict[str, Any], arrangement: Arrangement, rng: np.random.Generator) -> ActionSpec:
        if "task" in options:
            return parse_task(str(options["task"]), arrangement, self.named_by)
        actions = {a.name: a for a in all_actions(sides=POSITIONS[self.count])}
        if "action" in options:
            if options["action"] not in actions:
                raise TaskError(f"action {options['action']!r}: not one of {', '.join(actions)}")
            return actions[options["action"]]
        return list(actions.values())[int(rng.integers(len(actions)))]

    def _build(self, arrangement: Arrangement, rng: np.random.Generator,
               randomisation: Randomisation | None = None) -> Scene:
        scene = build_scene(self.client, arrangement, self.config.scene, rng, self.config.physics.physics_hz,
                            randomisation)
        scene.robot.reset(np.array(self.config.trajectory.home))
        return scene

    def _shift(self, rng: np.random.Generator) -> None:
        """Move every object ``shift_m`` in a drawn direction and turn it ``yaw_shift_deg`` either way."""
        if not (self.shift_m or self.yaw_shift_deg):
            return
        for body in self.scene.objects:
            position, orientation = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            angle = rng.uniform(0, 2 * np.pi)
            moved = (position[0] + self.shift_m * np.cos(angle), position[1] + self.shift_m * np.sin(angle), position[2])
            turn = p.getQuaternionFromEuler((0.0, 0.0, np.deg2rad(self.yaw_shift_deg) * rng.choice((-1.0, 1.0))))
            _, turned = p.multiplyTransforms((0, 0, 0), turn, (0, 0, 0), orientation)
            p.resetBasePositionAndOrientation(body, moved, turned, physicsClientId=self.client)

    def _observation(self) -> dict[str, Any]:
        joints, _ = self.scene.robot.joint_state()
        return {IMAGE_KEY: self.camera.render(), STATE_KEY: joints.astype(np.float32),
                ENV_KEY: self.scene.object_poses().reshape(-1).astype(np.float32), TASK_KEY: self.task}

    def _info(self, check: CheckResult) -> dict[str, Any]:
        return {"is_success": check.passed, "target_displacement": check.target_displacement,
                "other_displacement": check.other_displacement, "task": self.task, "action": self.action.name,
                "arrangement": self.scene.arrangement.name, "joint_names": list(ARM_JOINTS)}


def _randomise(value: RandomiseConfig | dict | None) -> RandomiseConfig | None:
    """A dataset's ``randomise``, given as its model or as the params' mapping (``gym.make(..., randomise={...})``)."""
    if value is None or isinstance(value, RandomiseConfig):
        return value
    try:
        return RandomiseConfig.model_validate(value)
    except ValidationError as err:
        raise ConfigError(validation_message(err, "randomise")) from None


class LeRobotObservations(gym.ObservationWrapper):
    """Our observations under LeRobot's environment names: ``pixels`` {``head``: image}, ``agent_pos`` (the joint
    state) and ``environment_state`` (the objects' poses); the command stays the ``task`` (and
    ``task_description``) attribute, which ``lerobot-eval`` reads from each environment."""

    def __init__(self, env: TabletopEnv) -> None:
        super().__init__(env)
        space = env.observation_space
        self.observation_space = spaces.Dict({"pixels": spaces.Dict({"head": space[IMAGE_KEY]}),
                                              "agent_pos": space[STATE_KEY], "environment_state": space[ENV_KEY]})

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        return {"pixels": {"head": observation[IMAGE_KEY]}, "agent_pos": observation[STATE_KEY],
                "environment_state": observation[ENV_KEY]}

    @property
    def task(self) -> str:
        return self.env.unwrapped.task

    @property
    def task_description(self) -> str:
        return self.task

    @property
    def _max_episode_steps(self) -> int:  # lerobot-eval's rollout length
        return self.env.unwrapped.max_steps


def lerobot_env(params: str | None = None, **kwargs: Any) -> LeRobotObservations:
    """``pvae/Tabletop-lerobot-v0``: :class:`TabletopEnv` (``kwargs``; the ``simulate`` settings of the params file
    ``params``, else the study's) with LeRobot's observation names."""
    if params is not None:
        from pipeline.config import load_params

        kwargs["config"] = load_params(params).simulate
    return LeRobotObservations(TabletopEnv(**kwargs))


gym.register(id=ENV_ID, entry_point="pipeline.sim.env:TabletopEnv")
gym.register(id=LEROBOT_ENV_ID, entry_point="pipeline.sim.env:lerobot_env")

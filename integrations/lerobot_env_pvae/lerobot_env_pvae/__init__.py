"""The PVAE pipeline's tabletop as LeRobot's environment type ``pvae``.

Installed beside LeRobot (``make lerobot-setup``), it lets a policy trained on one of our datasets be
evaluated in the simulator the dataset was recorded in::

    lerobot-eval --env.type=pvae --policy.path=outputs/train/act/checkpoints/last/pretrained_model \\
        --eval.n_episodes=10 --eval.batch_size=1

The features match our datasets': ``observation.images.head`` (the head camera, height × width × 3),
``observation.state`` (the five arm joints), ``action`` (five joint targets). Each episode draws an
arrangement and a command (the ``task`` each step's observation carries) from its seed, ends when the
recorder's check passes (``is_success``) and is cut after ``episode_length`` steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from pipeline.config import SimulateConfig
from pipeline.schema import ARM_JOINTS
from pipeline.sim.env import LEROBOT_ENV_ID

_CAMERA = SimulateConfig().camera
_IMAGE = f"{OBS_IMAGES}.head"


@EnvConfig.register_subclass("pvae")
@dataclass
class PvaeTabletopEnv(EnvConfig):
    """``pvae/Tabletop-lerobot-v0``: the study's simulator settings, or those of a params file (``params``)."""

    task: str | None = "Tabletop-lerobot-v0"
    fps: int = SimulateConfig().physics.fps
    episode_length: int = round(1.5 * SimulateConfig().trajectory.steps_slow)
    named_by: str = "colour"  # objects named by colour (cubes), by shape or by both, as the dataset's were
    objects_per_scene: int = 2  # objects in the row, as the dataset's episodes had (2 to 4)
    params: str | None = None  # a params.yaml whose simulate settings to use (None: the study's)
    render_mode: str = "rgb_array"
    features: dict[str, PolicyFeature] = field(default_factory=lambda: {
        ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(len(ARM_JOINTS),)),
        "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(len(ARM_JOINTS),)),
        "pixels/head": PolicyFeature(type=FeatureType.VISUAL, shape=(_CAMERA.height, _CAMERA.width, 3)),
    })
    features_map: dict[str, str] = field(default_factory=lambda: {
        ACTION: ACTION, "agent_pos": OBS_STATE, "pixels/head": _IMAGE, "environment_state": OBS_ENV_STATE,
    })

    @property
    def package_name(self) -> str:  # imported when the id is not registered yet: importing it registers it
        return "pipeline.sim.env"

    @property
    def gym_id(self) -> str:
        return LEROBOT_ENV_ID

    @property
    def gym_kwargs(self) -> dict:
        return {"params": self.params, "named_by": self.named_by, "max_steps": self.episode_length,
                "render_mode": self.render_mode, "objects_per_scene": self.objects_per_scene}

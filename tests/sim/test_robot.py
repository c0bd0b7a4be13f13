import xml.etree.ElementTree as ET

import numpy as np
import pybullet as p
import pytest

from pipeline.config import SimulateConfig
from pipeline.schema import ARM_JOINTS, all_actions, urdf_text
from pipeline.sim.objects import ObjectSpec
from pipeline.sim.recorder import EpisodeRecorder, EpisodeSpec
from pipeline.sim.robot import Robot
from pipeline.sim.scene import Arrangement, build_scene

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)


def test_urdf_has_nicos_five_left_arm_joints_with_limits():
    root = ET.fromstring(urdf_text())
    revolute = {j.get("name"): j for j in root.iter("joint") if j.get("type") == "revolute"}
    assert list(revolute) == list(ARM_JOINTS)
    for joint in revolute.values():
        limit = joint.find("limit")
        lower, upper = float(limit.get("lower")), float(limit.get("upper"))
        assert -np.pi <= lower < 0 <= upper <= np.pi or (lower == 0 and upper > 0)
    assert {link.get("name") for link in root.iter("link")} >= {"base_link", "head", "head_camera", "l_fingertip"}


def test_robot_is_seated_and_nico_sized():
    client = p.connect(p.DIRECT)
    try:
        robot = Robot(client)
        poses = dict(zip([link.name for link in robot.links], robot.link_poses(), strict=True))
        assert 0.6 < poses["head"][2] < 0.8  # seated: eye height about 0.7 m above the floor
        assert poses["head_camera"][0] > poses["head"][0]  # the camera looks out of the face
    finally:
        p.disconnect(client)


def test_planned_joint_trajectories_follow_the_fingertip_path():
    """IK reaches every action's path, near and far object, within a few millimetres."""
    config = SimulateConfig()
    arrangement = Arrangement(ObjectSpec.named("red", "colour"), ObjectSpec.named("blue", "colour"))
    with EpisodeRecorder(config) as recorder:
        for action in all_actions(speeds=("slow",)):
            spec = EpisodeSpec("t", 0, 0, 0, "colour", arrangement, action, "", ())
            scene = build_scene(recorder.client, arrangement, config.scene, np.random.default_rng(0), 240)
            scene.robot.reset(np.array(config.trajectory.home))
            target = scene.object_poses()[0 if action.side == "left" else 1, :2]
            commands, path = recorder.plan(scene.robot, spec, target, np.random.default_rng(1))
            errors = []
            for q, point in zip(commands, path, strict=True):
                scene.robot.reset(q)
                errors.append(np.linalg.norm(scene.robot.fingertip() - point))
            assert max(errors) < 0.007 and np.mean(errors) < 0.002, action.name
            assert np.abs(np.diff(commands, axis=0)).max() < 0.1, action.name  # smooth: no IK jumps
            assert np.all(commands >= scene.robot.lower) and np.all(commands <= scene.robot.upper)

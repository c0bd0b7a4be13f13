"""The NICO-like robot: URDF loading, the five arm joints, inverse kinematics and link poses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.poses import canonical
from pipeline.schema import ARM_JOINTS, urdf_path
from pipeline.sim.bullet import pybullet as p

END_EFFECTOR_LINK = "l_fingertip"


@dataclass(frozen=True)
class Link:
    """A URDF link and the joint that attaches it to its parent (``base_link`` has none)."""

    name: str
    index: int  # pybullet link index; -1 for the base
    parent: str | None


class Robot:
    """The robot loaded in one pybullet client, with joint-space and Cartesian helpers."""

    def __init__(self, client: int) -> None:
        self.client = client
        self.body = p.loadURDF(urdf_path(), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                               physicsClientId=client)
        infos = [p.getJointInfo(self.body, i, physicsClientId=client) for i in range(p.getNumJoints(self.body, physicsClientId=client))]
        joint_index = {info[1].decode(): info[0] for info in infos}
        self.joints = [joint_index[name] for name in ARM_JOINTS]
        self.lower = np.array([infos[j][8] for j in self.joints])
        self.upper = np.array([infos[j][9] for j in self.joints])
        link_names = {info[0]: info[12].decode() for info in infos}
        self.links: list[Link] = [Link("base_link", -1, None)] + [
            Link(link_names[i], i, "base_link" if info[16] == -1 else link_names[info[16]])
            for i, info in enumerate(infos)
        ]
        self.end_effector = next(link.index for link in self.links if link.name == END_EFFECTOR_LINK)
        self.camera_link = next(link.index for link in self.links if link.name == "head_camera")

    def reset(self, q: np.ndarray) -> None:
        """Teleport the arm to joint angles ``q`` at rest (no physics)."""
        for joint, angle in zip(self.joints, q, strict=True):
            p.resetJointState(self.body, joint, float(angle), 0.0, physicsClientId=self.client)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured (positions, velocities) of the five arm joints."""
        states = p.getJointStates(self.body, self.joints, physicsClientId=self.client)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def command(self, q: np.ndarray, force: float, gain: float) -> None:
        """Send position targets ``q`` to the arm's joint controllers."""
        p.setJointMotorControlArray(
            self.body, self.joints, p.POSITION_CONTROL, targetPositions=[float(a) for a in q],
            forces=[force] * len(self.joints), positionGains=[gain] * len(self.joints),
            physicsClientId=self.client,
        )

    def solve_ik(self, target: np.ndarray, rest: np.ndarray, refinements: int = 1) -> np.ndarray:
        """Joint angles that put the fingertip at ``target``, starting from the current pose.

        One pass of pybullet's damped least-squares IK with a null-space pull towards ``rest``
        keeps the redundant arm in one posture family across the dataset; refinement passes
        without the pull, each seeded from the last solution, remove the residual it leaves.
        Leaves the arm at the solution (kinematically).
        """
        q = self._ik(target, rest)
        for _ in range(refinements):
            self.reset(q)
            q = self._ik(target, None)
        self.reset(q)
        return q

    def _ik(self, target: np.ndarray, rest: np.ndarray | None) -> np.ndarray:
        null_space = {} if rest is None else dict(
            lowerLimits=self.lower.tolist(), upperLimits=self.upper.tolist(),
            jointRanges=(self.upper - self.lower).tolist(), restPoses=[float(v) for v in rest],
        )
        q = p.calculateInverseKinematics(
            self.body, self.end_effector, [float(v) for v in target], maxNumIterations=100,
            residualThreshold=1e-5, physicsClientId=self.client, **null_space,
        )
        return np.clip(np.array(q), self.lower, self.upper)

    def fingertip(self) -> np.ndarray:
        """World position of the fingertip for the current joint angles."""
        state = p.getLinkState(self.body, self.end_effector, computeForwardKinematics=1, physicsClientId=self.client)
        return np.array(state[4])

    def link_poses(self) -> np.ndarray:
        """World poses (x, y, z, qx, qy, qz, qw) of all links, ``self.links`` order; shape (L, 7)."""
        base = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        states = p.getLinkStates(self.body, [link.index for link in self.links[1:]],
                                 computeForwardKinematics=1, physicsClientId=self.client)
        return canonical(np.array([(*base[0], *base[1])] + [(*s[4], *s[5]) for s in states]))

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix (columns: forward x, left y, up z) of the head camera."""
        state = p.getLinkState(self.body, self.camera_link, computeForwardKinematics=1, physicsClientId=self.client)
        rotation = np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.array(state[4]), rotation

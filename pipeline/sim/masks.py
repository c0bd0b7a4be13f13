"""Which pixels of a recorded frame show each object, from the recorded state.

The scene of an episode is built again, then for each frame the arm is set to its recorded joint
angles and both objects to their recorded poses (no physics), and the head camera renders which body
each pixel shows. The same state renders the recorded image again (tested), so the masks belong to
the frames the dataset holds. What a CAE's held-out error on the objects' pixels is measured on.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.config import SimulateConfig
from pipeline.episode import Episode
from pipeline.sim.objects import ObjectSpec
from pipeline.sim.randomise import Randomisation
from pipeline.sim.recorder import EpisodeRecorder
from pipeline.sim.scene import Arrangement, HeadCamera, build_scene

BACKGROUND, LEFT, RIGHT = 0, 1, 2  # the labels of a mask: anything else, the left object, the right object (of two)
# in a row of more, object i (from the left) is label i + 1


def object_masks(recorder: EpisodeRecorder, episode: Episode, frames: Sequence[int]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(masks (F, H, W) uint8 of :data:`BACKGROUND` and each object's label (:data:`LEFT` / :data:`RIGHT` of two;
    object i from the left is i + 1), the re-rendered images (F, H, W, 3)) of ``frames`` of ``episode``, rendered in
    ``recorder``'s pybullet client."""
    config: SimulateConfig = recorder.config
    record = episode.record
    arrangement = Arrangement(*(ObjectSpec(o["word"], o["shape"], o["colour"]) for o in record.objects.values()))
    scene = build_scene(recorder.client, arrangement, config.scene, np.random.default_rng(record.seed),
                        config.physics.physics_hz,
                        Randomisation.from_facts(record.randomisation, len(arrangement.objects)))
    camera = HeadCamera(scene, config.camera)
    masks = np.zeros((len(frames), config.camera.height, config.camera.width), np.uint8)
    images = np.zeros((*masks.shape, 3), np.uint8)
    for i, t in enumerate(frames):
        scene.robot.reset(episode.joint_positions[t])
        for index, pose in enumerate(episode.object_poses[t]):
            scene.place_object(index, pose)
        images[i], bodies = camera.render_segmented()
        for label, body in enumerate(scene.objects, start=LEFT):
            masks[i][bodies == body] = label
    return masks, images

"""Show an episode in Rerun: egocentric camera, joint angles, the robot in 3D, objects, description.

Works on a raw MCAP episode and on a converted LeRobot dataset; the robot is drawn from the
package's URDF with ``rerun.urdf.UrdfTree`` and animated from the recorded joint angles.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from pipeline import registry
from pipeline.config import positions_of
from pipeline.errors import PipelineError
from pipeline.schema import ARM_JOINTS, urdf_path
from pipeline.sim.objects import ObjectSpec

CAMERA = "camera/head"
RECORDED_CAMERA = "camera/recorded"
ROBOT = "robot"
OBJECTS = "world/objects"
JOINTS = "joints"
DESCRIPTION = "description"


class ViewError(PipelineError):
    """What was asked for cannot be shown: no such episode, no camera frames, no viewer to open."""


class RecordingSaveError(ViewError):
    """The ``--save`` path cannot take the recording (its folder is a file, or is missing); the message names it."""


@dataclass
class ViewEpisode:
    """What the viewer needs of one episode, from whichever source."""

    images: np.ndarray  # (T, H, W, 3) uint8
    joint_positions: np.ndarray  # (T, 5)
    joint_commands: np.ndarray  # (T, 5)
    object_poses: np.ndarray  # (T, N, 7), left to right
    record: dict[str, Any]
    fps: int

    @property
    def num_frames(self) -> int:
        """Number of frames."""
        return int(self.images.shape[0])


def from_mcap(path: str | Path) -> ViewEpisode:
    """An episode from its MCAP log."""
    from pipeline.formats.mcap_episode import read_episode

    manifest = Path(path).parent / "manifest.json"  # a project's own words, as its recording declared them
    if manifest.is_file():
        registry.declare_recorded(json.loads(manifest.read_text()).get("declared"), str(manifest))
    episode = read_episode(path)
    record = episode.record.to_dict()
    return ViewEpisode(episode.images, episode.joint_positions, episode.joint_commands,
                       episode.object_poses, record, record["fps"])


def from_dataset(root: str | Path, episode_index: int) -> ViewEpisode:
    """Episode ``episode_index`` of a converted LeRobot dataset folder."""
    import pyarrow as pa

    from pipeline.formats.lerobot import (
        ACTION_KEY,
        ENV_KEY,
        IMAGE_KEY,
        STATE_KEY,
        DatasetReadError,
        read_episodes,
        read_pvae_info,
    )
    from pipeline.formats.metadata import INFO_PATH, load_info
    from pipeline.formats.png import decode_png

    root = Path(root)
    info, problem = load_info(root)  # one line naming the file and the field, never a traceback
    if problem:
        raise DatasetReadError(root / INFO_PATH, problem.removeprefix(f"{INFO_PATH}: "))
    if IMAGE_KEY not in info.features:
        raise ViewError(f"{root}: has no camera frames to show (an imported corpus)")
    pvae_info = read_pvae_info(root)
    registry.declare_recorded(pvae_info.get("declared"), str(root / "meta" / "pvae.json"))
    dataset = pvae_info.get("dataset")
    episodes = read_episodes(root)
    rows = [e for e in episodes if e["episode_index"] == episode_index]
    if not rows:
        raise ViewError(f"{root}: has no episode {episode_index} (it has {len(episodes)})")
    meta = rows[0]
    data_file = root / info.data_path.format(chunk_index=meta["data/chunk_index"], file_index=meta["data/file_index"])
    if not data_file.is_file():
        raise DatasetReadError(data_file, f"missing (meta/episodes puts episode {episode_index} in it)")
    try:
        table = pq.read_table(data_file, filters=[("episode_index", "=", episode_index)])
        cells = table[IMAGE_KEY].to_pylist()
    except (OSError, KeyError, pa.ArrowException) as err:
        raise DatasetReadError(data_file, f"cannot be read ({err})") from None
    images = []
    for frame, cell in enumerate(cells):
        try:
            images.append(decode_png(cell["bytes"]))
        except Exception as err:  # any decoder failure: the frame and its file are named
            raise DatasetReadError(data_file, f"image of episode {episode_index} frame {frame} does not decode "
                                              f"({err})") from None
    if not images or len({image.shape for image in images}) != 1:
        raise DatasetReadError(data_file, f"episode {episode_index} has no frames, or images of different shapes")
    images = np.stack(images)
    record = {
        "description": meta["description"], "alternatives": meta["alternatives"], "action": meta["action"],
        "arrangement": meta["arrangement"], "dataset": dataset, "episode_index": episode_index,
        "objects": {side: {"word": meta[f"{side}_object"], "shape": meta[f"{side}_shape"], "colour": meta[f"{side}_colour"]}
                    for side in positions_of(meta["arrangement"])},
        "randomisation": {"object_scale": meta["object_scale"]} if meta.get("object_scale") is not None else None,
    }
    return ViewEpisode(
        images=images,
        joint_positions=np.array(table[STATE_KEY].to_pylist(), np.float64),
        joint_commands=np.array(table[ACTION_KEY].to_pylist(), np.float64),
        object_poses=np.array(table[ENV_KEY].to_pylist(), np.float64).reshape(len(images), -1, 7),
        record=record, fps=info.fps,
    )


def blueprint():
    """Layout: the 3D scene beside the camera, joint angles and the description."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="scene", origin="/"),
            rrb.Vertical(
                rrb.Spatial2DView(name="egocentric camera", origin=CAMERA),
                rrb.TimeSeriesView(name="joint angles (rad)", origin=JOINTS),
                rrb.TextDocumentView(name="description", origin=DESCRIPTION),
                row_shares=[3, 3, 1],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def log_episode(rec, episode: ViewEpisode) -> None:
    """Log ``episode`` into the Rerun recording stream ``rec``."""
    import rerun as rr

    tree = rr.urdf.UrdfTree.from_file_path(urdf_path(), entity_path_prefix=ROBOT)
    tree.log_urdf_to_recording(rec)
    joints = {joint.name: joint for joint in tree.joints()}
    record = episode.record
    text = (f"**{record['description']}**  \n{record.get('action', '')} on {record.get('arrangement', '')}  \n"
            f"alternatives: {', '.join(record.get('alternatives', []))}")
    rec.log(DESCRIPTION, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)
    for name in ARM_JOINTS:
        rec.log(f"{JOINTS}/{name}", rr.SeriesLines(names=name), static=True)
        rec.log(f"{JOINTS}/{name}/command", rr.SeriesLines(names=f"{name} command", widths=1.0), static=True)
    sizes, colours = _object_looks(record)
    for t in range(episode.num_frames):
        rec.set_time("frame", sequence=t)
        rec.set_time("sim_time", duration=t / episode.fps)
        rec.log(CAMERA, rr.Image(episode.images[t]))
        for i, name in enumerate(ARM_JOINTS):
            angle = float(episode.joint_positions[t, i])
            rec.log(f"{JOINTS}/{name}", rr.Scalars(angle))
            rec.log(f"{JOINTS}/{name}/command", rr.Scalars(float(episode.joint_commands[t, i])))
            rec.log("transforms", joints[name].compute_transform(angle, clamp=False))
        poses = episode.object_poses[t]
        rec.log(OBJECTS, rr.Boxes3D(half_sizes=sizes, centers=poses[:, :3], quaternions=poses[:, 3:],
                                    colors=colours, labels=[o["word"] for o in record["objects"].values()]))


def comparison_blueprint():
    """Layout of an executed command: the executed scene, its camera beside the recorded one, joints."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="executed", origin="/"),
            rrb.Vertical(
                rrb.Horizontal(rrb.Spatial2DView(name="camera, executed", origin=CAMERA),
                               rrb.Spatial2DView(name="camera, recorded", origin=RECORDED_CAMERA)),
                rrb.TimeSeriesView(name="joint angles (rad): executed, generated, recorded", origin=JOINTS),
                rrb.TextDocumentView(name="description", origin=DESCRIPTION),
                row_shares=[3, 3, 1],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def record_comparison(executed: ViewEpisode, recorded: ViewEpisode, save: str | Path | None = None,
                      spawn: bool = False):
    """A recording of a generated motion executed in the simulator, with the recorded motion beside it.

    ``executed.joint_commands`` are the generated joints; the recorded episode's camera and joint
    angles are logged next to them (``camera/recorded``, ``joints/<joint>/recorded``).
    """
    import rerun as rr

    rec = rr.RecordingStream("pvae", recording_id=f"executed-{recorded.record.get('episode_index', 0)}",
                             send_properties=False)
    if save is not None:
        _save_to(rec, save, comparison_blueprint())
    if spawn:
        _spawn(rec, comparison_blueprint())
    log_episode(rec, executed)
    for name in ARM_JOINTS:
        rec.log(f"{JOINTS}/{name}/recorded", rr.SeriesLines(names=f"{name} recorded", widths=1.0), static=True)
    for t in range(recorded.num_frames):
        rec.set_time("frame", sequence=t)
        rec.set_time("sim_time", duration=t / recorded.fps)
        rec.log(RECORDED_CAMERA, rr.Image(recorded.images[t]))
        for i, name in enumerate(ARM_JOINTS):
            rec.log(f"{JOINTS}/{name}/recorded", rr.Scalars(float(recorded.joint_positions[t, i])))
    rec.flush()
    return rec


def _object_looks(record: dict[str, Any]) -> tuple[list, list]:
    """Half extents and colours of the objects, left to right, at the sizes the episode drew (its randomisation)."""
    objects = list(record["objects"].values())
    scales = (record.get("randomisation") or {}).get("object_scale") or [1.0] * len(objects)
    sizes, colours = [], []
    for obj, scale in zip(objects, scales, strict=True):
        sizes.append(ObjectSpec(obj["word"], obj["shape"], obj["colour"], scale).half_extents)
        colours.append([int(255 * c) for c in registry.COLOUR_SPECS[obj["colour"]].rgba])
    return sizes, colours


def record_episode(episode: ViewEpisode, save: str | Path | None = None, spawn: bool = False,
                   recording_id: str | None = None):
    """Make a recording of ``episode``: saved to an ``.rrd`` file, sent to a spawned viewer, or both."""
    import rerun as rr

    rid = recording_id or f"{episode.record.get('dataset', 'episode')}-{episode.record.get('episode_index', 0)}"
    rec = rr.RecordingStream("pvae", recording_id=rid, send_properties=False)
    if save is not None:
        _save_to(rec, save, blueprint())
    if spawn:
        _spawn(rec, blueprint())
    log_episode(rec, episode)
    rec.flush()
    return rec


def check_save_path(save: str | Path) -> None:
    """Refuse, in one line naming it, a ``--save`` path whose folder is a file or does not exist, or that is a folder."""
    path = Path(save)
    if path.is_dir():
        raise RecordingSaveError(f"--save {path}: is a folder; give a file in it, e.g. {path / 'episode.rrd'}")
    for folder in path.parents:
        if folder.exists():
            if not folder.is_dir():
                raise RecordingSaveError(f"--save {path}: {folder} is a file, not a folder; give a path in a folder")
            break
    if not path.parent.is_dir():
        raise RecordingSaveError(f"--save {path}: the folder {path.parent} does not exist; create it first")


def _spawn(rec, default_blueprint) -> None:
    """Open a Rerun viewer for ``rec``; one line if none can start (no display, no viewer installed)."""
    try:
        rec.spawn(default_blueprint=default_blueprint)
    except RuntimeError as err:  # rerun's refusal to start its viewer
        raise ViewError(f"cannot open the Rerun viewer ({err}); use --save episode.rrd") from None


def _save_to(rec, save: str | Path, default_blueprint) -> None:
    """Stream the recording ``rec`` to the file ``save``; a path that cannot take it is one line naming it."""
    check_save_path(save)
    try:
        rec.save(str(save), default_blueprint=default_blueprint)
    except RuntimeError as err:  # rerun's own refusal (permissions, ...): not the viewer's
        raise RecordingSaveError(f"--save {save}: cannot be written ({err})") from None

"""One episode <-> one MCAP file, with Foxglove's protobuf schemas so Foxglove and Rerun read it.

Topics (times are simulation time, never the wall clock, so files are byte-reproducible):

- ``/camera/head/image``   foxglove.RawImage (rgb8), every step
- ``/joint_states``        foxglove.JointStates: measured position and velocity of the 5 arm joints
- ``/joint_commands``      foxglove.JointStates: the position targets sent after each frame
- ``/tf``                  foxglove.FrameTransforms: parent -> child for every URDF joint,
                           ``world -> base_link`` and ``world -> left_object / right_object``
- ``/robot_description``   the URDF as ROS 2 ``std_msgs/msg/String`` (CDR), once
- ``/episode``             the :class:`~pipeline.episode.EpisodeRecord` as JSON, once; also stored
                           as the MCAP metadata record ``episode``
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from pipeline import __version__
from pipeline.episode import Episode, EpisodeRecord

IMAGE_TOPIC = "/camera/head/image"
JOINT_STATES_TOPIC = "/joint_states"
JOINT_COMMANDS_TOPIC = "/joint_commands"
TF_TOPIC = "/tf"
ROBOT_DESCRIPTION_TOPIC = "/robot_description"
EPISODE_TOPIC = "/episode"
CAMERA_FRAME = "head_camera"
OBJECT_FRAMES = ("left_object", "right_object")
LIBRARY = f"pvae-pipeline {__version__}"

_STRING_MSGDEF = "string data"
_EPISODE_SCHEMA = {
    "title": "pvae.EpisodeRecord",
    "type": "object",
    "description": "One recorded episode of the PVAE tabletop study (see pipeline/episode.py).",
    "properties": {name: {} for name in EpisodeRecord.__dataclass_fields__},
}


class EpisodeFileError(ValueError):
    """An MCAP episode file that cannot be read (corrupt, truncated or not one of ours)."""


def write_episode(episode: Episode, path: str | Path) -> None:
    """Write ``episode`` to ``path`` atomically (a temporary file renamed into place)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as stream:
        _write(episode, stream)
    os.replace(tmp, path)


def _write(episode: Episode, stream) -> None:
    writer = Writer(stream, compression=CompressionType.ZSTD)
    writer.start(profile="", library=LIBRARY)
    channel = _Channels(writer)
    record = episode.record.to_dict()
    t0 = int(episode.times_ns[0])
    writer.add_metadata("episode", {k: json.dumps(v) if not isinstance(v, str) else v for k, v in record.items()})
    string_encoder = serialize_dynamic("std_msgs/msg/String", _STRING_MSGDEF)["std_msgs/msg/String"]
    writer.add_message(channel.robot_description, t0, string_encoder({"data": episode.urdf}), t0)
    writer.add_message(channel.episode, t0, json.dumps(record).encode(), t0)
    height, width = episode.images.shape[1:3]
    for t, time_ns in enumerate(episode.times_ns.tolist()):
        stamp = Timestamp(seconds=time_ns // 1_000_000_000, nanos=time_ns % 1_000_000_000)
        image = RawImage(timestamp=stamp, frame_id=CAMERA_FRAME, width=width, height=height,
                         encoding="rgb8", step=3 * width, data=episode.images[t].tobytes())
        writer.add_message(channel.image, time_ns, image.SerializeToString(), time_ns, sequence=t)
        states = _joint_states(stamp, episode.joint_names, episode.joint_positions[t], episode.joint_velocities[t])
        writer.add_message(channel.joint_states, time_ns, states.SerializeToString(), time_ns, sequence=t)
        commands = _joint_states(stamp, episode.joint_names, episode.joint_commands[t], None)
        writer.add_message(channel.joint_commands, time_ns, commands.SerializeToString(), time_ns, sequence=t)
        tf = _frame_transforms(stamp, episode, t)
        writer.add_message(channel.tf, time_ns, tf.SerializeToString(), time_ns, sequence=t)
    writer.finish()


class _Channels:
    """Registers our schemas and topics on a writer, in a fixed order (deterministic ids)."""

    def __init__(self, writer: Writer) -> None:
        def proto_schema(cls) -> int:
            data = build_file_descriptor_set(cls).SerializeToString()
            return writer.register_schema(cls.DESCRIPTOR.full_name, "protobuf", data)

        ros_string = writer.register_schema("std_msgs/msg/String", "ros2msg", _STRING_MSGDEF.encode())
        episode = writer.register_schema("pvae.EpisodeRecord", "jsonschema", json.dumps(_EPISODE_SCHEMA).encode())
        image, joints, tf = proto_schema(RawImage), proto_schema(JointStates), proto_schema(FrameTransforms)
        self.robot_description = writer.register_channel(ROBOT_DESCRIPTION_TOPIC, "cdr", ros_string)
        self.episode = writer.register_channel(EPISODE_TOPIC, "json", episode)
        self.image = writer.register_channel(IMAGE_TOPIC, "protobuf", image)
        self.joint_states = writer.register_channel(JOINT_STATES_TOPIC, "protobuf", joints)
        self.joint_commands = writer.register_channel(JOINT_COMMANDS_TOPIC, "protobuf", joints)
        self.tf = writer.register_channel(TF_TOPIC, "protobuf", tf)


def _joint_states(stamp: Timestamp, names: list[str], positions: np.ndarray, velocities: np.ndarray | None) -> JointStates:
    joints = [
        JointState(name=name, position=float(positions[i]),
                   velocity=float(velocities[i]) if velocities is not None else 0.0)
        for i, name in enumerate(names)
    ]
    return JointStates(timestamp=stamp, joints=joints)


def _frame_transforms(stamp: Timestamp, episode: Episode, t: int) -> FrameTransforms:
    poses = episode.link_poses[t]
    index = {name: i for i, name in enumerate(episode.link_names)}
    transforms = [_transform(stamp, "world", episode.link_names[0], poses[0])]
    for i, (name, parent) in enumerate(zip(episode.link_names, episode.link_parents, strict=True)):
        if parent is not None:
            transforms.append(_transform(stamp, parent, name, _relative(poses[index[parent]], poses[i])))
    for frame, pose in zip(OBJECT_FRAMES, episode.object_poses[t], strict=True):
        transforms.append(_transform(stamp, "world", frame, pose))
    return FrameTransforms(transforms=transforms)


def _transform(stamp: Timestamp, parent: str, child: str, pose: np.ndarray) -> FrameTransform:
    tf = FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=child)
    tf.translation.x, tf.translation.y, tf.translation.z = (float(v) for v in pose[:3])
    tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = (float(v) for v in pose[3:])
    return tf


def _relative(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    """Pose of ``child`` in the frame of ``parent`` (both world poses)."""
    rp = _quat_matrix(parent[3:])
    rc = _quat_matrix(child[3:])
    return np.concatenate([rp.T @ (child[:3] - parent[:3]), _matrix_quat(rp.T @ rc)])


def _compose(parent: np.ndarray, relative: np.ndarray) -> np.ndarray:
    rp = _quat_matrix(parent[3:])
    return np.concatenate([parent[:3] + rp @ relative[:3], _matrix_quat(rp @ _quat_matrix(relative[3:]))])


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _matrix_quat(m: np.ndarray) -> np.ndarray:
    """Rotation matrix -> unit quaternion (x, y, z, w), w >= 0 (Shepperd's method: stable everywhere)."""
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    k = int(np.argmax([trace, m[0, 0], m[1, 1], m[2, 2]]))
    if k == 0:
        s = 2 * np.sqrt(1 + trace)
        q = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], s * s / 4]) / s
    elif k == 1:
        s = 2 * np.sqrt(1 + 2 * m[0, 0] - trace)
        q = np.array([s * s / 4, m[0, 1] + m[1, 0], m[0, 2] + m[2, 0], m[2, 1] - m[1, 2]]) / s
    elif k == 2:
        s = 2 * np.sqrt(1 + 2 * m[1, 1] - trace)
        q = np.array([m[0, 1] + m[1, 0], s * s / 4, m[1, 2] + m[2, 1], m[0, 2] - m[2, 0]]) / s
    else:
        s = 2 * np.sqrt(1 + 2 * m[2, 2] - trace)
        q = np.array([m[0, 2] + m[2, 0], m[1, 2] + m[2, 1], s * s / 4, m[1, 0] - m[0, 1]]) / s
    q = q / np.linalg.norm(q)
    return -q if q[3] < 0 else q


def read_record(path: str | Path) -> EpisodeRecord:
    """Only the episode record of an MCAP file, from its metadata (fast: no messages decoded)."""
    path = Path(path)
    try:
        with open(path, "rb") as stream:
            for metadata in make_reader(stream).iter_metadata():
                if metadata.name == "episode":
                    return _record_from_metadata(metadata.metadata)
    except (McapError, OSError, ValueError, KeyError, TypeError) as err:
        raise EpisodeFileError(f"{path}: not a readable episode log ({err})") from None
    raise EpisodeFileError(f"{path}: has no 'episode' metadata record")


def read_episode(path: str | Path) -> Episode:
    """Read a whole episode back from an MCAP file written by :func:`write_episode`."""
    path = Path(path)
    try:
        return _read(path)
    except EpisodeFileError:
        raise
    except Exception as err:  # any decoding failure of a damaged file is reported with its name
        raise EpisodeFileError(f"{path}: not a readable episode log ({type(err).__name__}: {err})") from None


def _read(path: Path) -> Episode:
    images, states, commands, tfs = [], [], [], []
    times: list[int] = []
    record = urdf = None
    string_decoder = generate_dynamic("std_msgs/msg/String", _STRING_MSGDEF)["std_msgs/msg/String"]
    with open(path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            topic = channel.topic
            if topic == IMAGE_TOPIC:
                image = RawImage.FromString(message.data)
                images.append(np.frombuffer(image.data, np.uint8).reshape(image.height, image.width, 3))
                times.append(message.log_time)
            elif topic == JOINT_STATES_TOPIC:
                states.append(JointStates.FromString(message.data))
            elif topic == JOINT_COMMANDS_TOPIC:
                commands.append(JointStates.FromString(message.data))
            elif topic == TF_TOPIC:
                tfs.append(FrameTransforms.FromString(message.data))
            elif topic == EPISODE_TOPIC:
                record = EpisodeRecord.from_dict(json.loads(message.data))
            elif topic == ROBOT_DESCRIPTION_TOPIC:
                urdf = string_decoder(message.data).data
    if record is None or urdf is None:
        raise EpisodeFileError(f"{path}: missing the {EPISODE_TOPIC} or {ROBOT_DESCRIPTION_TOPIC} message")
    if not (len(images) == len(states) == len(commands) == len(tfs) == record.num_frames):
        raise EpisodeFileError(
            f"{path}: {record.num_frames} frames expected, found {len(images)} images, "
            f"{len(states)} joint states, {len(commands)} joint commands, {len(tfs)} transforms"
        )
    link_names, link_parents, link_poses, object_poses = _poses_from_tf(tfs)
    return Episode(
        record=record,
        times_ns=np.array(times, dtype=np.int64),
        images=np.stack(images),
        joint_positions=np.array([[j.position for j in s.joints] for s in states]),
        joint_velocities=np.array([[j.velocity for j in s.joints] for s in states]),
        joint_commands=np.array([[j.position for j in s.joints] for s in commands]),
        link_poses=link_poses,
        object_poses=object_poses,
        joint_names=[j.name for j in states[0].joints],
        link_names=link_names,
        link_parents=link_parents,
        urdf=urdf,
    )


def _poses_from_tf(tfs: list[FrameTransforms]):
    """World poses of links and objects per frame, composed back from the parent -> child tree."""
    first = tfs[0].transforms
    robot = [tf for tf in first if tf.child_frame_id not in OBJECT_FRAMES]
    link_names = [tf.child_frame_id for tf in robot]
    link_parents: list[str | None] = [None if tf.parent_frame_id == "world" else tf.parent_frame_id for tf in robot]
    link_poses = np.empty((len(tfs), len(robot), 7))
    object_poses = np.empty((len(tfs), 2, 7))
    for t, message in enumerate(tfs):
        world: dict[str, np.ndarray] = {}
        for i, tf in enumerate(message.transforms):
            pose = np.array([tf.translation.x, tf.translation.y, tf.translation.z,
                             tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w])
            if tf.child_frame_id in OBJECT_FRAMES:
                object_poses[t, OBJECT_FRAMES.index(tf.child_frame_id)] = pose
                continue
            world[tf.child_frame_id] = pose if tf.parent_frame_id == "world" else _compose(world[tf.parent_frame_id], pose)
            link_poses[t, i] = world[tf.child_frame_id]
    return link_names, link_parents, link_poses, object_poses


def _record_from_metadata(metadata: dict[str, str]) -> EpisodeRecord:
    fields = EpisodeRecord.__dataclass_fields__
    data = {}
    for name, field in fields.items():
        raw = metadata[name]
        data[name] = raw if field.type == "str" else json.loads(raw)
    return EpisodeRecord.from_dict(data)

"""One episode <-> one MCAP file, with Foxglove's protobuf schemas so Foxglove and Rerun read it.

Topics (times are simulation time, never the wall clock, so files are byte-reproducible):

- ``/camera/head/image``   foxglove.RawImage (rgb8), every step
- ``/joint_states``        foxglove.JointStates: measured position and velocity of the 5 arm joints
- ``/joint_commands``      foxglove.JointStates: the position targets sent after each frame
- ``/tf``                  foxglove.FrameTransforms: parent -> child for every URDF joint,
                           ``world -> base_link`` and ``world -> left_object / ... / right_object`` (a frame per position)
- ``/robot_description``   the URDF as ROS 2 ``std_msgs/msg/String`` (CDR), once
- ``/episode``             the :class:`~pipeline.episode.EpisodeRecord` as JSON, once; also stored
                           as the MCAP metadata record ``episode``
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from pipeline import __version__
from pipeline.config import POSITIONS
from pipeline.episode import Episode, EpisodeRecord
from pipeline.errors import PipelineError
from pipeline.files import atomic_path
from pipeline.poses import compose, relative

IMAGE_TOPIC = "/camera/head/image"
JOINT_STATES_TOPIC = "/joint_states"
JOINT_COMMANDS_TOPIC = "/joint_commands"
TF_TOPIC = "/tf"
ROBOT_DESCRIPTION_TOPIC = "/robot_description"
EPISODE_TOPIC = "/episode"
CAMERA_FRAME = "head_camera"


def object_frames(count: int) -> tuple[str, ...]:
    """The TF frames of a row of ``count`` objects, left to right: ``left_object``, ..., ``right_object``."""
    return tuple(f"{side}_object" for side in POSITIONS[count])


ANY_OBJECT_FRAME = frozenset(frame for count in POSITIONS for frame in object_frames(count))
LIBRARY = f"pvae-pipeline {__version__}"

_STRING_MSGDEF = "string data"


def _episode_schema(record: dict) -> dict:
    """The JSON schema of the ``/episode`` message: the record's own fields (an episode without randomisation has
    none of its field, as before it existed)."""
    return {
        "title": "pvae.EpisodeRecord",
        "type": "object",
        "description": "One recorded episode of the PVAE tabletop study (see pipeline/episode.py).",
        "properties": {name: {} for name in record},
    }


class EpisodeFileError(PipelineError):
    """An MCAP episode file that cannot be read (corrupt, truncated or not one of ours)."""


def write_episode(episode: Episode, path: str | Path) -> None:
    """Write ``episode`` to ``path`` atomically (a temporary file renamed into place)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as stream:
        _write(episode, stream)


def _write(episode: Episode, stream) -> None:
    writer = Writer(stream, compression=CompressionType.ZSTD)
    writer.start(profile="", library=LIBRARY)
    record = episode.record.to_dict()
    channel = _Channels(writer, record)
    t0 = int(episode.times_ns[0])
    writer.add_metadata("episode", {k: json.dumps(v) if not isinstance(v, str) else v for k, v in record.items()})
    string_encoder = serialize_dynamic("std_msgs/msg/String", _STRING_MSGDEF)["std_msgs/msg/String"]
    writer.add_message(channel.robot_description, t0, string_encoder({"data": episode.urdf}), t0)
    writer.add_message(channel.episode, t0, json.dumps(record).encode(), t0)
    height, width = episode.images.shape[1:3]
    local_poses = _local_link_poses(episode)
    for t, time_ns in enumerate(episode.times_ns.tolist()):
        stamp = Timestamp(seconds=time_ns // 1_000_000_000, nanos=time_ns % 1_000_000_000)
        image = RawImage(timestamp=stamp, frame_id=CAMERA_FRAME, width=width, height=height,
                         encoding="rgb8", step=3 * width, data=episode.images[t].tobytes())
        writer.add_message(channel.image, time_ns, image.SerializeToString(), time_ns, sequence=t)
        states = _joint_states(stamp, episode.joint_names, episode.joint_positions[t], episode.joint_velocities[t])
        writer.add_message(channel.joint_states, time_ns, states.SerializeToString(), time_ns, sequence=t)
        commands = _joint_states(stamp, episode.joint_names, episode.joint_commands[t], None)
        writer.add_message(channel.joint_commands, time_ns, commands.SerializeToString(), time_ns, sequence=t)
        tf = _frame_transforms(stamp, episode, local_poses[t], episode.object_poses[t])
        writer.add_message(channel.tf, time_ns, tf.SerializeToString(), time_ns, sequence=t)
    writer.finish()


class _Channels:
    """Registers our schemas and topics on a writer, in a fixed order (deterministic ids)."""

    def __init__(self, writer: Writer, record: dict) -> None:
        def proto_schema(cls) -> int:
            data = build_file_descriptor_set(cls).SerializeToString()
            return writer.register_schema(cls.DESCRIPTOR.full_name, "protobuf", data)

        ros_string = writer.register_schema("std_msgs/msg/String", "ros2msg", _STRING_MSGDEF.encode())
        episode = writer.register_schema("pvae.EpisodeRecord", "jsonschema", json.dumps(_episode_schema(record)).encode())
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


def _local_link_poses(episode: Episode) -> np.ndarray:
    """Each link's pose in its parent's frame (the base's in the world), shape (T, L, 7)."""
    index = {name: i for i, name in enumerate(episode.link_names)}
    parents = [index.get(parent, -1) for parent in episode.link_parents]
    local = episode.link_poses.copy()
    linked = [i for i, parent in enumerate(parents) if parent >= 0]
    local[:, linked] = relative(episode.link_poses[:, [parents[i] for i in linked]], episode.link_poses[:, linked])
    return local


def _frame_transforms(stamp: Timestamp, episode: Episode, local: np.ndarray, objects: np.ndarray) -> FrameTransforms:
    transforms = [
        _transform(stamp, parent or "world", name, pose)
        for name, parent, pose in zip(episode.link_names, episode.link_parents, local, strict=True)
    ]
    transforms += [_transform(stamp, "world", frame, pose)
                   for frame, pose in zip(object_frames(len(objects)), objects, strict=True)]
    return FrameTransforms(transforms=transforms)


def _transform(stamp: Timestamp, parent: str, child: str, pose: np.ndarray) -> FrameTransform:
    x, y, z, qx, qy, qz, qw = pose.tolist()
    return FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
                          translation=Vector3(x=x, y=y, z=z), rotation=Quaternion(x=qx, y=qy, z=qz, w=qw))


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


def verify_episode(path: str | Path) -> EpisodeRecord:
    """The episode record of an MCAP file once every CRC it carries has been checked: each chunk's and the
    data section's (which covers the metadata too). A damaged or truncated file raises EpisodeFileError."""
    path = Path(path)
    try:
        with open(path, "rb") as stream:
            for _ in StreamReader(stream, validate_crcs=True).records:
                pass
    except Exception as err:  # a CRC mismatch, a truncated record, a decompression failure: the file is damaged
        raise EpisodeFileError(f"{path}: damaged ({type(err).__name__}: {err})") from None
    return read_record(path)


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
        for _, channel, message in make_reader(stream, validate_crcs=True).iter_messages(log_time_order=False):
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
    if np.any(np.diff(np.array(times, dtype=np.int64)) < 0):
        raise EpisodeFileError(f"{path}: camera frames are not in time order")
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
    robot = [tf for tf in first if tf.child_frame_id not in ANY_OBJECT_FRAME]
    link_names = [tf.child_frame_id for tf in robot]
    link_parents: list[str | None] = [None if tf.parent_frame_id == "world" else tf.parent_frame_id for tf in robot]
    raw = np.array([[(tf.translation.x, tf.translation.y, tf.translation.z,
                      tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w) for tf in m.transforms] for m in tfs])
    objects = [i for i, tf in enumerate(first) if tf.child_frame_id in ANY_OBJECT_FRAME]
    frames = object_frames(len(objects)) if len(objects) in POSITIONS else ()
    if sorted(first[i].child_frame_id for i in objects) != sorted(frames):
        raise ValueError(f"object frames {[first[i].child_frame_id for i in objects]} are not those of a row")
    object_order = [frames.index(first[i].child_frame_id) for i in objects]
    object_poses = raw[:, objects][:, np.argsort(object_order)]
    link_poses = raw[:, : len(robot)].copy()
    for i, parent in enumerate(link_parents):  # parents come before their children
        if parent is not None:
            link_poses[:, i] = compose(link_poses[:, link_names.index(parent)], link_poses[:, i])
    return link_names, link_parents, link_poses, object_poses


def _record_from_metadata(metadata: dict[str, str]) -> EpisodeRecord:
    fields = EpisodeRecord.__dataclass_fields__
    data = {}
    for name, field in fields.items():
        if name == "randomisation" and name not in metadata:  # an episode of a dataset without randomisation
            continue
        raw = metadata[name]
        data[name] = raw if field.type == "str" else json.loads(raw)
    return EpisodeRecord.from_dict(data)

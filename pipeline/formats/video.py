"""The camera as video, as LeRobot stores it: AV1 (SVT-AV1) in MP4, episodes one after another.

With ``convert.video`` the frames go to ``videos/observation.images.head/chunk-CCC/file-FFF.mp4``
instead of PNG cells of the frame rows, encoded with LeRobot 0.6.1's defaults (``libsvtav1``,
``yuv420p``, keyframe every 2 frames, CRF 30, preset 12, fast-decode 0), a new file once one passes
``video_files_size_in_mb``; ``meta/episodes`` records each episode's file and its first and last
timestamp in it, the feature's ``info`` the encoding, as LeRobot's own writer does.

The bytes depend only on the frames: the RGB -> YUV 4:2:0 conversion is integer arithmetic here
(BT.601, limited range, as libswscale defaults to), not libswscale's, whose SIMD paths are not
bit-exact across CPUs; SVT-AV1's kernels are (its encoder gives the same bytes with its C code
and with every instruction set, which a test checks) and so is its output whatever the thread count.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
CODEC, PIX_FMT, GOP, CRF, PRESET, FAST_DECODE = "libsvtav1", "yuv420p", 2, 30, 12, 0  # LeRobot's VideoEncoderConfig()
VIDEO_FILE_SIZE_MB = 200  # LeRobot's DEFAULT_VIDEO_FILE_SIZE_IN_MB


def video_info(height: int, width: int, fps: int) -> dict[str, Any]:
    """The ``info`` of a video feature in ``meta/info.json``, key for key as LeRobot writes it."""
    return {
        "video.height": height, "video.width": width, "video.codec": "av1", "video.pix_fmt": PIX_FMT,
        "video.fps": fps, "video.channels": 3, "has_audio": False, "video.g": GOP, "video.crf": CRF,
        "video.preset": PRESET, "video.fast_decode": FAST_DECODE, "video.video_backend": "pyav",
        "video.extra_options": {}, "is_depth_map": False,
    }


def codec_options(extra: str = "") -> dict[str, str]:
    """The encoder's options (LeRobot's ``get_codec_options``); ``extra``: more ``svtav1-params``."""
    params = ":".join(p for p in (f"fast-decode={FAST_DECODE}", extra) if p)
    return {"g": str(GOP), "crf": str(CRF), "preset": str(PRESET), "svtav1-params": params}


def rgb_to_yuv420p(frames: np.ndarray) -> np.ndarray:
    """RGB uint8 frames (T, H, W, 3), H a multiple of 4, W even -> planar YUV 4:2:0 (T, H * 3 / 2, W), PyAV's
    ``yuv420p`` array layout: BT.601 limited range in integer arithmetic, chroma of each 2x2 block's mean."""
    t, h, w, _ = frames.shape
    rgb = frames.astype(np.int32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    y = ((66 * r + 129 * g + 25 * b + 128) >> 8) + 16
    blocks = rgb.reshape(t, h // 2, 2, w // 2, 2, 3).sum((2, 4))  # 4 x the block's mean
    r4, g4, b4 = blocks[..., 0], blocks[..., 1], blocks[..., 2]
    u = ((-38 * r4 - 74 * g4 + 112 * b4 + 512) >> 10) + 128
    v = ((112 * r4 - 94 * g4 - 18 * b4 + 512) >> 10) + 128
    chroma = np.concatenate([u.reshape(t, h // 4, w), v.reshape(t, h // 4, w)], axis=1)
    return np.concatenate([y, chroma], axis=1).astype(np.uint8)


@contextmanager
def keeping_scheduling() -> Iterator[None]:
    """Run the encoder and put the calling thread's scheduling back as it was. SVT-AV1 makes the thread that
    starts it real-time (SCHED_FIFO, priority 99) wherever it may, as root; the rest of the process, and every
    process it starts after, would run so (two threads on one core then wait on each other for minutes)."""
    if not hasattr(os, "sched_getscheduler"):  # not Linux: nothing to keep
        yield
        return
    policy, priority = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    try:
        yield
    finally:
        if (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) != (policy, priority):
            os.sched_setscheduler(0, policy, os.sched_param(priority))


class VideoWriter:
    """Episodes' frames appended to ``videos/<key>/chunk-CCC/file-FFF.mp4``, one continuous stream per file."""

    def __init__(self, root: Path, key: str, fps: int, chunks_size: int, size_mb: float = VIDEO_FILE_SIZE_MB,
                 extra_params: str = "") -> None:
        self.root, self.key, self.fps, self.chunks_size = root, key, fps, chunks_size
        self.limit, self.extra_params = size_mb * 1024 * 1024, extra_params
        self.files = 0
        self._container = self._stream = None
        self._frames = self._bytes = 0
        self.location = (0, 0)

    def write(self, yuv: np.ndarray) -> dict[str, Any]:
        """Append one episode's frames (T, H * 3 / 2, W) yuv420p; returns its ``meta/episodes`` video columns."""
        with keeping_scheduling():
            return self._write(yuv)

    def _write(self, yuv: np.ndarray) -> dict[str, Any]:
        import av

        if self._container is not None and self._bytes >= self.limit:
            self.close()
        if self._container is None:
            self._open(yuv.shape[2], yuv.shape[1] * 2 // 3)
        start = self._frames
        for frame in yuv:
            picture = av.VideoFrame.from_ndarray(frame, format=PIX_FMT)
            picture.pts = self._frames
            self._mux(self._stream.encode(picture))
            self._frames += 1
        prefix = f"videos/{self.key}/"
        return {prefix + "chunk_index": self.location[0], prefix + "file_index": self.location[1],
                prefix + "from_timestamp": start / self.fps, prefix + "to_timestamp": self._frames / self.fps}

    def _open(self, width: int, height: int) -> None:
        from fractions import Fraction

        import av

        self.location = divmod(self.files, self.chunks_size)
        path = self.root / VIDEO_PATH.format(video_key=self.key, chunk_index=self.location[0],
                                             file_index=self.location[1])
        path.parent.mkdir(parents=True, exist_ok=True)
        self._container = av.open(str(path), "w", format="mp4")
        self._stream = self._container.add_stream(CODEC, self.fps, options=codec_options(self.extra_params))
        self._stream.pix_fmt, self._stream.width, self._stream.height = PIX_FMT, width, height
        self._stream.codec_context.time_base = Fraction(1, self.fps)
        self._frames = self._bytes = 0
        self.files += 1

    def _mux(self, packets) -> None:
        for packet in packets:
            self._bytes += packet.size
            self._container.mux(packet)

    def close(self) -> None:
        """Flush the encoder and finish the current file."""
        if self._container is not None:
            with keeping_scheduling():
                self._mux(self._stream.encode())
                self._container.close()
            self._container = self._stream = None

    def discard(self) -> None:
        """Close the open file without flushing (its folder is about to be removed)."""
        if self._container is not None:
            try:
                self._container.close()
            except Exception:  # noqa: BLE001 - the failure being handled may be this very file
                pass
            self._container = self._stream = None


def video_files(root: str | Path) -> list[Path]:
    """A dataset's video files, in order."""
    return sorted((Path(root) / "videos").glob("*/chunk-*/file-*.mp4"))


def count_frames(path: Path) -> int:
    """The number of frames of an MP4 file's video stream, from its packets (nothing decoded)."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        return sum(1 for packet in container.demux(stream) if packet.size)


def video_problems(root: Path, info: dict[str, Any], episodes: list[dict[str, Any]]) -> list[str]:
    """What ``pvae validate`` finds wrong with a dataset's videos: for each video feature, every episode's
    file exists, its timestamps follow the previous episode's in that file and span its frames, and each
    file holds as many frames as its episodes. ``episodes``: the ``meta/episodes`` rows, in order.

    The camera's statistics are those of the frames before encoding: the lossy video cannot give them back."""
    out: list[str] = []
    fps = info["fps"]
    for key in (k for k, f in info["features"].items() if f["dtype"] == "video"):
        prefix = f"videos/{key}/"
        held: dict[str, float] = {}  # file -> the end of its last episode, in seconds
        for e in episodes:
            name = info["video_path"].format(video_key=key, chunk_index=e[prefix + "chunk_index"],
                                             file_index=e[prefix + "file_index"])
            start, end = e[prefix + "from_timestamp"], e[prefix + "to_timestamp"]
            if abs(start - held.get(name, 0.0)) > 1e-6 or abs(end - start - e["length"] / fps) > 1e-6:
                out.append(f"meta/episodes: episode {e['episode_index']} {prefix}from/to_timestamp {start}-{end} do "
                           f"not follow the file's previous episode (at {held.get(name, 0.0)}) for its "
                           f"{e['length']} frames")
            held[name] = end
        for name, end in held.items():
            path = root / name
            if not path.is_file():
                out.append(f"{name}: missing (meta/episodes puts episodes of {key} in it)")
                continue
            try:
                frames = count_frames(path)
            except Exception as err:  # noqa: BLE001 - any demuxer failure is a problem to report
                out.append(f"{name}: cannot be read as a video ({err})")
                continue
            if frames != round(end * fps):
                out.append(f"{name}: {frames} frames, meta/episodes puts {round(end * fps)} in it")
    return out

"""Rigid poses as arrays (..., 7) = (x, y, z, qx, qy, qz, qw), vectorised over any leading axes."""

from __future__ import annotations

import numpy as np


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of quaternions (..., 4) in (x, y, z, w) order."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """The inverse rotation of unit quaternions (..., 4)."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors (..., 3) rotated by unit quaternions (..., 4)."""
    u, w = q[..., :3], q[..., 3:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def canonical(poses: np.ndarray) -> np.ndarray:
    """Poses with unit quaternions whose sign makes w >= 0 (q and -q are one rotation)."""
    quats = poses[..., 3:] / np.linalg.norm(poses[..., 3:], axis=-1, keepdims=True)
    quats = np.where(quats[..., 3:] < 0, -quats, quats)
    return np.concatenate([poses[..., :3], quats], axis=-1)


def relative(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    """Pose of ``child`` in the frame of ``parent`` (both given in one common frame)."""
    inverse = quat_conjugate(parent[..., 3:])
    position = rotate(inverse, child[..., :3] - parent[..., :3])
    return canonical(np.concatenate([position, quat_multiply(inverse, child[..., 3:])], axis=-1))


def compose(parent: np.ndarray, local: np.ndarray) -> np.ndarray:
    """The pose ``local`` (given in ``parent``'s frame) in the frame ``parent`` is given in."""
    position = parent[..., :3] + rotate(parent[..., 3:], local[..., :3])
    return canonical(np.concatenate([position, quat_multiply(parent[..., 3:], local[..., 3:])], axis=-1))

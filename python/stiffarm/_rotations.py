"""Quaternion and rotation helpers for calibration (``[w, x, y, z]``, Hamilton product, as
everywhere in the library). Arrays broadcast over leading axes."""

from __future__ import annotations

import numpy as np


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Hamilton product ``a * b``."""
    return np.einsum("...ij,...j->...i", left(a), b)


def conjugate(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def left(q: np.ndarray) -> np.ndarray:
    """``L(q)`` (``(..., 4, 4)``) with ``q * p = L(q) p``."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    rows = [[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def right(q: np.ndarray) -> np.ndarray:
    """``R(q)`` (``(..., 4, 4)``) with ``p * q = R(q) p``."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    rows = [[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]x`` (``(..., 3, 3)``) with ``[v]x u = v x u``."""
    x, y, z = np.moveaxis(np.asarray(v, dtype=float), -1, 0)
    zero = np.zeros_like(x)
    rows = [[zero, -z, y], [z, zero, -x], [-y, x, zero]]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def from_rotation_vector(omega: np.ndarray) -> np.ndarray:
    """The unit quaternion of the rotation ``exp([omega]x)`` (angle ``|omega|`` rad)."""
    omega = np.asarray(omega, dtype=float)
    angle = float(np.linalg.norm(omega))
    if angle < 1e-12:
        return np.array([1.0, *(0.5 * omega)]) / np.sqrt(1.0 + 0.25 * angle**2)
    return np.array([np.cos(angle / 2), *(np.sin(angle / 2) * omega / angle)])


def to_rotation_vector(q: np.ndarray) -> np.ndarray:
    """The rotation vector (rad) of a unit quaternion, angle in ``[0, pi]``."""
    q = np.asarray(q, dtype=float)
    q = q if q[0] >= 0 else -q
    sine = float(np.linalg.norm(q[1:]))
    if sine < 1e-12:
        return 2.0 * q[1:]
    return 2.0 * np.arctan2(sine, q[0]) * q[1:] / sine


def to_matrix(q: np.ndarray) -> np.ndarray:
    """The rotation matrix (``(..., 3, 3)``) of unit quaternions."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def from_matrix(matrix: np.ndarray) -> np.ndarray:
    """The unit quaternion (``w >= 0``) of a rotation matrix (the eigenvector of Bar-Itzhack's
    symmetric 4x4, robust for every angle)."""
    m = np.asarray(matrix, dtype=float)
    k = np.array(
        [
            [m[0, 0] + m[1, 1] + m[2, 2], m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]],
            [m[2, 1] - m[1, 2], m[0, 0] - m[1, 1] - m[2, 2], m[0, 1] + m[1, 0], m[0, 2] + m[2, 0]],
            [m[0, 2] - m[2, 0], m[0, 1] + m[1, 0], m[1, 1] - m[0, 0] - m[2, 2], m[1, 2] + m[2, 1]],
            [m[1, 0] - m[0, 1], m[0, 2] + m[2, 0], m[1, 2] + m[2, 1], m[2, 2] - m[0, 0] - m[1, 1]],
        ]
    )
    q = np.linalg.eigh(k)[1][:, -1]
    return q if q[0] >= 0 else -q


def left_jacobian(omega: np.ndarray) -> np.ndarray:
    """SO(3)'s left Jacobian: ``exp(omega + delta) = exp(J_l(omega) delta) exp(omega)`` to
    first order."""
    omega = np.asarray(omega, dtype=float)
    angle = float(np.linalg.norm(omega))
    w = skew(omega)
    if angle < 1e-6:
        return np.eye(3) + 0.5 * w + w @ w / 6.0
    return (
        np.eye(3)
        + (1 - np.cos(angle)) / angle**2 * w
        + (angle - np.sin(angle)) / angle**3 * (w @ w)
    )


def rotate_by_quaternion(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``d(R(q) v)/dq`` (``(..., 3, 4)``) for the rotation written in the quaternion's
    components, ``R(q) v = (w^2 - |u|^2) v + 2 (u.v) u + 2 w u x v``."""
    q = np.asarray(q, dtype=float)
    v = np.broadcast_to(np.asarray(v, dtype=float), q.shape[:-1] + (3,))
    w, u = q[..., 0], q[..., 1:]
    by_w = 2 * w[..., None] * v + 2 * np.cross(u, v)
    dot = np.einsum("...i,...i->...", u, v)
    by_u = (
        -2 * v[..., :, None] * u[..., None, :]
        + 2 * dot[..., None, None] * np.eye(3)
        + 2 * u[..., :, None] * v[..., None, :]
        - 2 * w[..., None, None] * skew(v)
    )
    return np.concatenate([by_w[..., None], by_u], axis=-1)


def mean(quaternions: np.ndarray) -> np.ndarray:
    """The chordal mean of unit quaternions (sign-blind: the top eigenvector of ``sum q q^T``)."""
    q = np.asarray(quaternions, dtype=float).reshape(-1, 4)
    top = np.linalg.eigh(q.T @ q)[1][:, -1]
    return top if top[0] >= 0 else -top


def agreement(quaternions: np.ndarray) -> float:
    """How well one orientation represents them all (1: all equal, sign-blind): the share of
    ``sum q q^T`` in its top eigenvector, the one :func:`mean` returns."""
    q = np.asarray(quaternions, dtype=float).reshape(-1, 4)
    values = np.linalg.eigvalsh(q.T @ q)
    return float(values[-1] / values.sum())


def kabsch(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The rotation matrix that best maps centred ``source`` points onto centred ``target``."""
    a = source - source.mean(axis=0)
    b = target - target.mean(axis=0)
    u, _, vt = np.linalg.svd(a.T @ b)
    flip = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T)) or 1.0])
    return vt.T @ flip @ u.T


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation angle (rad) from orientation ``a`` to ``b`` (sign-blind)."""
    dot = np.abs(np.einsum("...i,...i->...", a, b))
    dot = dot / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))

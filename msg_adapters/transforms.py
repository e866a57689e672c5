"""
Rigid transforms, quaternions (x, y, z, w) and geometry_msgs poses.

A :class:`Transform` ``T_ab`` maps coordinates in frame b to frame a: ``x_a = R x_b + t``.
The pose of frame b expressed in frame a is exactly that transform (REP 103).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Iterator, Optional, Tuple, Union

from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
from msg_adapters._typing import ArrayLike, FloatArray
from msg_adapters.errors import BAD_QUATERNION, NON_FINITE, RejectedInput, UNKNOWN_FRAME
import numpy as np

#: Largest accepted deviation of |q|^2 from 1 (tf2 uses the same bound).
QUATERNION_TOLERANCE = 1e-2
#: Largest accepted deviation of a rotation matrix from orthonormality (max abs entry of
#: R^T R - I) in :func:`matrix_to_quaternion`.
ROTATION_TOLERANCE = 1e-6


def normalize_quaternion(quaternion: ArrayLike,
                         tolerance: float = QUATERNION_TOLERANCE) -> FloatArray:
    """
    Validate a quaternion and return it at unit length.

    Parameters
    ----------
    quaternion : (4,) float
        Quaternion (x, y, z, w).

    tolerance : float
        Largest accepted ``abs(|q|^2 - 1)``; within it the quaternion is renormalized silently.

    Returns
    -------
    (4,) float, unit quaternion (x, y, z, w)

    Raises
    ------
    RejectedInput
        'non_finite' for NaN or Inf entries, 'bad_quaternion' for a wrong shape or a norm
        outside the tolerance.

    """
    q = np.asarray(quaternion, dtype=np.float64).reshape(-1)
    if q.shape != (4,):
        raise RejectedInput(BAD_QUATERNION, f'quaternion must have 4 components, got {q.size}')
    if not np.all(np.isfinite(q)):
        raise RejectedInput(NON_FINITE, f'quaternion is not finite: {q.tolist()}')
    with np.errstate(over='ignore'):
        norm_squared = float(q @ q)
    if not abs(norm_squared - 1.0) <= tolerance:
        raise RejectedInput(
            BAD_QUATERNION,
            f'quaternion {q.tolist()} has |q|^2 = {norm_squared:g}, not 1 within {tolerance:g}')
    return q / math.sqrt(norm_squared)


def quaternion_to_matrix(quaternion: ArrayLike,
                         tolerance: float = QUATERNION_TOLERANCE) -> FloatArray:
    """
    Return the rotation matrix of a quaternion (x, y, z, w).

    Parameters
    ----------
    quaternion : (4,) float
        Quaternion (x, y, z, w), validated by :func:`normalize_quaternion`.

    tolerance : float
        Largest accepted ``abs(|q|^2 - 1)``; within it the quaternion is renormalized silently.

    Returns
    -------
    (3, 3) float, proper rotation matrix

    Raises
    ------
    RejectedInput
        as :func:`normalize_quaternion`.

    """
    x, y, z, w = normalize_quaternion(quaternion, tolerance)
    return np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ])


def quaternions_to_matrices(quaternions: ArrayLike,
                            tolerance: float = QUATERNION_TOLERANCE) -> FloatArray:
    """
    Vectorized :func:`quaternion_to_matrix`.

    Parameters
    ----------
    quaternions : (n, 4) float
        Quaternions (x, y, z, w), one per row.

    tolerance : float
        Largest accepted ``abs(|q|^2 - 1)``; within it the quaternion is renormalized silently.

    Returns
    -------
    (n, 3, 3) float rotation matrices

    Raises
    ------
    RejectedInput
        'non_finite' or 'bad_quaternion' naming the first offending row.

    """
    q = np.asarray(quaternions, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 4:
        raise RejectedInput(BAD_QUATERNION, f'quaternions must have shape (n, 4), got {q.shape}')
    finite = np.all(np.isfinite(q), axis=1)
    if not np.all(finite):
        row = int(np.argmin(finite))
        raise RejectedInput(NON_FINITE, f'quaternion {row} is not finite: {q[row].tolist()}')
    with np.errstate(over='ignore'):
        norm_squared = np.einsum('ij,ij->i', q, q)
    good = np.abs(norm_squared - 1.0) <= tolerance
    if not np.all(good):
        row = int(np.argmin(good))
        raise RejectedInput(
            BAD_QUATERNION, f'quaternion {row} {q[row].tolist()} has |q|^2 = '
            f'{norm_squared[row]:g}, not 1 within {tolerance:g}')
    q = q / np.sqrt(norm_squared)[:, None]
    x, y, z, w = q.T
    return np.stack([
        np.stack([1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)], -1),
        np.stack([2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)], -1),
        np.stack([2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)], -1),
    ], axis=1)


def matrix_to_quaternion(rotation: ArrayLike) -> FloatArray:
    """
    Return the unit quaternion (x, y, z, w) of a rotation matrix, with w >= 0.

    Parameters
    ----------
    rotation : (3, 3) float
        Proper rotation matrix.

    Returns
    -------
    (4,) float unit quaternion (x, y, z, w), w >= 0

    Raises
    ------
    ValueError
        when the matrix is not finite, not orthonormal within :data:`ROTATION_TOLERANCE` or a
        reflection. This is an output-side check on the caller's data, not a message rejection.

    """
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3):
        raise ValueError(f'rotation must be a finite (3, 3) matrix, got {r.tolist()}')
    return matrices_to_quaternions(r[np.newaxis])[0]


@dataclass(frozen=True, eq=False)
class Transform:
    """
    A rigid transform ``x_a = rotation @ x_b + translation`` (the pose of b in a).

    Unpacks as ``rotation, translation = transform``.

    Parameters
    ----------
    rotation : (3, 3) float
        Proper rotation matrix.
    translation : (3,) float [m]
        Origin of frame b in frame a.

    """

    rotation: FloatArray
    translation: FloatArray

    def __post_init__(self) -> None:
        rotation = np.array(self.rotation, dtype=np.float64)
        translation = np.array(self.translation, dtype=np.float64).reshape(-1)
        if rotation.shape != (3, 3) or translation.shape != (3,):
            raise ValueError(f'Transform needs a (3, 3) rotation and a (3,) translation, got '
                             f'{rotation.shape} and {translation.shape}')
        if not (np.all(np.isfinite(rotation)) and np.all(np.isfinite(translation))):
            raise ValueError('Transform must be finite')
        rotation.setflags(write=False)
        translation.setflags(write=False)
        object.__setattr__(self, 'rotation', rotation)
        object.__setattr__(self, 'translation', translation)

    @classmethod
    def identity(cls) -> 'Transform':
        """Return the identity transform."""
        return cls(np.eye(3), np.zeros(3))

    def __iter__(self) -> Iterator[FloatArray]:
        """Yield rotation then translation, so a Transform unpacks like (R, t)."""
        yield self.rotation
        yield self.translation

    def inverse(self) -> 'Transform':
        """Return ``T_ba`` for ``self = T_ab``."""
        return Transform(self.rotation.T, -(self.rotation.T @ self.translation))

    def __matmul__(self, other: 'Transform') -> 'Transform':
        """Compose ``T_ab @ T_bc = T_ac``."""
        return Transform(self.rotation @ other.rotation,
                         self.rotation @ other.translation + self.translation)

    def apply(self, points: ArrayLike) -> FloatArray:
        """Map points: (3,) or (n, 3) [m] in frame b to frame a."""
        p = np.asarray(points, dtype=np.float64)
        return p @ self.rotation.T + self.translation

    def rotate(self, vectors: ArrayLike) -> FloatArray:
        """Map free vectors (normals, forces, torques): (3,) or (n, 3) from b to a."""
        return np.asarray(vectors, dtype=np.float64) @ self.rotation.T


TransformLike = Union[Transform, Tuple[ArrayLike, ArrayLike]]


def as_transform(value: Optional[TransformLike]) -> Transform:
    """Return a :class:`Transform` from a Transform, an (R, t) pair or None (the identity)."""
    if value is None:
        return Transform.identity()
    if isinstance(value, Transform):
        return value
    rotation, translation = value
    return Transform(np.asarray(rotation, dtype=np.float64),
                     np.asarray(translation, dtype=np.float64))


def pose_to_transform(pose: Pose, tolerance: float = QUATERNION_TOLERANCE) -> Transform:
    """
    Convert a geometry_msgs/Pose to the transform it describes (unpacks as (R, t)).

    Parameters
    ----------
    pose : geometry_msgs/Pose
        Position [m] and orientation quaternion (x, y, z, w).

    tolerance : float
        Largest accepted ``abs(|q|^2 - 1)``; within it the quaternion is renormalized silently.

    Returns
    -------
    Transform, rotation (3, 3) and translation (3,) [m]

    Raises
    ------
    RejectedInput
        'non_finite' for NaN or Inf, 'bad_quaternion' for an unnormalized orientation.

    """
    translation = np.array([pose.position.x, pose.position.y, pose.position.z])
    if not np.all(np.isfinite(translation)):
        raise RejectedInput(NON_FINITE, f'pose position is not finite: {translation.tolist()}')
    o = pose.orientation
    return Transform(quaternion_to_matrix([o.x, o.y, o.z, o.w], tolerance), translation)


def matrices_to_quaternions(rotations: ArrayLike) -> FloatArray:
    """
    Return the unit quaternions (x, y, z, w), w >= 0, of a stack of rotation matrices.

    Shepperd's method, pivoting on the largest of w^2, x^2, y^2, z^2 for conditioning, in
    whole-array operations (:func:`matrix_to_quaternion` is this for one matrix).

    Parameters
    ----------
    rotations : (P, 3, 3) float
        Proper rotation matrices.

    Returns
    -------
    (P, 4) float

    Raises
    ------
    ValueError
        as :func:`matrix_to_quaternion`, naming the first matrix that fails.

    """
    r = np.asarray(rotations, dtype=np.float64)
    if r.ndim != 3 or r.shape[1:] != (3, 3):
        raise ValueError(f'rotations must be a (P, 3, 3) stack, got shape {r.shape}')
    finite = np.all(np.isfinite(r), axis=(1, 2))
    if not np.all(finite):
        bad = int(np.flatnonzero(~finite)[0])
        raise ValueError(f'rotation must be a finite (3, 3) matrix, got {r[bad].tolist()}')
    gram = np.matmul(np.swapaxes(r, 1, 2), r) - np.eye(3)
    proper = ((np.max(np.abs(gram), axis=(1, 2)) <= ROTATION_TOLERANCE)
              & (np.linalg.det(r) > 0.0))
    if not np.all(proper):
        bad = int(np.flatnonzero(~proper)[0])
        raise ValueError(f'rotation is not a proper rotation matrix: {r[bad].tolist()}')
    trace = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    diagonal = np.stack([r[:, 0, 0], r[:, 1, 1], r[:, 2, 2], trace], axis=1)
    pivot = np.argmax(diagonal, axis=1)
    q = np.empty((r.shape[0], 4))
    rows = np.flatnonzero(pivot == 3)
    if rows.size:
        m = r[rows]
        w = 0.5 * np.sqrt(np.maximum(1.0 + trace[rows], 0.0))
        q[rows, 0] = (m[:, 2, 1] - m[:, 1, 2]) / (4.0 * w)
        q[rows, 1] = (m[:, 0, 2] - m[:, 2, 0]) / (4.0 * w)
        q[rows, 2] = (m[:, 1, 0] - m[:, 0, 1]) / (4.0 * w)
        q[rows, 3] = w
    for i in range(3):
        rows = np.flatnonzero(pivot == i)
        if not rows.size:
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        m = r[rows]
        v = 0.5 * np.sqrt(np.maximum(1.0 + m[:, i, i] - m[:, j, j] - m[:, k, k], 0.0))
        q[rows, i] = v
        q[rows, j] = (m[:, j, i] + m[:, i, j]) / (4.0 * v)
        q[rows, k] = (m[:, k, i] + m[:, i, k]) / (4.0 * v)
        q[rows, 3] = (m[:, k, j] - m[:, j, k]) / (4.0 * v)
    q /= np.sqrt(np.einsum('ij,ij->i', q, q))[:, np.newaxis]
    q[q[:, 3] < 0.0] *= -1.0
    return q


def transforms_to_poses(transform: TransformLike, rotations: ArrayLike,
                        translations: ArrayLike) -> list[Pose]:
    """
    Return the poses of ``transform @ (rotations[p], translations[p])``, as geometry_msgs/Pose.

    :func:`transform_to_pose` of each composition, for a whole stack at once.

    Parameters
    ----------
    transform : Transform or (R, t)
        Applied on the left of every pose (``T_header_object``).
    rotations : (P, 3, 3) float
        Proper rotation matrices of the poses.
    translations : (P, 3) float [m]
        Their origins.

    Raises
    ------
    ValueError
        for a non-finite translation or a rotation that is not a proper rotation matrix.

    """
    left = as_transform(transform)
    r = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
    t = np.asarray(translations, dtype=np.float64).reshape(-1, 3)
    if r.shape[0] != t.shape[0]:
        raise ValueError(f'{r.shape[0]} rotations for {t.shape[0]} translations')
    moved = t @ left.rotation.T + left.translation
    if not np.all(np.isfinite(moved)):
        raise ValueError('Transform must be finite')
    quaternions = matrices_to_quaternions(np.matmul(left.rotation, r)).tolist()
    positions = moved.tolist()
    return [Pose(position=Point(x=p[0], y=p[1], z=p[2]),
                 orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))
            for p, q in zip(positions, quaternions)]


def transform_to_pose(transform: TransformLike) -> Pose:
    """
    Convert a Transform or an (R, t) pair to a geometry_msgs/Pose (quaternion w >= 0).

    Parameters
    ----------
    transform : Transform or (R, t)
        Rotation (3, 3) and translation (3,) [m].

    Raises
    ------
    ValueError
        for a non-finite translation or a rotation that is not a proper rotation matrix.

    """
    rotation, translation = as_transform(transform)
    return transforms_to_poses(None, rotation[np.newaxis], translation[np.newaxis])[0]


def pose_stamped_to_transform(msg: PoseStamped, world_frame: str,
                              tolerance: float = QUATERNION_TOLERANCE) -> Transform:
    """
    Return the object transform ``T_world_object`` from an object pose message.

    Parameters
    ----------
    msg : geometry_msgs/PoseStamped
        Pose of the object frame in ``world_frame``.
    world_frame : str
        The only accepted ``header.frame_id``.
    tolerance : float
        Quaternion tolerance, as :func:`normalize_quaternion`.

    Returns
    -------
    Transform mapping object-frame coordinates to world-frame coordinates

    Raises
    ------
    RejectedInput
        'unknown_frame' when the header names another frame; as :func:`pose_to_transform`.

    """
    if msg.header.frame_id != world_frame:
        raise RejectedInput(UNKNOWN_FRAME, f'object pose is in frame {msg.header.frame_id!r}, '
                            f'expected world_frame {world_frame!r}')
    return pose_to_transform(msg.pose, tolerance)

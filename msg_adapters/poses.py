"""
Contact candidates as geometry_msgs/PoseArray, and contacts back to PoseArray.

A candidate pose is a contact frame: its position is the contact point, its z axis the inward
normal and its x axis the first tangent t1 (the core's conventions).
"""

from __future__ import annotations

from typing import Optional, Sequence, Union

from geometry_msgs.msg import Pose, PoseArray
from grasp_planner.core import Contact, ContactModel
from msg_adapters._typing import FloatArray
from msg_adapters.errors import NON_FINITE, RejectedInput, TOO_MANY_POINTS
from msg_adapters.frames import (
    check_contact_parameters,
    check_max_points,
    contacts_from_arrays,
    DEFAULT_MAX_POINTS,
    to_object_frame,
)
from msg_adapters.transforms import (
    as_transform,
    QUATERNION_TOLERANCE,
    quaternions_to_matrices,
    TransformLike,
    transforms_to_poses,
)
import numpy as np
from std_msgs.msg import Header


def poses_to_arrays(poses: Sequence[Pose], max_points: int = DEFAULT_MAX_POINTS,
                    tolerance: float = QUATERNION_TOLERANCE) -> tuple[FloatArray, FloatArray]:
    """
    Return positions and rotation matrices of a sequence of poses.

    Parameters
    ----------
    poses : sequence of geometry_msgs/Pose
        For example ``PoseArray.poses``.
    max_points : int
        Largest accepted number of poses.
    tolerance : float
        Quaternion tolerance on ``abs(|q|^2 - 1)``.

    Returns
    -------
    positions : (n, 3) float [m]
    rotations : (n, 3, 3) float, columns the frame's x, y, z axes

    Raises
    ------
    RejectedInput
        'too_many_points', 'non_finite', 'bad_quaternion'.

    """
    check_max_points(max_points)
    if len(poses) > max_points:
        raise RejectedInput(TOO_MANY_POINTS, f'{len(poses)} poses exceed max_points {max_points}')
    values = np.array([(p.position.x, p.position.y, p.position.z, p.orientation.x,
                        p.orientation.y, p.orientation.z, p.orientation.w) for p in poses],
                      dtype=np.float64).reshape(-1, 7)
    positions = values[:, :3]
    finite = np.all(np.isfinite(positions), axis=1)
    if not np.all(finite):
        row = int(np.argmin(finite))
        raise RejectedInput(NON_FINITE, f'pose {row} position is not finite: '
                            f'{positions[row].tolist()}')
    return positions, quaternions_to_matrices(values[:, 3:], tolerance)


def pose_array_to_contacts(msg: PoseArray, *, world_frame: str, object_frame: str,
                           object_transform: Optional[TransformLike],
                           friction: float = 0.5,
                           model: Union[ContactModel, str] = ContactModel.HARD_FINGER,
                           torsional_friction: float = 0.0,
                           max_points: int = DEFAULT_MAX_POINTS,
                           tolerance: float = QUATERNION_TOLERANCE) -> list[Contact]:
    """
    Convert candidate contact frames to contacts in the object frame.

    Parameters
    ----------
    msg : geometry_msgs/PoseArray
        Candidate contact frames in ``world_frame`` or ``object_frame`` per its header.

    world_frame, object_frame, object_transform, friction, model, torsional_friction
        Where the message and the object are, as :func:`msg_adapters.frames.to_object_frame`
        takes them, and the parameters of every Contact, as
        :func:`msg_adapters.frames.contacts_from_arrays` takes them.

    max_points, tolerance
        How the poses are read, as :func:`poses_to_arrays` takes them.

    Returns
    -------
    list of Contact in the object frame, in message order (normal = pose z axis, tangent = pose
    x axis)

    Raises
    ------
    RejectedInput
        'unknown_frame', 'no_object_pose', 'too_many_points', 'non_finite', 'bad_quaternion',
        'invalid_contact'.
    InvalidInputError
        for bad contact parameters or max_points (a caller error, not a message rejection).

    """
    contact_model = check_contact_parameters(friction, model, torsional_friction)
    to_object = to_object_frame(msg.header.frame_id, world_frame=world_frame,
                                object_frame=object_frame, object_transform=object_transform)
    positions, rotations = poses_to_arrays(msg.poses, max_points, tolerance)
    with np.errstate(over='ignore', invalid='ignore'):
        positions = to_object.apply(positions)
    rotations = np.einsum('ij,njk->nik', to_object.rotation, rotations)
    return contacts_from_arrays(positions, rotations[:, :, 2], rotations[:, :, 0], friction,
                                contact_model, torsional_friction)


def contacts_to_pose_array(contacts: Sequence[Contact], header: Header,
                           object_transform: Optional[TransformLike] = None) -> PoseArray:
    """
    Convert contacts to their contact frames as a PoseArray.

    Parameters
    ----------
    contacts : sequence of Contact
        3D contacts in the object frame.

    header : std_msgs/Header
        Header of the message; its frame_id names the output frame.
    object_transform : Transform or (R, t) or None
        ``T_header_object`` applied to every frame (``T_world_object`` for a world-frame
        header); None keeps the object frame.

    Returns
    -------
    geometry_msgs/PoseArray, one pose per contact (z = inward normal, x = t1)

    Raises
    ------
    ValueError
        for planar contacts.

    """
    if any(contact.dim != 3 for contact in contacts):
        raise ValueError('only 3D contacts have a contact frame pose')
    msg = PoseArray(header=header)
    if contacts:
        msg.poses = transforms_to_poses(
            as_transform(object_transform), np.array([c.rotation for c in contacts]),
            np.array([c.position for c in contacts]))
    return msg

"""
The grasp frame: one pose per grasp, for ``~/ranked_grasps`` and for controllers.

Conventions of the core are in :mod:`grasp_planner.core`; positions here are in the object
frame and the returned frame is expressed in it (``x_object = R x_grasp + origin``).

The grasp frame of a grasp with contacts ``p_0 .. p_{k-1}``:

- **origin**: the centroid of the contact points, ``mean_i p_i``.
- **one contact**: the contact frame itself (x = t1, z = inward normal), at the contact.
- **two contacts** (a parallel-jaw grasp): x is the closing direction, the unit vector from
  contact 0 to contact 1 (if the two points coincide, contact 0's inward normal). z is the
  object-frame axis least aligned with x, made orthogonal to x (Gram-Schmidt) and kept on the
  positive side of that axis; ties between axes go to z, then y, then x. So a horizontal
  closing direction on an upright object gets z along the object's +z, and
  ``|x . e| <= 1/sqrt(3)`` for the chosen axis e keeps the projection well conditioned.
  y = z x x completes a right-handed frame.
- **three or more contacts**: z is the unit normal of the contacts' least-squares plane (the
  right singular vector of the centred points with the smallest singular value), oriented by
  the right-hand rule with the contact order: ``z . sum_i (p_i - o) x (p_{i+1} - o) > 0``
  (cyclic), i.e. the contacts run counter-clockwise seen from +z. x points from the origin
  toward the first contact's projection onto that plane (the next contact's when the first
  projects onto the origin); y = z x x. If the signed area vanishes (an order that folds back
  on itself), z is oriented toward the positive side of its largest-magnitude component.
  Collinear contacts (no unique plane) get the two-contact frame of their two extreme points
  along the line, taken in contact order, with the origin still at the centroid.

The frame depends only on the contact positions, their order and (for one contact or a
coincident pair) the normal. With three or more contacts it moves rigidly with the contacts;
the two-contact z refers to the object-frame axes, which is why grasp frames are built in the
object frame and then carried to the world with the object pose.
"""

from __future__ import annotations

from grasp_planner.core._typing import FloatArray
from grasp_planner.core.contact import cross3, Grasp
from grasp_planner.core.errors import InvalidInputError
import numpy as np

#: Relative tolerance (to the grasp's size) below which lengths, areas and singular values
#: count as zero.
RELATIVE_TOLERANCE = 1e-9


def _unit(vector: FloatArray) -> FloatArray:
    return np.asarray(vector / np.linalg.norm(vector), dtype=np.float64)


def _frame_from_x_z(x_axis: FloatArray, z_axis: FloatArray) -> FloatArray:
    y_axis = cross3(z_axis, x_axis)
    return np.column_stack([x_axis, y_axis, z_axis])


def closing_frame(x_axis: FloatArray) -> FloatArray:
    """
    Return the two-contact grasp rotation for a unit closing direction x.

    Parameters
    ----------
    x_axis : (3,) float
        Unit closing direction in the object frame.

    Returns
    -------
    (3, 3) float rotation with columns x, y, z (see the module docstring for the choice of z)

    """
    magnitudes = np.abs(x_axis)
    # argmin over the reversed axes (z, y, x) so ties go to z first.
    axis = 2 - int(np.argmin(magnitudes[::-1]))
    reference = np.zeros(3)
    reference[axis] = 1.0
    z_axis = _unit(reference - float(reference @ x_axis) * x_axis)
    return _frame_from_x_z(x_axis, z_axis)


def _pair_frame(first: FloatArray, second: FloatArray, fallback: FloatArray,
                tolerance: float) -> FloatArray:
    closing = second - first
    if np.linalg.norm(closing) <= tolerance:
        return closing_frame(_unit(fallback))
    return closing_frame(_unit(closing))


def grasp_frame(grasp: Grasp) -> tuple[FloatArray, FloatArray]:
    """
    Return the grasp frame of a 3D grasp, in the object frame.

    Parameters
    ----------
    grasp : Grasp
        Grasp of 3D contacts; the contact order matters (see the module docstring).

    Returns
    -------
    rotation : (3, 3) float, proper rotation whose columns are the grasp frame's x, y, z axes
    origin : (3,) float [m], the centroid of the contact points

    Raises
    ------
    InvalidInputError
        for a planar grasp.

    """
    if grasp.dim != 3:
        raise InvalidInputError('grasp_frame needs 3D contacts, got a planar grasp')
    positions = grasp.positions
    origin = positions.mean(axis=0)
    centred = positions - origin
    size = max(float(np.max(np.linalg.norm(centred, axis=1))), 1e-300)
    tolerance = RELATIVE_TOLERANCE * max(size, 1.0)
    count = grasp.num_contacts
    if count == 1:
        return np.array(grasp.contacts[0].rotation), origin
    if count == 2:
        return _pair_frame(positions[0], positions[1], grasp.contacts[0].normal,
                           tolerance), origin
    _, singular, right = np.linalg.svd(centred)
    if singular[1] <= RELATIVE_TOLERANCE * max(singular[0], 1e-300) or size <= tolerance:
        along = centred @ right[0]
        low, high = sorted((int(np.argmin(along)), int(np.argmax(along))))
        return _pair_frame(positions[low], positions[high], grasp.contacts[0].normal,
                           tolerance), origin
    normal = right[2]
    following = np.roll(centred, -1, axis=0)
    # np.cross of the rows, bit for bit, without its per-call axis handling (most of the cost).
    area = np.sum(np.array([cross3(a, b) for a, b in zip(centred, following)]), axis=0)
    signed = float(area @ normal)
    if abs(signed) > RELATIVE_TOLERANCE * size * size:
        z_axis = normal if signed > 0.0 else -normal
    else:
        z_axis = normal if normal[int(np.argmax(np.abs(normal)))] > 0.0 else -normal
    projections = centred - np.outer(centred @ z_axis, z_axis)
    lengths = np.linalg.norm(projections, axis=1)
    first = int(np.argmax(lengths > RELATIVE_TOLERANCE * size))
    x_axis = _unit(projections[first])
    return _frame_from_x_z(x_axis, z_axis), origin

"""
Friction cones, primitive wrenches and the grasp map (sections 5.1.2-5.1.3).

Everything here is in the object frame; conventions are in :mod:`grasp_planner.core`.
"""

from __future__ import annotations

from typing import Optional, Sequence

from grasp_planner.core._typing import FloatArray, IntArray
from grasp_planner.core.contact import Contact, Grasp
from grasp_planner.core.contact_models import ContactModel, model_of
from grasp_planner.core.contact_models.hard_finger import edge_trig
from grasp_planner.core.errors import InvalidInputError
import numpy as np


def check_cone_edges(cone_edges: int) -> int:
    """Validate the number m of edges of a linearized friction cone (3D needs m >= 3)."""
    valid = (isinstance(cone_edges, (int, np.integer)) and not isinstance(cone_edges, bool)
             and cone_edges >= 3)
    if not valid:
        raise InvalidInputError(f'cone_edges must be an integer >= 3, got {cone_edges!r}')
    return int(cone_edges)


def cross2(a: FloatArray, b: FloatArray) -> FloatArray:
    """Planar cross product a_x b_y - a_y b_x, broadcast over leading axes."""
    return np.asarray(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], dtype=np.float64)


def skew(vector: FloatArray) -> FloatArray:
    """Return the (3, 3) cross-product matrix S of a vector: S @ b == cross(vector, b)."""
    x, y, z = vector
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def cone_edge_forces(contact: Contact, cone_edges: int = 8) -> FloatArray:
    """
    Primitive forces of a contact's linearized friction cone, in the object frame.

    Each has unit normal component: f_j = n + mu (cos theta_j t1 + sin theta_j t2). A
    frictionless contact has the single force n; a planar contact with friction the two exact
    edges n +- mu t with t = rot90(n).

    Returns
    -------
    (m_i, dim) float, m_i = 1 (frictionless), 2 (planar with friction) or m (3D)

    """
    return model_of(contact).edge_forces(contact, cone_edges)


def contact_primitive_wrenches(contact: Contact, center_of_mass: FloatArray,
                               cone_edges: int = 8, torque_scale: float = 1.0) -> FloatArray:
    """
    Primitive wrenches w_ij = [f_ij; lambda (d_i x f_ij)] of one contact (eq. 5.1).

    A soft finger contributes each edge twice, with torque parts
    lambda (d_i x f_ij +- gamma_i n_i).

    Returns
    -------
    (m_i, n) float, n = 6 in 3D or 3 in the plane; m_i doubles for a soft finger

    """
    forces = cone_edge_forces(contact, cone_edges)
    lever = contact.position - np.asarray(center_of_mass, dtype=np.float64)
    if contact.dim == 2:
        torques = torque_scale * cross2(lever[np.newaxis, :], forces)
    else:
        torques = scaled_torques(lever, forces, torque_scale)
    return model_of(contact).primitive_wrenches(contact, forces, torques, torque_scale)


def scaled_torques(lever: FloatArray, forces: FloatArray, scale: float) -> FloatArray:
    """
    Return ``scale * (lever x forces)`` in 3D; ``lever`` (..., 3) broadcasts over the forces.

    Written out as ``np.cross`` computes it (the same products and differences, so the same
    bits for any batch shape) without its axis handling, which costs more than the arithmetic
    for a few edges.
    """
    x, y, z = lever[..., 0], lever[..., 1], lever[..., 2]
    return scale * np.stack([y * forces[..., 2] - z * forces[..., 1],
                             z * forces[..., 0] - x * forces[..., 2],
                             x * forces[..., 1] - y * forces[..., 0]], axis=-1)


def hard_finger_edges(normals: FloatArray, first_tangents: FloatArray,
                      second_tangents: FloatArray, friction: FloatArray,
                      cone_edges: int) -> FloatArray:
    """
    Return the edges ``n + mu (cos theta_j t1 + sin theta_j t2)`` of 3D hard-finger cones.

    ``normals``, ``first_tangents``, ``second_tangents`` (..., 3) and ``friction`` (...) per
    contact, any batch shape; the result is (..., m, 3), the hard finger's ``edge_forces``
    contact by contact bit for bit (elementwise arithmetic in the same order).
    """
    cos, sin = edge_trig(cone_edges)
    return (normals[..., np.newaxis, :] + friction[..., np.newaxis, np.newaxis]
            * (cos * first_tangents[..., np.newaxis, :]
               + sin * second_tangents[..., np.newaxis, :]))


def primitive_wrenches(grasp: Grasp, cone_edges: int = 8,
                       torque_scale: Optional[float] = None) -> tuple[FloatArray, IntArray]:
    """
    All primitive wrenches of a grasp, the points whose convex hull is the wrench hull.

    Parameters
    ----------
    grasp
        The grasp.
    cone_edges : int
        m, the edges per linearized cone (3D).
    torque_scale
        Lambda [1/m]; defaults to ``grasp.torque_scale``.

    Returns
    -------
    wrenches : (N, n) float, stacked per contact in contact order
    owner : (N,) int, index of the contact each wrench belongs to

    """
    scale = grasp.torque_scale if torque_scale is None else float(torque_scale)
    assert grasp.center_of_mass is not None
    if all(c.model is ContactModel.HARD_FINGER and c.dim == 3 for c in grasp.contacts):
        return _hard_finger_wrenches(grasp, check_cone_edges(cone_edges), scale)
    blocks = [contact_primitive_wrenches(c, grasp.center_of_mass, cone_edges, scale)
              for c in grasp.contacts]
    owner = np.repeat(np.arange(len(blocks)), [len(b) for b in blocks])
    return np.vstack(blocks), owner


def _hard_finger_wrenches(grasp: Grasp, cone_edges: int,
                          scale: float) -> tuple[FloatArray, IntArray]:
    """
    Primitive wrenches of a grasp of 3D hard fingers, every contact at once.

    The same products and sums, in the same order, as the hard finger's ``edge_forces`` and
    :func:`contact_primitive_wrenches` contact by contact, so the same bits; without their
    per-contact array calls, which cost more than the arithmetic here.
    """
    contacts = grasp.contacts
    assert grasp.center_of_mass is not None
    forces = hard_finger_edges(np.array([c.normal for c in contacts]),
                               np.array([c.rotation[:, 0] for c in contacts]),
                               np.array([c.rotation[:, 1] for c in contacts]),
                               np.array([c.friction for c in contacts], dtype=np.float64),
                               cone_edges)
    lever = (np.array([c.position for c in contacts])
             - np.asarray(grasp.center_of_mass, dtype=np.float64))
    torques = scaled_torques(lever[:, np.newaxis, :], forces, scale)
    wrenches = np.concatenate([forces, torques], axis=-1).reshape(-1, 6)
    return wrenches, np.repeat(np.arange(len(contacts)), cone_edges)


def wrench_basis(contact: Contact, center_of_mass: FloatArray) -> FloatArray:
    """
    Wrench basis G_i mapping contact-frame force variables to the object wrench.

    Physical torques (no torque scale), as force optimization needs. The variables are
    ``[fz]`` (frictionless), ``[fx, fy, fz]`` (hard finger; planar ``[ft, fn]``) and
    ``[fx, fy, fz, tau_n]`` (soft finger), with x = t1, y = t2, z = inward normal.

    Returns
    -------
    (n, c_i) float

    """
    lever = contact.position - np.asarray(center_of_mass, dtype=np.float64)
    model = model_of(contact)
    directions = model.force_directions(contact)
    if contact.dim == 2:
        torque_row = cross2(lever[np.newaxis, :], directions.T)
        return np.vstack([directions, torque_row[np.newaxis, :]])
    basis = np.vstack([directions, skew(lever) @ directions])
    torsion = model.torsion_column(contact)
    if torsion is not None:
        basis = np.hstack([basis, torsion[:, np.newaxis]])
    return np.asarray(basis, dtype=np.float64)


def grasp_map(grasp: Grasp) -> FloatArray:
    """
    Grasp map G = [G_1 ... G_k] of eq. 5.2, physical torques.

    Returns
    -------
    (n, sum c_i) float

    """
    assert grasp.center_of_mass is not None
    return np.hstack([wrench_basis(c, grasp.center_of_mass) for c in grasp.contacts])


def contact_force_slices(contacts: Sequence[Contact]) -> list[slice]:
    """Slices of each contact's variables in the stacked force vector of :func:`grasp_map`."""
    slices = []
    start = 0
    for contact in contacts:
        slices.append(slice(start, start + contact.force_dim))
        start += contact.force_dim
    return slices

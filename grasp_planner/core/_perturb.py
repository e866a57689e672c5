"""
The draws of :func:`grasp_planner.core.robust.perturbed_grasps`, as arrays and as grasps.

The draw order and the formulas are those of the robust module's docstring. Both the
per-sample loop of ``perturbed_grasps`` and the batched closure of
:mod:`grasp_planner.core._robust_fast` build on :func:`perturbed_arrays`; this module does not
load numba.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, TYPE_CHECKING

from grasp_planner.core._typing import BoolArray, FloatArray
from grasp_planner.core.contact import Contact, Grasp, MAX_COORDINATE, rot90, ZERO_LENGTH
from grasp_planner.core.contact_models import ContactModel, model_of
from grasp_planner.core.wrench import cross2, hard_finger_edges, scaled_torques
import numpy as np

if TYPE_CHECKING:
    from grasp_planner.core.robust import Uncertainty


def rotation_matrices(rotation_vectors: FloatArray) -> FloatArray:
    """
    Rotation matrices exp([r]x) of rotation vectors (Rodrigues), vectorized.

    Parameters
    ----------
    rotation_vectors : (S, 3) or (S, 1) float
        Axis times angle [rad]; or planar angles [rad].

    Returns
    -------
    (S, 3, 3) or (S, 2, 2) float
        Rotation matrices.

    """
    vectors = np.asarray(rotation_vectors, dtype=np.float64)
    if vectors.shape[1] == 1:
        cos, sin = np.cos(vectors[:, 0]), np.sin(vectors[:, 0])
        return np.stack([np.stack([cos, -sin], axis=-1), np.stack([sin, cos], axis=-1)], axis=1)
    angle = np.linalg.norm(vectors, axis=1)
    safe = np.where(angle > 0.0, angle, 1.0)
    axis = vectors / safe[:, None]
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    zero = np.zeros_like(x)
    cross = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1),
                      np.stack([-y, x, zero], -1)], axis=1)
    sin = np.sin(angle)[:, None, None]
    versine = (1.0 - np.cos(angle))[:, None, None]
    return np.asarray(np.eye(3) + sin * cross + versine * (cross @ cross), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class PerturbedArrays:
    """
    S perturbed copies of a k-contact grasp as arrays, in draw order.

    Attributes
    ----------
    positions : (S, k, d) float, contact points [m]
    normals : (S, k, d) float, unit inward normals
    tangents : (S, k, 3) float, unit first tangents t1 (3D); None in the plane
    friction : (S, k) float, Coulomb coefficients >= 0

    """

    positions: FloatArray
    normals: FloatArray
    tangents: FloatArray | None
    friction: FloatArray


def perturbed_arrays(grasp: Grasp, uncertainty: 'Uncertainty', count: int,
                     seed: int) -> PerturbedArrays:
    """Draw the perturbed contacts as arrays (validated ``count`` and ``seed``)."""
    rng = np.random.default_rng(seed)
    k, dim = grasp.num_contacts, grasp.dim
    position_noise = rng.standard_normal((count, k, dim)) * uncertainty.position_std
    normal_noise = rng.standard_normal((count, k, dim - 1)) * uncertainty.normal_std
    friction_noise = rng.standard_normal((count, k)) * uncertainty.friction_std
    rotation_noise = rng.standard_normal((count, 3 if dim == 3 else 1)) \
        * uncertainty.pose_rotation_std
    translation_noise = rng.standard_normal((count, dim)) * uncertainty.pose_translation_std

    rotations = np.stack([c.rotation for c in grasp.contacts])
    tangents = rotations[:, :, :dim - 1]
    moved_normals = grasp.normals[None] + np.einsum('kdt,skt->skd', tangents, normal_noise)
    moved_normals /= np.linalg.norm(moved_normals, axis=-1, keepdims=True)
    assert grasp.center_of_mass is not None
    center = grasp.center_of_mass
    pose = rotation_matrices(rotation_noise)
    local = grasp.positions[None] + position_noise - center
    positions = np.einsum('sij,skj->ski', pose, local) + center + translation_noise[:, None, :]
    normals_out = np.einsum('sij,skj->ski', pose, moved_normals)
    friction = np.maximum(
        0.0, np.array([c.friction for c in grasp.contacts])[None] + friction_noise)
    tangents_out = None
    if dim == 3:
        first = rotations[:, :, 0]
        carried = first[None] - np.sum(first[None] * moved_normals, axis=-1,
                                       keepdims=True) * moved_normals
        carried /= np.linalg.norm(carried, axis=-1, keepdims=True)
        tangents_out = np.einsum('sij,skj->ski', pose, carried)
    return PerturbedArrays(positions, normals_out, tangents_out, friction)


def sample_grasp(grasp: Grasp, draws: PerturbedArrays, index: int) -> Grasp:
    """Build sample ``index`` as a Grasp, as ``perturbed_grasps`` builds it."""
    contacts = []
    for i, nominal in enumerate(grasp.contacts):
        mu = float(draws.friction[index, i])
        # Without friction the model may have a simpler cone (a hard finger's is the
        # frictionless one): say so, rather than hand qhull m identical edges.
        model = model_of(nominal).without_friction() if mu == 0.0 else nominal.model
        contacts.append(Contact(
            draws.positions[index, i], draws.normals[index, i], mu, model,
            nominal.torsional_friction,
            None if draws.tangents is None else draws.tangents[index, i]))
    return Grasp(tuple(contacts), grasp.center_of_mass, grasp.torque_scale)


def hard_finger_sample_wrenches(grasp: Grasp, draws: PerturbedArrays,
                                cone_edges: int) -> list[Optional[FloatArray]]:
    """
    Primitive wrenches of every sample of a grasp of hard fingers, without building grasps.

    Entry ``s`` is ``primitive_wrenches(sample_grasp(grasp, draws, s), cone_edges)[0]`` bit
    for bit: the normal (and in 3D the tangent) is normalized and projected as
    :class:`Contact` does it, with the same calls on each contact's vectors (the norms and dot
    products are reductions, whose rounding may depend on how they are batched), and the edges
    and torques are the elementwise products and sums of ``primitive_wrenches`` (which do
    not), for all samples at once; a contact whose friction was clipped to 0 is frictionless in
    the sample, one wrench (its normal). Entry ``s`` is None where :class:`Contact` would
    refuse the sample (a vector out of range): the caller builds it with ``sample_grasp``,
    which raises as before.

    Parameters
    ----------
    grasp : Grasp
        The nominal grasp; every contact a hard finger (3D or planar).
    draws : PerturbedArrays
        Its draws (:func:`perturbed_arrays`).
    cone_edges : int
        m, validated (planar cones have their two exact edges).

    Returns
    -------
    list of (N_s, n) float or None, one per sample

    """
    assert all(c.model is ContactModel.HARD_FINGER for c in grasp.contacts)
    assert grasp.center_of_mass is not None
    planar = grasp.dim == 2
    assert planar or draws.tangents is not None
    positions = draws.positions
    ready = (np.all(np.isfinite(positions), axis=(1, 2))
             & np.all(np.abs(positions) <= MAX_COORDINATE, axis=(1, 2))
             & np.all(np.isfinite(draws.normals), axis=(1, 2))
             & np.all(np.isfinite(draws.friction), axis=1))
    if not planar:
        assert draws.tangents is not None
        ready &= np.all(np.isfinite(draws.tangents), axis=(1, 2))
    normals, tangents = _contact_frames(draws, ready)
    lever = positions - np.asarray(grasp.center_of_mass, dtype=np.float64)
    scale = grasp.torque_scale
    if planar:
        mu = draws.friction[..., np.newaxis]
        forces = np.stack([normals + mu * tangents, normals - mu * tangents],
                          axis=-2)                                      # (S, k, 2, 2)
    else:
        forces = hard_finger_edges(normals, tangents, np.cross(normals, tangents),
                                   draws.friction, cone_edges)          # (S, k, m, 3)
    blocks = np.concatenate(
        [forces, _torques(lever[:, :, np.newaxis, :], forces, scale)], axis=-1)
    clipped = draws.friction == 0.0
    count, k = draws.friction.shape
    rows: list[Optional[FloatArray]] = [None] * count
    whole = blocks.reshape(count, -1, blocks.shape[-1])
    for s in np.flatnonzero(ready):
        if not clipped[s].any():
            rows[s] = whole[s]
            continue
        # The frictionless contact's one wrench: its normal, with the same torque products.
        rows[s] = np.concatenate([
            np.concatenate([normals[s, i], _torques(lever[s, i], normals[s, i], scale)])
            [np.newaxis, :] if clipped[s, i] else blocks[s, i] for i in range(k)])
    return rows


def _contact_frames(draws: PerturbedArrays, ready: BoolArray) -> tuple[FloatArray, FloatArray]:
    """
    Return unit normals and first tangents of the ready samples' contacts, as Contact has them.

    Planar: the tangent is the normal turned by +90 degrees. A sample Contact would refuse
    (a zero normal, a tangent along the normal) is marked not ready in ``ready``.
    """
    count, k, dim = draws.normals.shape
    normals = np.zeros((count, k, dim))
    tangents = np.zeros((count, k, dim))
    for s in np.flatnonzero(ready):
        for i in range(k):
            normal = np.array(draws.normals[s, i])
            length = float(np.linalg.norm(normal))
            if length < ZERO_LENGTH:
                ready[s] = False
                break
            normal /= length
            normals[s, i] = normal
            if dim == 2:
                tangents[s, i] = rot90(normal)
                continue
            assert draws.tangents is not None
            given = np.array(draws.tangents[s, i])
            projected = given - float(given @ normal) * normal
            norm = float(np.linalg.norm(projected))
            if norm < 1e-9 * max(1.0, float(np.linalg.norm(given))):
                ready[s] = False
                break
            tangents[s, i] = projected / norm
    return normals, tangents


def _torques(lever: FloatArray, forces: FloatArray, scale: float) -> FloatArray:
    """
    Scaled torques of forces about the centre of mass, as ``primitive_wrenches`` has them.

    3D: (..., 3), :func:`scaled_torques`; planar: (..., 1), ``scale * cross2(lever, f)``.
    """
    if forces.shape[-1] == 3:
        return scaled_torques(lever, forces, scale)
    return (scale * cross2(lever, forces))[..., np.newaxis]

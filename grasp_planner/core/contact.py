"""
Contacts and grasps: the values every other core module works on.

Conventions are stated once in :mod:`grasp_planner.core` (and docs/core.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence, Union

from grasp_planner.core._checks import check_choice, check_number
from grasp_planner.core._typing import ArrayLike, FloatArray
from grasp_planner.core.contact_models import ContactModel, model_of
from grasp_planner.core.errors import InvalidInputError
import numpy as np

#: Vectors shorter than this are treated as zero (normals, tangents).
ZERO_LENGTH = 1e-12
#: Largest accepted |coordinate| of a contact position or centre of mass [m], the bound of
#: mesh vertices (grasp_planner.core.mesh.MAX_COORDINATE): lever arms, wrenches and distances
#: beyond it lose meaning, and their squares overflow from about 1e154 m on.
MAX_COORDINATE = 1.0e4


def _frozen_vector(value: ArrayLike, name: str, sizes: Sequence[int] = (2, 3),
                   limit: Optional[float] = None) -> FloatArray:
    try:
        array = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as error:
        raise InvalidInputError(f'{name} must be a numeric vector: {error}') from error
    if array.shape[0] not in sizes:
        raise InvalidInputError(
            f'{name} must have {" or ".join(map(str, sizes))} components, got {array.shape[0]}')
    # Array methods rather than numpy's functions: the same values without their dispatch
    # (a Contact is built per candidate and per plan).
    if not np.isfinite(array).all():
        raise InvalidInputError(f'{name} must be finite, got {array.tolist()}')
    if limit is not None and float(np.abs(array).max()) > limit:
        raise InvalidInputError(f'{name} must have coordinates within +-{limit:g} m, got '
                                f'{array.tolist()}')
    array.setflags(write=False)
    return array


def cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    """
    Return the cross product of two 3-vectors: ``np.cross(a, b)``, bit for bit.

    The same products and differences as numpy's, without its axis handling, which costs
    more than the arithmetic for a single pair of vectors.
    """
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def default_tangent(normal: FloatArray) -> FloatArray:
    """
    Return the deterministic first tangent t1 for a unit 3D normal.

    The world axis least aligned with the normal is projected onto the tangent plane, so the
    result is well conditioned for every normal and depends on the normal alone.
    """
    axis = np.zeros(3)
    axis[int(np.argmin(np.abs(normal)))] = 1.0
    tangent = axis - float(axis @ normal) * normal
    return np.asarray(tangent / np.linalg.norm(tangent), dtype=np.float64)


def rot90(vector: FloatArray) -> FloatArray:
    """Rotate a planar vector by +90 degrees: (x, y) -> (-y, x)."""
    return np.array([-vector[1], vector[0]], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class Contact:
    """
    A point contact on the object, in the object frame.

    Parameters
    ----------
    position : (3,) or (2,) float
        Contact point [m], each coordinate within +-:data:`MAX_COORDINATE`.
    normal : (3,) or (2,) float
        Direction INTO the object; normalized on entry.
    friction
        Coulomb coefficient mu >= 0 (unused by a frictionless contact).
    model
        A :class:`ContactModel` or its string value.
    torsional_friction : float
        Gamma >= 0 [m], the torsion limit |tau_n| <= gamma f_z (soft finger only).
    tangent : (3,) float, optional
        First tangent t1, projected orthogonal to the normal; 3D only (a planar contact
        accepts only its own, rot90 of the normal, so that it can be rebuilt from its fields).

    Raises
    ------
    InvalidInputError
        (a ValueError) naming the field, for non-finite or malformed vectors, a position
        beyond :data:`MAX_COORDINATE`, a zero normal, negative coefficients, an unknown model,
        a soft finger in 2D or a tangent in 2D.

    """

    position: FloatArray
    normal: FloatArray
    friction: float = 0.5
    model: ContactModel = ContactModel.HARD_FINGER
    torsional_friction: float = 0.0
    tangent: Optional[FloatArray] = None
    rotation: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        position = _frozen_vector(self.position, 'position', limit=MAX_COORDINATE)
        normal = np.array(_frozen_vector(self.normal, 'normal'))
        if normal.shape != position.shape:
            raise InvalidInputError(
                f'normal has {normal.shape[0]} components but position has {position.shape[0]}')
        length = math.sqrt(float(normal.dot(normal)))  # np.linalg.norm, bit for bit
        if length < ZERO_LENGTH:
            raise InvalidInputError('normal must be non-zero')
        normal /= length
        normal.setflags(write=False)
        model = check_choice(ContactModel, self.model, 'model')
        friction = check_number(self.friction, 'friction')
        torsional_friction = check_number(self.torsional_friction, 'torsional_friction')
        dim = position.shape[0]
        if dim == 2:
            if not model_of(model).planar:
                raise InvalidInputError(f'model {model.value} is not defined for planar contacts')
            tangent = rot90(normal)
            # A planar contact's tangent is rot90 of its normal: given back (as
            # dataclasses.replace does with the computed field) it is accepted, any other not.
            if self.tangent is not None:
                given = _frozen_vector(self.tangent, 'tangent', sizes=(2,))
                if float(np.max(np.abs(given - tangent))) > 1e-12:
                    raise InvalidInputError('tangent is only accepted for 3D contacts (a planar '
                                            "contact's tangent is its normal rotated by 90 "
                                            'degrees)')
            rotation = np.column_stack([tangent, normal])
        else:
            if self.tangent is None:
                tangent = default_tangent(normal)
            else:
                given = _frozen_vector(self.tangent, 'tangent', sizes=(3,))
                projected = given - float(given @ normal) * normal
                norm = math.sqrt(float(projected.dot(projected)))
                if norm < 1e-9 * max(1.0, math.sqrt(float(given.dot(given)))):
                    raise InvalidInputError('tangent must not be parallel to the normal')
                tangent = projected / norm
            rotation = np.column_stack([tangent, cross3(normal, tangent), normal])
        tangent.setflags(write=False)
        rotation.setflags(write=False)
        for name, value in (('position', position), ('normal', normal), ('friction', friction),
                            ('model', model), ('torsional_friction', torsional_friction),
                            ('tangent', tangent), ('rotation', rotation)):
            object.__setattr__(self, name, value)

    @property
    def dim(self) -> int:
        """Spatial dimension: 3, or 2 for planar grasps."""
        return int(self.position.shape[0])

    @property
    def force_dim(self) -> int:
        """Number of contact-frame force variables (columns of this contact's G_i)."""
        return model_of(self.model).force_dim(self.dim)

    def moved(self, rotation: ArrayLike, translation: ArrayLike) -> 'Contact':
        """Return this contact after the rigid motion x -> R x + t (tangent carried along)."""
        rot = np.asarray(rotation, dtype=np.float64)
        shift = np.asarray(translation, dtype=np.float64)
        return Contact(rot @ self.position + shift, rot @ self.normal, self.friction,
                       self.model, self.torsional_friction,
                       None if self.dim == 2 else rot @ self.tangent)


@dataclass(frozen=True, eq=False)
class Grasp:
    """
    A set of contacts on one object, with the centre of mass and the torque scale.

    Parameters
    ----------
    contacts : sequence of :class:`Contact`
        All of the same dimension.
    center_of_mass : (dim,) float [m]
        Defaults to the object-frame origin; coordinates within +-:data:`MAX_COORDINATE`.
    torque_scale : float
        Lambda > 0 [1/m], multiplies torques in the quality metrics only.

    """

    contacts: tuple[Contact, ...]
    center_of_mass: Optional[FloatArray] = None
    torque_scale: float = 1.0

    def __post_init__(self) -> None:
        contacts = tuple(self.contacts)
        if not contacts:
            raise InvalidInputError('contacts must hold at least one Contact')
        for index, contact in enumerate(contacts):
            if not isinstance(contact, Contact):
                raise InvalidInputError(
                    f'contacts[{index}] must be a Contact, got {type(contact).__name__}')
        dims = {contact.dim for contact in contacts}
        if len(dims) != 1:
            raise InvalidInputError('contacts must all be 2D or all 3D')
        dim = dims.pop()
        if self.center_of_mass is None:
            center = np.zeros(dim)
            center.setflags(write=False)
        else:
            center = _frozen_vector(self.center_of_mass, 'center_of_mass', sizes=(dim,),
                                    limit=MAX_COORDINATE)
        scale = check_number(self.torque_scale, 'torque_scale', low_open=True)
        object.__setattr__(self, 'contacts', contacts)
        object.__setattr__(self, 'center_of_mass', center)
        object.__setattr__(self, 'torque_scale', scale)

    @property
    def dim(self) -> int:
        """Spatial dimension (3 or 2)."""
        return self.contacts[0].dim

    @property
    def wrench_dim(self) -> int:
        """Dimension n of the wrench space: 6 in 3D, 3 in the plane."""
        return 6 if self.dim == 3 else 3

    @property
    def num_contacts(self) -> int:
        """Number of contacts k."""
        return len(self.contacts)

    @property
    def positions(self) -> FloatArray:
        """(k, dim) contact points [m]."""
        return np.array([c.position for c in self.contacts])

    @property
    def normals(self) -> FloatArray:
        """(k, dim) unit inward normals."""
        return np.array([c.normal for c in self.contacts])

    @property
    def lever_arms(self) -> FloatArray:
        """(k, dim) vectors d_i = p_i - c from the centre of mass to each contact [m]."""
        return self.positions - self.center_of_mass

    def moved(self, rotation: ArrayLike, translation: ArrayLike) -> 'Grasp':
        """Return the grasp after moving contacts and centre of mass by x -> R x + t."""
        rot = np.asarray(rotation, dtype=np.float64)
        shift = np.asarray(translation, dtype=np.float64)
        assert self.center_of_mass is not None
        return Grasp([c.moved(rot, shift) for c in self.contacts],
                     rot @ self.center_of_mass + shift, self.torque_scale)


def line_contact(end_a: ArrayLike, end_b: ArrayLike, normal: ArrayLike,
                 friction: float = 0.5,
                 model: Union[ContactModel, str] = ContactModel.HARD_FINGER,
                 torsional_friction: float = 0.0,
                 tangent: Optional[ArrayLike] = None) -> tuple[Contact, Contact]:
    """
    Represent a line contact by point contacts at its two end points (section 5.1.1).

    Parameters
    ----------
    end_a : (3,) or (2,) float
        First end point of the contact segment [m].
    end_b : (3,) or (2,) float
        Second end point [m].
    normal
        Inward normal shared by the segment.
    friction
        Coulomb coefficient of both contacts.
    model
        Contact model of both contacts.
    torsional_friction
        Gamma [m] of both contacts (soft finger).
    tangent
        Optional first tangent of both contacts (3D).

    Raises
    ------
    InvalidInputError
        when the end points coincide.

    """
    first = _frozen_vector(end_a, 'end_a')
    second = _frozen_vector(end_b, 'end_b', sizes=(first.shape[0],))
    if np.linalg.norm(second - first) < ZERO_LENGTH:
        raise InvalidInputError('end_a and end_b must differ for a line contact')
    tangent_array = None if tangent is None else np.asarray(tangent, dtype=np.float64)
    return (Contact(first, normal, friction, model, torsional_friction, tangent_array),
            Contact(second, normal, friction, model, torsional_friction, tangent_array))


def _hull_indices_2d(points: FloatArray) -> list[int]:
    """
    Return the indices of the convex hull vertices of planar points, counter-clockwise.

    Andrew's monotone chain; collinear points are dropped, so a segment gives its ends.
    """
    order = sorted(range(len(points)), key=lambda i: (points[i, 0], points[i, 1]))
    if len(order) <= 2:
        return order

    def turn(o: int, a: int, b: int) -> float:
        oa = points[a] - points[o]
        ob = points[b] - points[o]
        return float(oa[0] * ob[1] - oa[1] * ob[0])

    tolerance = 1e-12 * max(1.0, float(np.ptp(points, axis=0).max()) ** 2)
    lower: list[int] = []
    for index in order:
        while len(lower) >= 2 and turn(lower[-2], lower[-1], index) <= tolerance:
            lower.pop()
        lower.append(index)
    upper: list[int] = []
    for index in reversed(order):
        while len(upper) >= 2 and turn(upper[-2], upper[-1], index) <= tolerance:
            upper.pop()
        upper.append(index)
    return lower[:-1] + upper[:-1]


def patch_contact(vertices: ArrayLike, normal: ArrayLike, friction: float = 0.5,
                  model: Union[ContactModel, str] = ContactModel.HARD_FINGER,
                  torsional_friction: float = 0.0,
                  tangent: Optional[ArrayLike] = None) -> list[Contact]:
    """
    Represent a plane (patch) contact by point contacts at its convex hull's vertices.

    A distribution of normal force over the patch equals a weighted sum of point forces at
    the vertices of the patch's convex hull (section 5.1.1). Vertices are projected onto the
    plane orthogonal to the normal to find the hull; the contacts keep the given positions.

    Parameters
    ----------
    vertices : (p, 3) or (p, 2) float
        Points of the contact area [m], p >= 2.
    normal, friction, model, torsional_friction, tangent
        Shared by every contact of the patch, as for :func:`line_contact`.

    Raises
    ------
    InvalidInputError
        for fewer than two distinct vertices or non-finite values.

    """
    try:
        points = np.array(vertices, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InvalidInputError(f'vertices must be numeric: {error}') from error
    if points.ndim != 2 or points.shape[1] not in (2, 3) or points.shape[0] < 2:
        raise InvalidInputError(f'vertices must have shape (p, 2) or (p, 3), p >= 2, '
                                f'got {points.shape}')
    if not np.all(np.isfinite(points)):
        raise InvalidInputError('vertices must be finite')
    unit = _frozen_vector(normal, 'normal', sizes=(points.shape[1],))
    if np.linalg.norm(unit) < ZERO_LENGTH:
        raise InvalidInputError('normal must be non-zero')
    unit = unit / np.linalg.norm(unit)
    if points.shape[1] == 3:
        t1 = default_tangent(unit)
        t2 = np.cross(unit, t1)
        planar = points @ np.column_stack([t1, t2])
        keep = _hull_indices_2d(planar)
    else:
        along = points @ rot90(unit)
        keep = sorted({int(np.argmin(along)), int(np.argmax(along))})
    if len(keep) < 2 or np.ptp(points[keep], axis=0).max() < ZERO_LENGTH:
        raise InvalidInputError('vertices must contain at least two distinct points')
    tangent_array = None if tangent is None else np.asarray(tangent, dtype=np.float64)
    return [Contact(points[i], unit, friction, model, torsional_friction, tangent_array)
            for i in keep]

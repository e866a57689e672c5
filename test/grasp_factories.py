"""Named fixture factories for core tests: grasps whose properties are known by hand."""

from typing import Union

import numpy as np

from grasp_planner.core import Contact, ContactModel, Grasp


def antipodal_pair(friction: float = 0.5, half_width: float = 0.05,
                   model: Union[ContactModel, str] = ContactModel.HARD_FINGER,
                   torsional_friction: float = 0.0) -> Grasp:
    """Two contacts on the x axis at +-half_width pressing toward each other, com at origin."""
    return Grasp([
        Contact([half_width, 0.0, 0.0], [-1.0, 0.0, 0.0], friction, model, torsional_friction),
        Contact([-half_width, 0.0, 0.0], [1.0, 0.0, 0.0], friction, model, torsional_friction),
    ])


def tripod(friction: float = 0.5, radius: float = 0.05,
           model: Union[ContactModel, str] = ContactModel.HARD_FINGER,
           torsional_friction: float = 0.0) -> Grasp:
    """Three contacts 120 degrees apart on a circle in the xy plane, normals to the centre."""
    angles = 2.0 * np.pi * np.arange(3) / 3.0
    contacts = []
    for angle in angles:
        outward = np.array([np.cos(angle), np.sin(angle), 0.0])
        contacts.append(Contact(radius * outward, -outward, friction, model, torsional_friction,
                                tangent=[0.0, 0.0, 1.0]))
    return Grasp(contacts)


def cube_faces(half_size: float = 0.05, friction: float = 0.0,
               model: Union[ContactModel, str] = ContactModel.FRICTIONLESS,
               count: int = 6) -> Grasp:
    """Frictionless contacts at the centres of the first `count` faces of a cube."""
    axes = [np.array(v, dtype=float) for v in
            ([1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1])]
    contacts = [Contact(half_size * a, -a, friction, model) for a in axes[:count]]
    return Grasp(contacts)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix (QR of a Gaussian matrix, sign-fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def planar_pair(friction: float, half_width: float = 1.0, offset: float = 0.0) -> Grasp:
    """Two planar frictional contacts on the x axis facing each other.

    The second contact is shifted by `offset` along y, so the segment between the contacts
    leaves the cones once atan(|offset| / (2 half_width)) exceeds atan(friction).
    """
    return Grasp([
        Contact([half_width, 0.0], [-1.0, 0.0], friction),
        Contact([-half_width, offset], [1.0, 0.0], friction),
    ])

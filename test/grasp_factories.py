"""Named fixture factories for core tests: grasps whose properties are known by hand."""

from typing import Union

from grasp_planner.core import Contact, ContactModel, Grasp
import numpy as np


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
    """Draw a uniformly random rotation matrix (QR of a Gaussian matrix, sign-fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def planar_pair(friction: float, half_width: float = 1.0, offset: float = 0.0) -> Grasp:
    """
    Two planar frictional contacts on the x axis facing each other.

    The second contact is shifted by `offset` along y, so the segment between the contacts
    leaves the cones once atan(|offset| / (2 half_width)) exceeds atan(friction).
    """
    return Grasp([
        Contact([half_width, 0.0], [-1.0, 0.0], friction),
        Contact([-half_width, offset], [1.0, 0.0], friction),
    ])


def planar_frictionless_four(offset: float = 0.5, half_width: float = 1.0) -> Grasp:
    """
    Four frictionless contacts on the faces of a square: a minimal planar force closure.

    The x-face contacts sit at y = +offset (left, pushing +x) and y = -offset (right, pushing
    -x), the y-face contacts at x = -offset (top, pushing -y) and x = +offset (bottom, pushing
    +y). With h = half_width their wrenches ``[fx, fy, tz]`` are (1, 0, -offset),
    (-1, 0, -offset), (0, -1, offset), (0, 1, offset): the combination (1, 1, 1, 1) sums to
    zero and any three are independent, so Theorem 5.2.3 holds with N = n + 1 = 4.
    """
    h = half_width
    return Grasp([
        Contact([-h, offset], [1.0, 0.0], model=ContactModel.FRICTIONLESS),
        Contact([h, -offset], [-1.0, 0.0], model=ContactModel.FRICTIONLESS),
        Contact([-offset, h], [0.0, -1.0], model=ContactModel.FRICTIONLESS),
        Contact([offset, -h], [0.0, 1.0], model=ContactModel.FRICTIONLESS),
    ])


#: Positive weights of the seven frictionless wrenches of :func:`seven_frictionless` that sum
#: to zero (derived by hand in its docstring).
SEVEN_FRICTIONLESS_WEIGHTS = (2.0, 1.0, 2.0, 1.0, 2.0, 1.0, float(np.sqrt(3.0)))


def seven_frictionless() -> Grasp:
    """
    Seven frictionless contacts on a cube [-1, 1]^3 with its (+,+,+) corner chamfered.

    Wrenches ``[f; p x f]`` (com at the origin):

    - A (-1, 0, 1/4), n = +x: (1, 0, 0, 0, 1/4, 0)
    - B (1, 0, 1/2), n = -x: (-1, 0, 0, 0, -1/2, 0)
    - C (1/4, -1, 0), n = +y: (0, 1, 0, 0, 0, 1/4)
    - D (1/2, 1, 0), n = -y: (0, -1, 0, 0, 0, -1/2)
    - E (0, 1/4, -1), n = +z: (0, 0, 1, 1/4, 0, 0)
    - F (0, 1/2, 1), n = -z: (0, 0, -1, -1/2, 0, 0)
    - G (2/3, 2/3, 2/3) on the chamfer x + y + z = 2, n = -(1, 1, 1)/sqrt(3): zero torque.

    The pairs (A, B), (C, D), (E, F) each span a plane (fx, ty), (fy, tz), (fz, tx)
    (determinant -1/4), so A..F have rank 6, and
    ``2 A + B + 2 C + D + 2 E + F + sqrt(3) G = 0``: force closure with 7 = n + 1 wrenches.
    """
    frictionless = ContactModel.FRICTIONLESS
    corner = np.full(3, 2.0 / 3.0)
    return Grasp([
        Contact([-1.0, 0.0, 0.25], [1.0, 0.0, 0.0], model=frictionless),
        Contact([1.0, 0.0, 0.5], [-1.0, 0.0, 0.0], model=frictionless),
        Contact([0.25, -1.0, 0.0], [0.0, 1.0, 0.0], model=frictionless),
        Contact([0.5, 1.0, 0.0], [0.0, -1.0, 0.0], model=frictionless),
        Contact([0.0, 0.25, -1.0], [0.0, 0.0, 1.0], model=frictionless),
        Contact([0.0, 0.5, 1.0], [0.0, 0.0, -1.0], model=frictionless),
        Contact(corner, -corner, model=frictionless),
    ])


def planar_triangle(friction: float = 0.3, radius: float = 1.0) -> Grasp:
    """Three planar contacts 120 degrees apart on a circle, normals to the centre."""
    contacts = []
    for angle in 2.0 * np.pi * np.arange(3) / 3.0 + np.pi / 2.0:
        outward = np.array([np.cos(angle), np.sin(angle)])
        contacts.append(Contact(radius * outward, -outward, friction))
    return Grasp(contacts)


def random_grasp(rng: np.random.Generator, num_contacts: int = 3, dim: int = 3,
                 model: Union[ContactModel, str] = ContactModel.HARD_FINGER,
                 friction: float = 0.5, torsional_friction: float = 0.0,
                 tilt: float = 0.6, torque_scale: float = 1.0) -> Grasp:
    """
    Contacts at random points of the unit sphere (circle), normals roughly inward.

    Each normal is the inward radial direction tilted by a random vector of norm up to
    ``tilt`` (rad, approximately); the centre of mass is a random point within 0.2 of the
    origin. Closure and non-closure grasps both occur for moderate friction.
    """
    contacts = []
    for _ in range(num_contacts):
        outward = rng.normal(size=dim)
        outward /= np.linalg.norm(outward)
        normal = -outward + tilt * rng.uniform(-1.0, 1.0) * _unit_orthogonal(rng, outward)
        contacts.append(Contact(outward, normal, friction, model, torsional_friction))
    center = 0.2 * rng.uniform(-1.0, 1.0, size=dim) / np.sqrt(dim)
    return Grasp(contacts, center, torque_scale)


def _unit_orthogonal(rng: np.random.Generator, vector: np.ndarray) -> np.ndarray:
    other = rng.normal(size=vector.shape[0])
    other -= float(other @ vector) * vector
    return other / np.linalg.norm(other)


def planar_rotation(angle: float) -> np.ndarray:
    """Return the 2x2 rotation matrix by angle [rad]."""
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


def ring_candidates(count: int = 7, friction: float = 0.5, radius: float = 0.05,
                    jitter: float = 0.0, seed: int = 0) -> list:
    """
    Return candidate contacts on a circle in the xy plane, normals to the centre, tangent z.

    The angles are 2 pi i / count, each moved by up to ``jitter`` rad (seeded).
    """
    rng = np.random.default_rng(seed)
    angles = 2.0 * np.pi * np.arange(count) / count + jitter * rng.uniform(-1, 1, count)
    contacts = []
    for angle in angles:
        outward = np.array([np.cos(angle), np.sin(angle), 0.0])
        contacts.append(Contact(radius * outward, -outward, friction, tangent=[0.0, 0.0, 1.0]))
    return contacts

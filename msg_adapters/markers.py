"""
RViz view of ranked grasps: visualization_msgs/MarkerArray.

Every array begins with a DELETEALL marker so markers of an earlier, longer ranking vanish.
Namespaces: 'contacts' (one SPHERE_LIST per grasp), 'cones' (one TRIANGLE_LIST friction cone
per contact, apex at the contact, opening outward along -n; a LINE_LIST segment for a
frictionless contact), 'forces' (ARROWs of the best grasp's contact forces, ending at the
contact), 'labels' (TEXT_VIEW_FACING rank and score). Colours run from green (best) to red
(worst).
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from grasp_planner.core.contact_models import model_of
from msg_adapters._typing import ArrayLike, FloatArray
from msg_adapters.transforms import as_transform, TransformLike
import numpy as np
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

MARKER_NAMESPACES = ('contacts', 'cones', 'forces', 'labels')


def rank_color(rank: int, count: int, alpha: float = 1.0) -> ColorRGBA:
    """Return the colour of ``rank`` (0 = best) among ``count``: green to red, linearly."""
    fraction = rank / (count - 1) if count > 1 else 0.0
    return ColorRGBA(r=float(fraction), g=float(1.0 - fraction), b=0.0, a=float(alpha))


def _points(array: FloatArray) -> list[Point]:
    # tolist() gives the same Python floats as float() of each element, at a fraction of the
    # cost of iterating numpy rows (a MarkerArray of ten grasps has about 2,000 points).
    rows = np.asarray(array, dtype=np.float64).reshape(-1, 3).tolist()
    return [Point(x=x, y=y, z=z) for x, y, z in rows]


def _marker(header: Header, namespace: str, marker_id: int, marker_type: int,
            scale: tuple[float, float, float], color: ColorRGBA) -> Marker:
    return Marker(header=header, ns=namespace, id=marker_id, type=marker_type,
                  action=Marker.ADD, pose=Pose(orientation=Quaternion(w=1.0)),
                  scale=Vector3(x=scale[0], y=scale[1], z=scale[2]), color=color)


def cone_triangles(apex: FloatArray, rotation: FloatArray, friction: float, length: float,
                   segments: int) -> FloatArray:
    """
    Return the triangles of a friction cone drawn outside the object.

    Parameters
    ----------
    apex : (3,) float [m]
        Contact point.
    rotation : (3, 3) float
        Contact frame, columns t1, t2, n.
    friction : float
        mu; the cone's half-angle is atan(mu).
    length : float [m]
        Cone height along -n.
    segments : int
        Number of side facets (>= 3).

    Returns
    -------
    (6 * segments, 3) float: side and base triangles, three vertices each

    """
    vertices = _cone_vertices(np.asarray(apex, dtype=np.float64).reshape(1, 3),
                              np.asarray(rotation, dtype=np.float64).reshape(1, 3, 3),
                              np.array([friction], dtype=np.float64), length, segments)
    return vertices[0][_cone_order(segments)]


def _cone_vertices(apexes: FloatArray, rotations: FloatArray, frictions: FloatArray,
                   length: float, segments: int) -> FloatArray:
    """
    Return the distinct vertices of :func:`cone_triangles` for many cones at once.

    Per cone (row): the apex, the ``segments`` ring points at angles ``2 pi j / segments``
    (radius mu times the length, around the base centre, in the t1-t2 plane), the base centre
    ``apex - length n``. :func:`_cone_order` lists the triangles' vertices among them.

    Returns
    -------
    (C, segments + 2, 3) float

    """
    theta = 2.0 * np.pi * np.arange(segments) / segments
    t1, t2, normal = rotations[:, :, 0], rotations[:, :, 1], rotations[:, :, 2]
    centers = apexes - length * normal
    ring = (centers[:, None, :] + (frictions * length)[:, None, None]
            * (np.cos(theta)[None, :, None] * t1[:, None, :]
               + np.sin(theta)[None, :, None] * t2[:, None, :]))
    return np.concatenate([apexes[:, None, :], ring, centers[:, None, :]], axis=1)


def _cone_order(segments: int) -> list[int]:
    """Return the indices into a cone's distinct vertices of its triangles' vertices, in order."""
    ring = np.arange(segments)
    following = np.roll(ring, -1)
    return np.concatenate([
        np.column_stack([np.zeros(segments, dtype=np.intp), 1 + ring, 1 + following]),
        np.column_stack([np.full(segments, segments + 1), 1 + following, 1 + ring]),
    ]).reshape(-1).tolist()


def grasp_markers(grasps: Sequence[Any], header: Header, *,
                  object_transform: Optional[TransformLike] = None,
                  contact_forces: Optional[ArrayLike] = None,
                  contact_radius: float = 0.005, cone_length: float = 0.03,
                  cone_segments: int = 12, force_scale: float = 0.01,
                  text_height: float = 0.02) -> MarkerArray:
    """
    Build the RViz view of a ranking.

    Parameters
    ----------
    grasps : sequence of RankedGrasp
        Each with ``.grasp.contacts`` and ``.score``, best first.
    header : std_msgs/Header
        Header of every marker; its frame_id names the frame the markers are drawn in.
    object_transform : Transform or (R, t) or None
        ``T_header_object``; None draws in the object frame.
    contact_forces : (fingers, 3) float [N] or None
        Forces of the best grasp in the header's frame (the force columns of
        ``~/contact_wrenches``), drawn as arrows ending at the contacts.
    contact_radius : float [m]
        Sphere radius; arrows are half as thick.
    cone_length : float [m]
        Friction cone height; its radius is mu times that.
    cone_segments : int
        Side facets per cone.
    force_scale : float [m/N]
        Arrow length per newton.
    text_height : float [m]
        Label height.

    Returns
    -------
    MarkerArray: DELETEALL first, then the namespaces of :data:`MARKER_NAMESPACES`

    """
    transform = as_transform(object_transform)
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    count = len(grasps)
    diameter = 2.0 * contact_radius
    cone_id = 0
    # Every cone's vertices in one computation, then one Point message per distinct vertex
    # (a cone's triangles share them: the list repeats the same messages).
    every = [c for ranked in grasps for c in getattr(ranked, 'grasp', ranked).contacts]
    rotations = np.array([transform.rotation @ c.rotation for c in every]).reshape(-1, 3, 3)
    frictions = np.array([model_of(c).cone_friction(c) for c in every], dtype=np.float64)
    apexes = transform.apply(np.array([c.position for c in every]).reshape(-1, 3))
    vertices = _points(_cone_vertices(apexes, rotations, frictions, cone_length,
                                      cone_segments))
    order = _cone_order(cone_segments)
    stride = cone_segments + 2
    for rank, ranked in enumerate(grasps):
        contacts = getattr(ranked, 'grasp', ranked).contacts
        color = rank_color(rank, count)
        positions = apexes[cone_id:cone_id + len(contacts)]
        spheres = _marker(header, 'contacts', rank, Marker.SPHERE_LIST,
                          (diameter, diameter, diameter), color)
        spheres.points = _points(positions)
        markers.append(spheres)
        translucent = rank_color(rank, count, alpha=0.4)
        for position in positions:
            rotation = rotations[cone_id]
            friction = frictions[cone_id]
            if friction > 0.0:
                cone = _marker(header, 'cones', cone_id, Marker.TRIANGLE_LIST,
                               (1.0, 1.0, 1.0), translucent)
                first = cone_id * stride
                cone.points = [vertices[first + i] for i in order]
            else:
                cone = _marker(header, 'cones', cone_id, Marker.LINE_LIST,
                               (0.5 * contact_radius, 0.0, 0.0), translucent)
                cone.points = _points(np.array([position,
                                                position - cone_length * rotation[:, 2]]))
            markers.append(cone)
            cone_id += 1
        label = _marker(header, 'labels', rank, Marker.TEXT_VIEW_FACING,
                        (0.0, 0.0, text_height), color)
        top = positions.mean(axis=0) + np.array([0.0, 0.0, cone_length + text_height])
        label.pose.position = Point(x=float(top[0]), y=float(top[1]), z=float(top[2]))
        label.text = f'#{rank + 1} {float(ranked.score):.3g}'
        markers.append(label)
    if contact_forces is not None and count:
        contacts = getattr(grasps[0], 'grasp', grasps[0]).contacts
        forces = np.asarray(contact_forces, dtype=np.float64).reshape(-1, 3)
        if forces.shape[0] != len(contacts):
            raise ValueError(f'{forces.shape[0]} contact forces for {len(contacts)} contacts')
        ends = transform.apply(np.array([c.position for c in contacts]).reshape(-1, 3))
        for index, (force, end) in enumerate(zip(forces, ends)):
            arrow = _marker(header, 'forces', index, Marker.ARROW,
                            (0.5 * contact_radius, contact_radius, 0.0), rank_color(0, count))
            arrow.points = _points(np.array([end - force_scale * force, end]))
            markers.append(arrow)
    return MarkerArray(markers=markers)

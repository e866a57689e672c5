"""
Object meshes as shape_msgs/Mesh: vertex and face arrays for the core's object models.

A shape_msgs/Mesh has no header: its vertices are taken to be in the object frame [m]. The
parser only checks sizes, finiteness and indices; the solid's validity (closed, consistently
wound, non-zero volume) is :func:`grasp_planner.core.mesh.object_model_from_arrays`' job.
"""

from __future__ import annotations

from geometry_msgs.msg import Point
from grasp_planner.core.mesh import DEFAULT_MAX_FACES
from msg_adapters._typing import FloatArray
from msg_adapters.errors import INVALID_MESH, NON_FINITE, RejectedInput, TOO_MANY_POINTS
from msg_adapters.frames import check_max_points
import numpy as np
import numpy.typing as npt
from shape_msgs.msg import Mesh, MeshTriangle


def mesh_to_arrays(msg: Mesh, max_faces: int = DEFAULT_MAX_FACES
                   ) -> tuple[FloatArray, npt.NDArray[np.intp]]:
    """
    Return the vertices and triangles of a shape_msgs/Mesh.

    Parameters
    ----------
    msg : shape_msgs/Mesh
        Triangles (vertex index triples) and vertices [m], object frame.
    max_faces : int
        Largest accepted number of triangles; at most ``3 * max_faces`` vertices are accepted
        (a triangle soup has three per triangle), so the work is bounded before any copy.

    Returns
    -------
    vertices : (V, 3) float [m]
    faces : (F, 3) int, indices into vertices

    Raises
    ------
    RejectedInput
        'too_many_points' beyond the bounds, 'non_finite' for a NaN or Inf vertex,
        'invalid_mesh' for no triangles or an index out of range.

    """
    check_max_points(max_faces)
    faces_count, vertex_count = len(msg.triangles), len(msg.vertices)
    if faces_count > max_faces:
        raise RejectedInput(TOO_MANY_POINTS, f'{faces_count} triangles exceed max_faces '
                            f'{max_faces}')
    if vertex_count > 3 * max_faces:
        raise RejectedInput(TOO_MANY_POINTS, f'{vertex_count} vertices exceed 3 x max_faces '
                            f'= {3 * max_faces}')
    if faces_count == 0:
        raise RejectedInput(INVALID_MESH, 'the mesh has no triangles')
    vertices = np.array([(p.x, p.y, p.z) for p in msg.vertices],
                        dtype=np.float64).reshape(-1, 3)
    faces = np.array([t.vertex_indices for t in msg.triangles], dtype=np.int64).reshape(-1, 3)
    finite = np.all(np.isfinite(vertices), axis=1)
    if not np.all(finite):
        row = int(np.argmin(finite))
        raise RejectedInput(NON_FINITE, f'vertex {row} is not finite: {vertices[row].tolist()}')
    if faces.min() < 0 or faces.max() >= vertex_count:
        raise RejectedInput(INVALID_MESH, f'triangle vertex indices must lie in [0, '
                            f'{vertex_count - 1}], got [{faces.min()}, {faces.max()}]')
    return vertices, faces.astype(np.intp)


def arrays_to_mesh(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> Mesh:
    """
    Build a shape_msgs/Mesh from (V, 3) vertices [m] and (F, 3) vertex index triples.

    Raises
    ------
    ValueError
        for wrong shapes, non-finite vertices or indices out of range.

    """
    points = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    triples = np.asarray(faces).reshape(-1, 3)
    if not np.all(np.isfinite(points)):
        raise ValueError('mesh vertices must be finite')
    if triples.size and (triples.min() < 0 or triples.max() >= points.shape[0]):
        raise ValueError('mesh face indices out of range')
    return Mesh(triangles=[MeshTriangle(vertex_indices=[int(i) for i in t]) for t in triples],
                vertices=[Point(x=float(x), y=float(y), z=float(z)) for x, y, z in points])

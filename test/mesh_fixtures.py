"""Object meshes for the node and planner tests: a box with its centre away from the origin."""

import numpy as np
import trimesh

#: Box edge lengths [m] and the centre of the box in its object frame [m].
BOX_EXTENTS = (0.06, 0.05, 0.10)
BOX_CENTER = (0.01, -0.02, 0.05)


def box_arrays(extents=BOX_EXTENTS, center=BOX_CENTER):
    """Return (vertices (8, 3), faces (12, 3)) of a closed, outward-wound box."""
    box = trimesh.creation.box(extents=extents)
    return np.asarray(box.vertices) + np.asarray(center), np.asarray(box.faces)


def write_box_stl(path, extents=BOX_EXTENTS, center=BOX_CENTER):
    """Write the box as a binary STL at path; return the path as a str."""
    vertices, faces = box_arrays(extents, center)
    trimesh.Trimesh(vertices, faces, process=False).export(str(path))
    return str(path)


def box_volume(extents=BOX_EXTENTS):
    """Return the box volume [m^3]."""
    return float(np.prod(extents))

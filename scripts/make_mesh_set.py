#!/usr/bin/env python3
"""
Make the small mesh set of the grasp database tests and example: primitives and perturbed shapes.

Nine watertight, consistently wound binary STL files with outward normals, in meters, each
under 30 KB, written to ``test/data/meshes/`` (the object id of a mesh is its file stem):

- ``box``: a 60 x 40 x 30 mm box, centred on the origin;
- ``cylinder``: radius 25 mm, height 80 mm, 24 sections, axis z;
- ``sphere``: radius 35 mm, an icosphere of 320 triangles;
- ``capsule``: radius 20 mm, 60 mm between the hemisphere centres, axis z;
- ``cone``: base radius 30 mm, height 70 mm, 24 sections, base at z = 0;
- ``perturbed_box_0``, ``perturbed_box_1``: convex hulls of 120 points drawn uniformly on the
  faces of a box (about 70 x 45 x 35 mm, randomly scaled) and moved by Gaussian noise of 2 mm;
- ``perturbed_ellipsoid_0``, ``perturbed_ellipsoid_1``: convex hulls of an 162-vertex icosphere
  scaled to random semi-axes (25 to 45 mm) with radial noise of 5% of the radius.

The perturbed shapes are convex hulls, so they are closed and convex whatever the noise; only
scipy's qhull (through ``trimesh.convex``) is needed, no boolean operations (manifold3d) and no
repair (networkx). Every shape is checked to be watertight, consistently wound and of positive
volume before it is written.

Run from the repository root to regenerate the set::

    python3 scripts/make_mesh_set.py [--output DIR] [--seed S]

The output is deterministic: the same arguments write the same bytes (the perturbations are drawn
from ``numpy.random.default_rng(seed)``, one generator per shape, seeded ``[seed, index]``).
"""

import argparse
from pathlib import Path
import sys
from typing import Callable

import numpy as np
import trimesh

DEFAULT_OUTPUT = Path(__file__).resolve().parent.parent / 'test' / 'data' / 'meshes'

#: Largest file size [bytes] of a mesh of the set.
MAX_BYTES = 30_000


def perturbed_box(rng: np.random.Generator) -> trimesh.Trimesh:
    """Return the convex hull of noisy points on the faces of a randomly scaled box."""
    extents = np.array([0.070, 0.045, 0.035]) * rng.uniform(0.8, 1.2, size=3)
    box = trimesh.creation.box(extents=extents)
    # Area-uniform points on the box faces, plus its corners so the hull keeps the box's size.
    areas = box.area_faces / box.area_faces.sum()
    faces = rng.choice(len(box.faces), size=120, p=areas)
    weights = rng.dirichlet(np.ones(3), size=120)
    points = np.einsum('ij,ijk->ik', weights, box.triangles[faces])
    points = np.vstack([points, box.vertices]) + rng.normal(0.0, 0.002, size=(128, 3))
    return trimesh.convex.convex_hull(points)


def perturbed_ellipsoid(rng: np.random.Generator) -> trimesh.Trimesh:
    """Return the convex hull of a scaled icosphere with radial noise."""
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    axes = rng.uniform(0.025, 0.045, size=3)
    radial = 1.0 + rng.normal(0.0, 0.05, size=len(sphere.vertices))
    return trimesh.convex.convex_hull(sphere.vertices * axes * radial[:, None])


def mesh_set(seed: int) -> dict[str, trimesh.Trimesh]:
    """Return the meshes of the set by object id (file stem), in a fixed order."""
    makers: list[tuple[str, Callable[[np.random.Generator], trimesh.Trimesh]]] = [
        ('box', lambda rng: trimesh.creation.box(extents=(0.060, 0.040, 0.030))),
        ('cylinder', lambda rng: trimesh.creation.cylinder(radius=0.025, height=0.080,
                                                           sections=24)),
        ('sphere', lambda rng: trimesh.creation.icosphere(subdivisions=2, radius=0.035)),
        ('capsule', lambda rng: trimesh.creation.capsule(height=0.060, radius=0.020,
                                                         count=[12, 12])),
        ('cone', lambda rng: trimesh.creation.cone(radius=0.030, height=0.070, sections=24)),
        ('perturbed_box_0', perturbed_box),
        ('perturbed_box_1', perturbed_box),
        ('perturbed_ellipsoid_0', perturbed_ellipsoid),
        ('perturbed_ellipsoid_1', perturbed_ellipsoid),
    ]
    meshes = {}
    for index, (name, make) in enumerate(makers):
        mesh = make(np.random.default_rng([seed, index]))
        mesh.update_faces(mesh.nondegenerate_faces())
        mesh.remove_unreferenced_vertices()
        if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0.0):
            raise RuntimeError(f'{name}: not a closed, outward-oriented surface')
        meshes[name] = mesh
    return meshes


def main(argv: list[str] | None = None) -> int:
    """Write the mesh set as binary STL files and print their properties."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--output', type=Path, default=DEFAULT_OUTPUT,
                        help='directory to write the STL files to (default: %(default)s)')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of the perturbations (default: %(default)s)')
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    for name, mesh in mesh_set(args.seed).items():
        data = mesh.export(file_type='stl')
        if len(data) > MAX_BYTES:
            raise RuntimeError(f'{name}: {len(data)} bytes, more than {MAX_BYTES}')
        path = args.output / f'{name}.stl'
        path.write_bytes(data)
        print(f'{path}: {len(mesh.faces)} faces, {len(data)} bytes, '
              f'volume {mesh.volume * 1e6:.1f} cm^3, '
              f'extents {np.round(mesh.extents * 1e3, 1).tolist()} mm')
    return 0


if __name__ == '__main__':
    sys.exit(main())

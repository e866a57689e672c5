#!/usr/bin/env python3
"""
Make the embedded demo object: a 0.5 L drinks bottle as a watertight binary STL.

The bottle is a solid of revolution about the z axis, made with
``trimesh.creation.revolve`` from a closed (r, z) profile that starts and ends on the axis, so
the result is one closed, consistently wound surface with outward normals and needs no boolean
operations (no manifold3d) and no repair (no networkx).

Geometry, in meters (the grasp_planner unit), object frame at the centre of the base, z up:

- body: radius 32 mm, from a 6 mm rounded bottom edge up to z = 140 mm;
- shoulder: a cosine blend from radius 32 mm down to the 13.5 mm neck over 45 mm;
- neck: radius 13.5 mm up to z = 205 mm; cap: radius 15 mm up to z = 222 mm (total height).

It is modelled as a full bottle, a uniform solid of water (density 1000 kg/m^3): 0.55 L and
0.55 kg, with the centre of mass on the axis at z = 0.088 m; see ``grasp_planner.core.mesh`` and
``docs/mesh.md``. 64 sections give about 2400 triangles, about 120 KB of binary STL.

Run from the repository root to regenerate ``grasp_planner/data/demo_bottle.stl``::

    python3 scripts/make_demo_object.py [--output PATH] [--sections N]

The output is deterministic: the same arguments write the same bytes.
"""

import argparse
import math
from pathlib import Path
import sys

import numpy as np
import trimesh

DEFAULT_OUTPUT = Path(__file__).resolve().parent.parent / 'grasp_planner' / 'data' / \
    'demo_bottle.stl'


def bottle_profile() -> np.ndarray:
    """Return the closed (n, 2) profile (radius, height) [m], counter-clockwise in (r, z)."""
    body_radius, bottom_fillet, body_top = 0.032, 0.006, 0.140
    neck_radius, shoulder_height, neck_top = 0.0135, 0.045, 0.205
    cap_radius, cap_top = 0.015, 0.222
    points = [(0.0, 0.0)]
    for angle in np.linspace(0.0, 0.5 * math.pi, 6):
        points.append((body_radius - bottom_fillet + bottom_fillet * math.sin(angle),
                       bottom_fillet - bottom_fillet * math.cos(angle)))
    points.append((body_radius, body_top))
    for s in np.linspace(0.0, 1.0, 10)[1:]:
        radius = neck_radius + (body_radius - neck_radius) * 0.5 * (1.0 + math.cos(math.pi * s))
        points.append((radius, body_top + shoulder_height * s))
    points.extend([(neck_radius, neck_top), (cap_radius, neck_top), (cap_radius, cap_top),
                   (0.0, cap_top)])
    return np.array(points, dtype=np.float64)


def make_bottle(sections: int = 64) -> trimesh.Trimesh:
    """Revolve the profile into a watertight bottle mesh with outward normals."""
    mesh = trimesh.creation.revolve(bottle_profile(), sections=sections)
    # Drop the zero-area triangles revolve leaves where the profile touches the axis.
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0.0):
        raise RuntimeError('the bottle mesh is not a closed, outward-oriented surface')
    return mesh


def main(argv: list[str] | None = None) -> int:
    """Write the demo bottle as binary STL and print its properties."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--output', type=Path, default=DEFAULT_OUTPUT)
    parser.add_argument('--sections', type=int, default=64)
    args = parser.parse_args(argv)
    mesh = make_bottle(args.sections)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_bytes(mesh.export(file_type='stl'))
    print(f'{args.output}: {len(mesh.faces)} faces, {args.output.stat().st_size} bytes, '
          f'volume {mesh.volume * 1e3:.4f} L, extents {np.round(mesh.extents, 4).tolist()} m, '
          f'centre of mass {np.round(mesh.center_mass, 4).tolist()} m')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
Compiled wrench hull metrics (epsilon, volume, facets) through the hull of a joggled copy.

:func:`hull_metrics` builds the hull of a slightly joggled copy of the points (in general
position, so that every facet is a simplex) with :func:`grasp_planner.core._hull_build.build`
and computes the answers on the ORIGINAL points, through the joggled hull's combinatorics:

- every facet whose original vertices are affinely independent (well conditioned) spans a
  hyperplane of the original set; epsilon is the smallest distance from the origin over those
  hyperplanes, oriented as the joggled facet, and the nearest one is checked against every
  original point;
- the volume is the signed sum of the cones from an interior point to the facets, with the
  original coordinates and the orientations of the joggled hull: a closed oriented triangulated
  surface keeps its enclosed volume when its vertices move back onto the original hull's
  boundary (flat facets, those of coplanar original points, add nothing).

One elimination per facet gives both: the cofactor vector of its vertices' differences.

A failure code instead of an answer makes the caller (:mod:`grasp_planner.core._fast_hull`)
use qhull, which stays the oracle.

numba: nopython, nogil, cached on disk, like :mod:`grasp_planner.core._socp_ipm`.
"""

from __future__ import annotations

from grasp_planner.core._hull_build import (
    BROKEN_ADJACENCY,
    build,
    NO_FACET,
    OK,
    Workspace,
    workspace,
)
from grasp_planner.core._hull_linalg import cofactor_normal
from grasp_planner.core._jit_cache import recorded
import numba
import numpy as np

__all__ = ['hull_metrics', 'OK', 'workspace']

#: SHA-256 of the files whose jitted functions these compile in (grasp_planner.core._jit_cache:
#: cached on disk only while they match; update with every edit of those files).
DEPENDENCY_SHA256 = {
    '_hull_build.py': '1cae135ad7f6b012c9ef572d69b441c434e05cc1c05babcd80dcdd69a6394ad3',
    '_hull_linalg.py': '43db609cb46a98394bae4e293c13eaafd2944d857efb71115945e5eb607d3f0b'}
_JIT = {'cache': recorded(__file__, DEPENDENCY_SHA256), 'nogil': True,
        'error_model': 'numpy'}


@numba.njit(**_JIT)
def hull_metrics(jogged: np.ndarray, points: np.ndarray, well_conditioned: float,
                 max_facets: int, work: Workspace) -> tuple[
                     int, float, np.ndarray, float, int, float, int, Workspace]:
    """
    Hull metrics of ``points`` through the hull of their joggled copy ``jogged``.

    ``work`` are the work arrays of the build (:func:`workspace`), returned for the next call.

    A facet counts for epsilon when the pivot ratio of its original vertices' differences is
    at least ``well_conditioned`` (a flat facet spans no hyperplane).

    Returns
    -------
    status : OK or a failure code
    epsilon : the smallest origin distance over the well-conditioned facets' original
        hyperplanes, oriented as the joggled facets (negative when the origin is outside)
    normal : (d,) outward unit normal of that hyperplane
    volume : volume of conv(points): the cone determinants of the original facets, signed by
        the joggled hull's orientations, summed
    facets : number of facets of the joggled hull
    excess : largest distance of an original point above that hyperplane (<= 0 when it
        supports the set, as the true nearest facet's does)
    created : number of facets built on the way (a measure of the work)
    work : the work arrays, grown if the build needed more

    """
    count, dim = points.shape
    status, verts, nbrs, normals, _, alive, center, signs, created, work = build(
        jogged, max_facets, work)
    normal = np.zeros(dim)
    if status != OK:
        return status, 0.0, normal, 0.0, 0, 0.0, created, work
    block = np.empty((dim - 1, dim - 1))
    rhs = np.empty(dim - 1)
    cofactors = np.empty(dim)
    volume = 0.0
    epsilon = np.inf
    facets = 0
    for f in range(alive.shape[0]):
        if not alive[f]:
            continue
        facets += 1
        # Closed adjacency: every neighbour is live.
        for s in range(dim):
            g = nbrs[f, s]
            if g < 0 or not alive[g]:
                return BROKEN_ADJACENCY, 0.0, normal, 0.0, 0, 0.0, created, work
        free = 0
        for c in range(1, dim):
            if abs(normals[f, c]) > abs(normals[f, free]):
                free = c
        ratio = cofactor_normal(points, verts, f, free, block, rhs, cofactors)
        cone = 0.0
        agree = 0.0
        length = 0.0
        for c in range(dim):
            cone += (points[verts[f, 0], c] - center[c]) * cofactors[c]
            agree += cofactors[c] * normals[f, c]
            length += cofactors[c] * cofactors[c]
        volume += signs[f] * cone
        if ratio < well_conditioned or not length > 0.0:
            continue
        length = np.sqrt(length) if agree > 0.0 else -np.sqrt(length)
        offset = 0.0
        for v in range(dim):
            for c in range(dim):
                offset += cofactors[c] * points[verts[f, v], c]
        offset /= dim * length
        if offset < epsilon:
            epsilon = offset
            for c in range(dim):
                normal[c] = cofactors[c] / length
    if facets == 0 or not epsilon < np.inf:
        return NO_FACET, 0.0, normal, 0.0, facets, 0.0, created, work
    excess = -np.inf
    for j in range(count):
        value = -epsilon
        for c in range(dim):
            value += normal[c] * points[j, c]
        excess = max(excess, value)
    factorial = 1.0
    for k in range(2, dim + 1):
        factorial *= k
    return OK, epsilon, normal, volume / factorial, facets, excess, created, work

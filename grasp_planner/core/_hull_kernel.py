"""
Compiled wrench hull metrics (epsilon, volume, facets) through the hull of a joggled copy.

:func:`hull_metrics` builds the hull of a slightly joggled copy of the points (in general
position, so that every facet is a simplex) with :func:`grasp_planner.core._hull_build.build`
and computes the answers on the ORIGINAL points, through the joggled hull's combinatorics:

- every facet near the joggled hull's nearest one whose original vertices are affinely
  independent spans a hyperplane of the original set; epsilon is the smallest distance from the
  origin over those hyperplanes, oriented as the joggled facet, and the nearest one is checked
  against every original point;
- the volume is the signed sum of the cones from an interior point to the facets, with the
  original coordinates and the orientations of the joggled hull: a closed oriented triangulated
  surface keeps its enclosed volume when its vertices move back onto the original hull's
  boundary.

A failure code instead of an answer makes the caller (:mod:`grasp_planner.core._fast_hull`)
use qhull, which stays the oracle.

numba: nopython, nogil, cached on disk, like :mod:`grasp_planner.core._socp_ipm`.
"""

from __future__ import annotations

from grasp_planner.core._hull_build import (
    BROKEN_ADJACENCY,
    build,
    cone_determinant,
    NO_FACET,
    OK,
    plane,
)
import numba
import numpy as np

__all__ = ['hull_metrics', 'OK']

_JIT = {'cache': True, 'nogil': True, 'error_model': 'numpy'}


@numba.njit(**_JIT)
def hull_metrics(jogged: np.ndarray, points: np.ndarray, joggle: float, window: float,
                 max_facets: int) -> tuple[int, float, np.ndarray, float, int, float, int]:
    """
    Hull metrics of ``points`` through the hull of their joggled copy ``jogged``.

    ``joggle`` bounds the distance between a point and its joggled copy; ``window`` (>= 0) is
    how far above the joggled hull's nearest facet a facet's original hyperplane is computed.

    Returns
    -------
    status : OK or a failure code
    epsilon : the smallest origin distance over the original hyperplanes of the joggled
        facets in the window (negative when the origin is outside)
    normal : (d,) outward unit normal of that hyperplane
    volume : volume of conv(points), from the joggled triangulation
    facets : number of facets of the joggled hull
    excess : largest distance of an original point above that hyperplane (<= 0 when it
        supports the set)
    created : number of facets built on the way (a measure of the work)

    The true epsilon lies in ``[jogged nearest - joggle, epsilon + max(excess, 0)]``; the status
    is not OK (NO_FACET) when ``epsilon`` exceeds the joggled nearest by more than
    ``2 joggle`` (a facet of the original set missed), so that an OK answer with ``excess``
    near 0 is within ``3 joggle`` of the true one, and equal to it when the nearest facet's
    original vertices are affinely independent.

    """
    count, dim = points.shape
    status, verts, nbrs, normals, offsets, alive, center, signs, created = build(
        jogged, max_facets)
    normal = np.zeros(dim)
    if status != OK:
        return status, 0.0, normal, 0.0, 0, 0.0, created
    total = alive.shape[0]
    matrix = np.empty((dim - 1, dim))
    order = np.empty(dim, dtype=np.int64)
    x = np.empty(dim)
    square = np.empty((dim, dim))
    candidate = np.empty(dim)
    volume = 0.0
    nearest = np.inf
    facets = 0
    for f in range(total):
        if not alive[f]:
            continue
        facets += 1
        nearest = min(nearest, offsets[f])
        # Closed adjacency: every neighbour is live and points back.
        for s in range(dim):
            g = nbrs[f, s]
            if g < 0 or not alive[g]:
                return BROKEN_ADJACENCY, 0.0, normal, 0.0, 0, 0.0, created
            back = False
            for c in range(dim):
                if nbrs[g, c] == f:
                    back = True
            if not back:
                return BROKEN_ADJACENCY, 0.0, normal, 0.0, 0, 0.0, created
        volume += signs[f] * cone_determinant(points, verts[f], center, square)
    epsilon = np.inf
    for f in range(total):
        if not alive[f] or offsets[f] > nearest + window:
            continue
        offset, ratio = plane(points, verts[f], candidate, matrix, order, x)
        if ratio == 0.0:
            continue
        agree = 0.0
        for c in range(dim):
            agree += candidate[c] * normals[f, c]
        if agree < 0.0:
            offset = -offset
        if offset < epsilon:
            epsilon = offset
            for c in range(dim):
                normal[c] = candidate[c] if agree >= 0.0 else -candidate[c]
    if facets == 0 or not epsilon <= nearest + 2.0 * joggle:
        return NO_FACET, 0.0, normal, 0.0, facets, 0.0, created
    excess = -np.inf
    for j in range(count):
        value = -epsilon
        for c in range(dim):
            value += normal[c] * points[j, c]
        excess = max(excess, value)
    factorial = 1.0
    for k in range(2, dim + 1):
        factorial *= k
    return OK, epsilon, normal, volume / factorial, facets, excess, created

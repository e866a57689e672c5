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

from grasp_planner.core._hull_build import BROKEN_ADJACENCY, build, NO_FACET, OK
import numba
import numpy as np

__all__ = ['hull_metrics', 'OK']

_JIT = {'cache': True, 'nogil': True, 'error_model': 'numpy'}


@numba.njit(**_JIT)
def _cofactor_normal(points: np.ndarray, verts: np.ndarray, free: int, block: np.ndarray,
                     rhs: np.ndarray, normal: np.ndarray) -> float:
    """
    Fill ``normal`` with the cofactor vector N of the facet's differences; return the ratio.

    ``N`` satisfies ``det[y; v_1 - v_0; ...; v_{d-1} - v_0] = y . N`` for every y: it is normal
    to the facet, ``|N|`` is (d - 1)! times its area, and ``(v_0 - c) . N`` is the cone
    determinant ``det[v_i - c]``. Computed as ``(-1)^free det(B) x``: ``x`` the null vector
    with ``x[free] = 1``, B the differences without column ``free`` (the column of the joggled
    normal's largest entry, so that B is well conditioned for a facet that is not flat),
    factored with partial pivoting. Returns the smallest over the largest pivot (0 when flat).
    """
    dim = points.shape[1]
    rows = dim - 1
    base = verts[0]
    for r in range(rows):
        column = 0
        for c in range(dim):
            value = points[verts[r + 1], c] - points[base, c]
            if c == free:
                rhs[r] = -value
            else:
                block[r, column] = value
                column += 1
    det = 1.0 if free % 2 == 0 else -1.0
    largest = 0.0
    smallest = np.inf
    for k in range(rows):
        pivot_row = k
        best = abs(block[k, k])
        for r in range(k + 1, rows):
            if abs(block[r, k]) > best:
                best = abs(block[r, k])
                pivot_row = r
        largest = max(largest, best)
        smallest = min(smallest, best)
        if best == 0.0:
            for c in range(dim):
                normal[c] = 0.0
            return 0.0
        if pivot_row != k:
            for c in range(rows):
                block[k, c], block[pivot_row, c] = block[pivot_row, c], block[k, c]
            rhs[k], rhs[pivot_row] = rhs[pivot_row], rhs[k]
            det = -det
        pivot = block[k, k]
        det *= pivot
        for r in range(k + 1, rows):
            factor = block[r, k] / pivot
            if factor != 0.0:
                for c in range(k + 1, rows):
                    block[r, c] -= factor * block[k, c]
                rhs[r] -= factor * rhs[k]
    for k in range(rows - 1, -1, -1):
        total = rhs[k]
        for c in range(k + 1, rows):
            total -= block[k, c] * rhs[c]
        rhs[k] = total / block[k, k]
    column = 0
    for c in range(dim):
        if c == free:
            normal[c] = det
        else:
            normal[c] = det * rhs[column]
            column += 1
    return smallest / largest


@numba.njit(**_JIT)
def hull_metrics(jogged: np.ndarray, points: np.ndarray, well_conditioned: float,
                 max_facets: int) -> tuple[int, float, np.ndarray, float, int, float, int]:
    """
    Hull metrics of ``points`` through the hull of their joggled copy ``jogged``.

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

    """
    count, dim = points.shape
    status, verts, nbrs, normals, _, alive, center, signs, created = build(jogged, max_facets)
    normal = np.zeros(dim)
    if status != OK:
        return status, 0.0, normal, 0.0, 0, 0.0, created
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
                return BROKEN_ADJACENCY, 0.0, normal, 0.0, 0, 0.0, created
        free = 0
        for c in range(1, dim):
            if abs(normals[f, c]) > abs(normals[f, free]):
                free = c
        ratio = _cofactor_normal(points, verts[f], free, block, rhs, cofactors)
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

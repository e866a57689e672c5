"""
The small dense eliminations of the compiled hull: facet hyperplanes and cone determinants.

:func:`plane` (full pivoting, for the joggled hull's own facets), :func:`cofactor_normal`
(the cofactor vector of a facet's vertex differences, for the metrics on the original points)
and :func:`cone_determinant`; used by :mod:`grasp_planner.core._hull_build` and
:mod:`grasp_planner.core._hull_kernel`.

numba: nopython, nogil, cached on disk, like :mod:`grasp_planner.core._socp_ipm`.
"""

from __future__ import annotations

import numba
import numpy as np

_JIT = {'cache': True, 'nogil': True, 'error_model': 'numpy'}


@numba.njit(inline='always', **_JIT)
def _pivot_row(matrix: np.ndarray, k: int, rows: int) -> int:
    """Return the row in k..rows-1 of the largest |matrix[., k]| (partial pivoting)."""
    pick = k
    best = abs(matrix[k, k])
    for r in range(k + 1, rows):
        if abs(matrix[r, k]) > best:
            best = abs(matrix[r, k])
            pick = r
    return pick


@numba.njit(**_JIT)
def plane(points: np.ndarray, verts: np.ndarray, normal: np.ndarray,
          matrix: np.ndarray, order: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """
    Fill ``normal`` with the unit normal of the hyperplane through points[verts].

    Gaussian elimination with full pivoting of the (d - 1, d) differences (in the scratch
    ``matrix``, ``order`` and ``x``); returns (offset, smallest / largest pivot), the ratio 0
    for affinely dependent vertices.
    """
    dim = points.shape[1]
    rows = dim - 1
    base = verts[0]
    for r in range(rows):
        for c in range(dim):
            matrix[r, c] = points[verts[r + 1], c] - points[base, c]
    for c in range(dim):
        order[c] = c
    largest = 0.0
    smallest = np.inf
    for k in range(rows):
        best = -1.0
        pr = k
        pc = k
        for r in range(k, rows):
            for c in range(k, dim):
                value = abs(matrix[r, order[c]])
                if value > best:
                    best = value
                    pr = r
                    pc = c
        if pr != k:
            for c in range(dim):
                matrix[k, c], matrix[pr, c] = matrix[pr, c], matrix[k, c]
        if pc != k:
            order[k], order[pc] = order[pc], order[k]
        largest = max(largest, best)
        smallest = min(smallest, best)
        if best == 0.0:
            for c in range(dim):
                normal[c] = 0.0
            return 0.0, 0.0
        pivot = matrix[k, order[k]]
        for r in range(k + 1, rows):
            factor = matrix[r, order[k]] / pivot
            if factor != 0.0:
                for c in range(k, dim):
                    matrix[r, order[c]] -= factor * matrix[k, order[c]]
    # The free column is order[dim - 1]: x[free] = 1, back substitution for the others.
    for c in range(dim):
        x[c] = 0.0
    x[order[rows]] = 1.0
    for k in range(rows - 1, -1, -1):
        total = 0.0
        for c in range(k + 1, dim):
            total += matrix[k, order[c]] * x[order[c]]
        x[order[k]] = -total / matrix[k, order[k]]
    length = 0.0
    for c in range(dim):
        length += x[c] * x[c]
    length = np.sqrt(length)
    offset = 0.0
    for c in range(dim):
        normal[c] = x[c] / length
    for v in range(dim):
        for c in range(dim):
            offset += normal[c] * points[verts[v], c]
    return offset / dim, smallest / largest


@numba.njit(**_JIT)
def cone_determinant(points: np.ndarray, verts: np.ndarray, center: np.ndarray,
                     matrix: np.ndarray) -> float:
    """Return det[points[verts] - center] (rows), by partial pivoting in the scratch matrix."""
    dim = points.shape[1]
    for r in range(dim):
        for c in range(dim):
            matrix[r, c] = points[verts[r], c] - center[c]
    det = 1.0
    for k in range(dim):
        pr = _pivot_row(matrix, k, dim)
        best = abs(matrix[pr, k])
        if best == 0.0:
            return 0.0
        if pr != k:
            for c in range(dim):
                matrix[k, c], matrix[pr, c] = matrix[pr, c], matrix[k, c]
            det = -det
        pivot = matrix[k, k]
        det *= pivot
        for r in range(k + 1, dim):
            factor = matrix[r, k] / pivot
            for c in range(k + 1, dim):
                matrix[r, c] -= factor * matrix[k, c]
    return det


@numba.njit(**_JIT)
def cofactor_normal(points: np.ndarray, verts: np.ndarray, facet: int, free: int,
                    block: np.ndarray, rhs: np.ndarray, normal: np.ndarray) -> float:
    """
    Fill ``normal`` with the cofactor vector N of facet ``facet``'s differences; return the ratio.

    ``N`` satisfies ``det[y; v_1 - v_0; ...; v_{d-1} - v_0] = y . N`` for every y: it is normal
    to the facet, ``|N|`` is (d - 1)! times its area, and ``(v_0 - c) . N`` is the cone
    determinant ``det[v_i - c]``. Computed as ``(-1)^free det(B) x``: ``x`` the null vector
    with ``x[free] = 1``, B the differences without column ``free`` (the column of the joggled
    normal's largest entry, so that B is well conditioned for a facet that is not flat),
    factored with partial pivoting. Returns the smallest over the largest pivot (0 when flat).
    """
    dim = points.shape[1]
    rows = dim - 1
    # The facet's row of ``verts`` is indexed in place (a row view would cost two reference
    # count updates per facet).
    base = verts[facet, 0]
    for r in range(rows):
        column = 0
        for c in range(dim):
            value = points[verts[facet, r + 1], c] - points[base, c]
            if c == free:
                rhs[r] = -value
            else:
                block[r, column] = value
                column += 1
    det = 1.0 if free % 2 == 0 else -1.0
    largest = 0.0
    smallest = np.inf
    for k in range(rows):
        pivot_row = _pivot_row(block, k, rows)
        best = abs(block[pivot_row, k])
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
        # The diagonal keeps the pivot's reciprocal: one division per row, not per entry.
        inverse = 1.0 / pivot
        block[k, k] = inverse
        for r in range(k + 1, rows):
            factor = block[r, k] * inverse
            if factor != 0.0:
                for c in range(k + 1, rows):
                    block[r, c] -= factor * block[k, c]
                rhs[r] -= factor * rhs[k]
    for k in range(rows - 1, -1, -1):
        total = rhs[k]
        for c in range(k + 1, rows):
            total -= block[k, c] * rhs[c]
        rhs[k] = total * block[k, k]
    column = 0
    for c in range(dim):
        if c == free:
            normal[c] = det
        else:
            normal[c] = det * rhs[column]
            column += 1
    return smallest / largest

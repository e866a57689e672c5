"""
Beneath-beyond convex hull in d dimensions, for points in general position (a joggled copy).

:func:`build` inserts the points in quickhull's order: the point farthest above its facet
first, each remaining point kept on one facet it sees (its conflict facet), the facets a new
point sees found by a walk over facet adjacency from that facet and replaced by the cone of the
horizon ridges to the point. Every facet is a simplex; a new facet's hyperplane is the
combination of the two at its horizon ridge that passes through the point (recomputed from its
vertices when that combination is ill-conditioned), and the ridges through the new point are
paired by a hash of their vertices. Every step that finds the data outside its assumptions (a
rank-deficient start, a flat new facet, a horizon that does not close, too many facets) ends
with a failure code instead of a hull. :mod:`grasp_planner.core._hull_kernel` computes the
metrics from it.

numba: nopython, nogil, cached on disk, like :mod:`grasp_planner.core._socp_ipm`.
"""

from __future__ import annotations

from grasp_planner.core._hull_linalg import cone_determinant, plane
from grasp_planner.core._jit_cache import recorded
import numba
import numpy as np

#: SHA-256 of the files whose jitted functions these compile in (grasp_planner.core._jit_cache:
#: cached on disk only while they match; update with every edit of those files).
DEPENDENCY_SHA256 = {
    '_hull_linalg.py': '43db609cb46a98394bae4e293c13eaafd2944d857efb71115945e5eb607d3f0b'}
_JIT = {'cache': recorded(__file__, DEPENDENCY_SHA256), 'nogil': True,
        'error_model': 'numpy'}

#: Status codes of :func:`hull_metrics`.
OK = 0
RANK_DEFICIENT = 1
FLAT_FACET = 2
OPEN_HORIZON = 3
TOO_MANY_FACETS = 4
BROKEN_ADJACENCY = 5
NO_FACET = 6

#: A point counts as above a facet of the joggled hull beyond this (scale-relative) distance.
_VISIBLE = 1e-13
#: Smallest relative pivot of a facet's hyperplane on the joggled points (a flat new facet).
_FLAT = 1e-13
#: Largest factor by which the update of a new facet's hyperplane from the two at its
#: horizon ridge may amplify their errors (above it, it is recomputed from its vertices).
_AMPLIFICATION = 1e3


@numba.njit(**_JIT)
def _residual(points: np.ndarray, j: int, first: int, basis: np.ndarray, rows: int,
              residual: np.ndarray) -> float:
    """Fill ``residual`` with points[j] - points[first] minus its part in basis[:rows]."""
    dim = points.shape[1]
    for c in range(dim):
        residual[c] = points[j, c] - points[first, c]
    for b in range(rows):
        dot = 0.0
        for c in range(dim):
            dot += residual[c] * basis[b, c]
        for c in range(dim):
            residual[c] -= dot * basis[b, c]
    value = 0.0
    for c in range(dim):
        value += residual[c] * residual[c]
    return value


@numba.njit(**_JIT)
def _initial_simplex(points: np.ndarray, chosen: np.ndarray) -> bool:
    """Pick d + 1 points spanning a large simplex (greedy Gram-Schmidt); False if flat."""
    count, dim = points.shape
    first = 0
    best = -1.0
    for j in range(count):
        value = 0.0
        for c in range(dim):
            value += points[j, c] * points[j, c]
        if value > best:
            best = value
            first = j
    chosen[0] = first
    basis = np.zeros((dim, dim))
    residual = np.empty(dim)
    for k in range(1, dim + 1):
        best = -1.0
        pick = -1
        for j in range(count):
            value = _residual(points, j, first, basis, k - 1, residual)
            if value > best:
                best = value
                pick = j
        if best <= 1e-18:
            return False
        chosen[k] = pick
        _residual(points, pick, first, basis, k - 1, residual)
        length = np.sqrt(best)
        if k - 1 < dim:
            for c in range(dim):
                basis[k - 1, c] = residual[c] / length
    return True


@numba.njit(**_JIT)
def _oriented(points: np.ndarray, verts: np.ndarray, normal: np.ndarray, center: np.ndarray,
              scratch: np.ndarray, order: np.ndarray, x: np.ndarray) -> tuple[float, bool]:
    """Exact hyperplane of a facet, oriented away from ``center``: (offset, not flat)."""
    offset, ratio = plane(points, verts, normal, scratch, order, x)
    side = -offset
    for c in range(points.shape[1]):
        side += normal[c] * center[c]
    if side > 0.0:
        for c in range(points.shape[1]):
            normal[c] = -normal[c]
        offset = -offset
    return offset, ratio >= _FLAT


#: The work arrays of :func:`build`, as :func:`workspace` makes them.
Workspace = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                  np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                  np.ndarray, np.ndarray, np.ndarray]


@numba.njit(**_JIT)
def workspace(facets: int, dim: int) -> Workspace:
    """
    Return work arrays of :func:`build` for ``facets`` facets of a ``dim``-dimensional hull.

    A caller that builds many hulls passes the arrays returned by the last call to the next:
    fresh arrays of a few hundred kB cost more in page faults than the build itself.
    """
    ints = np.empty((facets, dim), dtype=np.int64)
    return (ints, np.empty((facets, dim), dtype=np.int64), np.empty((facets, dim)),
            np.empty(facets), np.empty(facets), np.zeros(facets, dtype=np.bool_),
            np.zeros(facets), np.full(facets, -1, dtype=np.int64),
            np.empty(facets, dtype=np.int64), np.empty(facets, dtype=np.int64),
            np.empty(facets, dtype=np.int64), np.empty(facets, dtype=np.int64),
            np.empty(dim * facets, dtype=np.int64), np.empty(dim * facets, dtype=np.int64),
            np.empty(dim * facets))


@numba.njit(**_JIT)
def build(points: np.ndarray, max_facets: int, work: Workspace) -> tuple[
        int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
        np.ndarray, int, Workspace]:
    """
    Beneath-beyond hull of points in general position.

    ``work`` holds the work arrays (:func:`workspace`; any size, grown as needed); the hull
    may use ``max(max_facets, 4 (d + 1) + 16 N)`` rows, beyond that the status is
    TOO_MANY_FACETS. Returns
    (status, vertices (F, d), neighbours (F, d), normals (F, d), offsets (F,), alive (F,),
    interior point (d,), orientation signs (F,), facets created, work arrays for the next
    call); neighbour i of a facet is the one across the ridge that omits its vertex i; the sign
    is that of det[vertices - interior point]. The first five arrays are views of the work
    arrays.
    """
    count, dim = points.shape
    (verts, nbrs, normals, offsets, signs, alive, heights, seen, first_new, stack,
     visible_list, free, horizon_facet, horizon_slot, horizon_below) = work
    cap = verts.shape[0]
    if cap < dim + 1 or verts.shape[1] != dim or horizon_facet.shape[0] < dim * cap:
        (verts, nbrs, normals, offsets, signs, alive, heights, seen, first_new, stack,
         visible_list, free, horizon_facet, horizon_slot, horizon_below) = workspace(
            4 * (dim + 1) + 16 * count, dim)
        cap = verts.shape[0]
    # Rows are initialized as they come into use (alive, seen; a new facet's seen is reset at
    # the end of its step), so work arrays left by a larger hull cost nothing here.
    limit = max(max_facets, 4 * (dim + 1) + 16 * count)
    center = np.zeros(dim)
    chosen = np.empty(dim + 1, dtype=np.int64)
    scratch = np.empty((dim - 1, dim))
    order = np.empty(dim, dtype=np.int64)
    x = np.empty(dim)
    square = np.empty((dim, dim))
    created = dim + 1
    used = dim + 1
    if not _initial_simplex(points, chosen):
        return (RANK_DEFICIENT, verts, nbrs, normals, offsets, alive, center, signs,
                created, work)
    for k in range(dim + 1):
        for c in range(dim):
            center[c] += points[chosen[k], c] / (dim + 1)
    # Two independent 64-bit hashes per point (splitmix64 of 2j + 1 and 2j + 2): a ridge's
    # key sums the first over its vertices, and a match must agree on the sum of the second.
    hashes = np.empty(count, dtype=np.uint64)
    checks = np.empty(count, dtype=np.uint64)
    for j in range(2 * count):
        z = np.uint64(j + 1) * np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
        if j % 2 == 0:
            hashes[j // 2] = z
        else:
            checks[j // 2] = z
    for i in range(dim + 1):
        pos = 0
        for k in range(dim + 1):
            if k != i:
                verts[i, pos] = chosen[k]
                nbrs[i, pos] = k
                pos += 1
        offsets[i], flat_free = _oriented(points, verts[i], normals[i], center, scratch,
                                          order, x)
        if not flat_free:
            return (FLAT_FACET, verts, nbrs, normals, offsets, alive, center, signs,
                    created, work)
        alive[i] = True
        seen[i] = -1
        signs[i] = 1.0 if cone_determinant(points, verts[i], center, square) > 0.0 else -1.0
    conflict = np.full(count, -1, dtype=np.int64)
    height = np.zeros(count)
    for k in range(dim + 1):
        conflict[chosen[k]] = -2
    for j in range(count):
        if conflict[j] == -2:
            continue
        for f in range(dim + 1):
            value = -offsets[f]
            for c in range(dim):
                value += normals[f, c] * points[j, c]
            if value > _VISIBLE and value > height[j]:
                height[j] = value
                conflict[j] = f
    free_count = 0
    # The ridge table, reused from step to step: a slot is taken when its stamp is the step.
    table_stamp = np.full(64, -1, dtype=np.int64)
    table_owner = np.empty(64, dtype=np.int64)
    table_slot = np.empty(64, dtype=np.int64)
    table_key = np.empty(64, dtype=np.uint64)
    table_check = np.empty(64, dtype=np.uint64)
    # The arrays of one step's new facets, grown with the largest horizon (not allocated per
    # step).
    new = np.empty(4 * dim, dtype=np.int64)
    ridge_verts = np.empty((4 * dim, dim), dtype=np.int64)
    plane = np.empty((4 * dim, dim + 1))
    outside = np.empty(4 * dim, dtype=np.int64)
    back = np.empty(4 * dim, dtype=np.int64)
    sign = np.empty(4 * dim)
    error = np.empty(4 * dim)
    for step in range(count):
        apex = -1
        top = 0.0
        for j in range(count):
            if conflict[j] >= 0 and height[j] > top:
                top = height[j]
                apex = j
        if apex < 0:
            break
        # The facets the apex sees (heights[f] > 0): a walk over adjacency from its conflict
        # facet; the horizon ridges, each with the height of the apex over the facet beyond.
        start = conflict[apex]
        seen[start] = step
        value = -offsets[start]
        for c in range(dim):
            value += normals[start, c] * points[apex, c]
        heights[start] = value
        stack[0] = start
        depth = 1
        visible_count = 0
        horizon = 0
        while depth > 0:
            depth -= 1
            f = stack[depth]
            visible_list[visible_count] = f
            first_new[f] = horizon
            visible_count += 1
            for s in range(dim):
                g = nbrs[f, s]
                if seen[g] != step:
                    seen[g] = step
                    value = -offsets[g]
                    for c in range(dim):
                        value += normals[g, c] * points[apex, c]
                    heights[g] = value
                    if value > _VISIBLE:
                        stack[depth] = g
                        depth += 1
                if not heights[g] > _VISIBLE:
                    horizon_facet[horizon] = f
                    horizon_slot[horizon] = s
                    horizon_below[horizon] = heights[g]
                    horizon += 1
        for i in range(visible_count):
            alive[visible_list[i]] = False
        needed = horizon - min(horizon, free_count + visible_count)
        # The facet limit counts the rows in use, whatever the size of the work arrays.
        if used + needed > limit:
            return (TOO_MANY_FACETS, verts, nbrs, normals, offsets, alive, center, signs,
                    created, work)
        if used + needed > cap:
            grow = max(2 * cap, used + needed + 16)
            more = grow - cap
            verts = np.concatenate((verts, np.empty((more, dim), dtype=np.int64)))
            nbrs = np.concatenate((nbrs, np.empty((more, dim), dtype=np.int64)))
            normals = np.concatenate((normals, np.empty((more, dim))))
            offsets = np.concatenate((offsets, np.empty(more)))
            signs = np.concatenate((signs, np.empty(more)))
            alive = np.concatenate((alive, np.zeros(more, dtype=np.bool_)))
            heights = np.concatenate((heights, np.zeros(more)))
            seen = np.concatenate((seen, np.full(more, -1, dtype=np.int64)))
            first_new = np.concatenate((first_new, np.empty(more, dtype=np.int64)))
            stack = np.empty(grow, dtype=np.int64)
            visible_list = np.concatenate((visible_list, np.empty(more, dtype=np.int64)))
            free = np.concatenate((free, np.empty(more, dtype=np.int64)))
            # A horizon has at most d ridges per visible facet (checked here, not in the walk:
            # growing an array inside the walk costs reference counting at every iteration).
            horizon_facet = np.concatenate(
                (horizon_facet[:horizon], np.empty(dim * grow - horizon, dtype=np.int64)))
            horizon_slot = np.concatenate(
                (horizon_slot[:horizon], np.empty(dim * grow - horizon, dtype=np.int64)))
            horizon_below = np.concatenate(
                (horizon_below[:horizon], np.empty(dim * grow - horizon)))
            cap = grow
        if horizon > new.shape[0]:
            size = 2 * horizon
            new = np.empty(size, dtype=np.int64)
            ridge_verts = np.empty((size, dim), dtype=np.int64)
            plane = np.empty((size, dim + 1))
            outside = np.empty(size, dtype=np.int64)
            back = np.empty(size, dtype=np.int64)
            sign = np.empty(size)
            error = np.empty(size)
        # Slots of the new facets: the visible facets' first, then freed ones, then new rows.
        spare = 0
        for h in range(horizon):
            if spare < visible_count:
                new[h] = visible_list[spare]
                spare += 1
            elif free_count > 0:
                free_count -= 1
                new[h] = free[free_count]
            else:
                new[h] = used
                used += 1
        for i in range(spare, visible_count):
            free[free_count] = visible_list[i]
            free_count += 1
        # Everything read from the visible facets is copied before any slot is rewritten.
        for h in range(horizon):
            f = horizon_facet[h]
            back[h] = -1
            s = horizon_slot[h]
            g = nbrs[f, s]
            for c in range(dim):
                ridge_verts[h, c] = verts[f, c]
                if nbrs[g, c] == f:
                    back[h] = c
            ridge_verts[h, s] = apex
            outside[h] = g
            if back[h] < 0:
                return (BROKEN_ADJACENCY, verts, nbrs, normals, offsets, alive, center, signs,
                        created, work)
            # The cone from the interior point over the new facet lies on f's side of the
            # wall through the ridge: replacing f's vertex s by the apex keeps the sign.
            sign[h] = signs[f]
            # The hyperplane through the ridge and the apex, from the two facets at the
            # ridge: -below (n_f x - o_f) + above (n_g x - o_g) = 0.
            above = heights[f]
            below = horizon_below[h]
            length = 0.0
            for c in range(dim):
                value = above * normals[g, c] - below * normals[f, c]
                plane[h, c] = value
                length += value * value
            plane[h, dim] = above * offsets[g] - below * offsets[f]
            length = np.sqrt(length)
            # How much this update can amplify the errors of the two planes and heights.
            error[h] = (above + abs(below)) / length
            for c in range(dim + 1):
                plane[h, c] /= length
        for h in range(horizon):
            nf = new[h]
            for c in range(dim):
                verts[nf, c] = ridge_verts[h, c]
                nbrs[nf, c] = -1
                normals[nf, c] = plane[h, c]
            s = horizon_slot[h]
            nbrs[nf, s] = outside[h]
            nbrs[outside[h], back[h]] = nf
            signs[nf] = sign[h]
            offsets[nf] = plane[h, dim]
            alive[nf] = True
            created += 1
            # Recomputed from its vertices when the update is ill-conditioned.
            if not error[h] <= _AMPLIFICATION:
                offsets[nf], flat_free = _oriented(points, verts[nf], normals[nf], center,
                                                   scratch, order, x)
                if not flat_free:
                    return (FLAT_FACET, verts, nbrs, normals, offsets, alive, center, signs,
                            created, work)
        # The ridges through the apex, matched in pairs by a hash of their other vertices
        # (open addressing).
        records = horizon * (dim - 1)
        if table_stamp.shape[0] < 2 * records:
            size = table_stamp.shape[0]
            while size < 2 * records:
                size *= 2
            table_stamp = np.full(size, -1, dtype=np.int64)
            table_owner = np.empty(size, dtype=np.int64)
            table_slot = np.empty(size, dtype=np.int64)
            table_key = np.empty(size, dtype=np.uint64)
            table_check = np.empty(size, dtype=np.uint64)
        mask = np.uint64(table_stamp.shape[0] - 1)
        pairs = 0
        for h in range(horizon):
            nf = new[h]
            total = np.uint64(0)
            total_check = np.uint64(0)
            for c in range(dim):
                total += hashes[verts[nf, c]]
                total_check += checks[verts[nf, c]]
            for c in range(dim):
                if c == horizon_slot[h]:
                    continue
                key = total - hashes[verts[nf, c]]
                check = total_check - checks[verts[nf, c]]
                at = key & mask
                while True:
                    i = int(at)
                    if table_stamp[i] != step:
                        table_stamp[i] = step
                        table_owner[i] = nf
                        table_slot[i] = c
                        table_key[i] = key
                        table_check[i] = check
                        break
                    other = table_owner[i]
                    if table_key[i] == key and nbrs[other, table_slot[i]] < 0:
                        if table_check[i] != check:
                            return (OPEN_HORIZON, verts, nbrs, normals, offsets, alive,
                                    center, signs, created, work)
                        nbrs[nf, c] = other
                        nbrs[other, table_slot[i]] = nf
                        pairs += 1
                        break
                    at = (at + np.uint64(1)) & mask
        if 2 * pairs != records:
            return (OPEN_HORIZON, verts, nbrs, normals, offsets, alive, center, signs,
                    created, work)
        # The points whose conflict facet is gone: onto a new facet they see (the ones built
        # on that facet's ridges tried first), or inside.
        conflict[apex] = -2
        for j in range(count):
            f = conflict[j]
            if f < 0 or seen[f] != step or not heights[f] > _VISIBLE:
                continue
            pick = -1
            best = 0.0
            begin = first_new[f]
            for t in range(horizon):
                h = (begin + t) % horizon
                nf = new[h]
                value = -offsets[nf]
                for c in range(dim):
                    value += normals[nf, c] * points[j, c]
                if value > _VISIBLE:
                    pick = nf
                    best = value
                    break
            conflict[j] = pick
            height[j] = best
        for h in range(horizon):
            seen[new[h]] = -1
    return (OK, verts, nbrs, normals, offsets, alive[:used], center, signs, created,
            (verts, nbrs, normals, offsets, signs, alive, heights, seen, first_new, stack,
             visible_list, free, horizon_facet, horizon_slot, horizon_below))

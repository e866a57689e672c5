"""
Compiled dense simplex for the closure LP, and the checks that turn its answer into certificates.

The LP is that of :func:`grasp_planner.core.quality._closure_margin` on the normalized wrenches
``W`` (N, n): ``max t  s.t.  mean(W)^T t + W^T s = 0,  t + sum s = 1,  t, s >= 0``, with
``beta = t / N + s`` the combination. :func:`decide_batch` runs a two-phase tableau simplex
(Dantzig's rule, Bland's rule after a few degenerate pivots, so it cannot cycle) on each set
and then checks its answer against the original data alone, so that an error of the simplex
can only leave a set undecided, never decide it wrongly:

- phase 1 ending with a positive sum of artificials gives the Farkas vector ``y = B^-T c_B``;
  its part ``u`` is accepted when ``max_j w_j . u < -margin |u|``: every wrench lies beyond a
  plane at distance ``margin`` from the origin, so no combination of them sums to zero;
- an optimal basis is re-solved from the original columns; the combination ``beta`` it gives
  is accepted when it is strictly positive with ``|W^T beta|`` and ``|sum beta - 1|`` below
  ``residual``; ``N min beta / sum beta`` is then a lower bound on the LP optimum.

numba: nopython, nogil, cached on disk, like :mod:`grasp_planner.core._socp_ipm`.
"""

from __future__ import annotations

import numba
import numpy as np

#: Codes per set: not in closure, in closure, undecided.
NOT_IN_CLOSURE = 0
IN_CLOSURE = 1
UNDECIDED = 2

_JIT = {'cache': True, 'nogil': True, 'error_model': 'numpy'}
_PIVOT_TOLERANCE = 1e-12
_MAX_PIVOTS = 200
_DANTZIG_PIVOTS = 30


@numba.njit(**_JIT)
def _pivot(table: np.ndarray, basis: np.ndarray, row: int, column: int) -> None:
    rows, width = table.shape
    value = table[row, column]
    for j in range(width):
        table[row, j] /= value
    for i in range(rows):
        if i != row:
            factor = table[i, column]
            if factor != 0.0:
                for j in range(width):
                    table[i, j] -= factor * table[row, j]
    basis[row] = column


@numba.njit(**_JIT)
def _optimize(table: np.ndarray, basis: np.ndarray, cost: np.ndarray, columns: int) -> int:
    """Minimize cost . x over the tableau's basic solutions; 0 optimal, 1 unbounded, 2 limit."""
    rows, width = table.shape
    rhs = width - 1
    reduced = np.empty(columns)
    for iteration in range(_MAX_PIVOTS):
        for j in range(columns):
            total = cost[j]
            for i in range(rows):
                total -= cost[basis[i]] * table[i, j]
            reduced[j] = total
        entering = -1
        if iteration < _DANTZIG_PIVOTS:
            best = -_PIVOT_TOLERANCE
            for j in range(columns):
                if reduced[j] < best:
                    best = reduced[j]
                    entering = j
        else:
            for j in range(columns):
                if reduced[j] < -_PIVOT_TOLERANCE:
                    entering = j
                    break
        if entering < 0:
            return 0
        leaving = -1
        ratio = np.inf
        for i in range(rows):
            a = table[i, entering]
            if a > _PIVOT_TOLERANCE:
                r = table[i, rhs] / a
                if r < ratio - 1e-15 or (abs(r - ratio) <= 1e-15 and leaving >= 0
                                         and basis[i] < basis[leaving]):
                    ratio = r
                    leaving = i
        if leaving < 0:
            return 1
        _pivot(table, basis, leaving, entering)
    return 2


@numba.njit(**_JIT)
def _decide_one(unit: np.ndarray, distinct: float, copies: float, margin: float,
                upper_limit: float, residual: float, min_radius: float,
                threshold: float) -> tuple[int, float]:
    """
    Return (code, bound) for one (N, n) normalized set.

    The bound is the certified lower bound on the LP margin for IN_CLOSURE (and UNDECIDED
    sets that have one), -1.0 for a set whose LP a Farkas vector proves infeasible, the dual
    bound (the optimum to roundoff, at least 0) for a set NOT_IN_CLOSURE by a dual bound,
    else 0.0. ``threshold`` > 0 also decides a set without repeats
    whose LP optimum is near it (:func:`_rigorous_upper`, :func:`_near_threshold`), and
    accepts a Farkas plane at any distance beyond rounding; 0 leaves those undecided.
    """
    size, dim = unit.shape
    rows = dim + 1
    variables = size + 1
    full = np.zeros((rows, variables + rows))
    for d in range(dim):
        total = 0.0
        for j in range(size):
            total += unit[j, d]
            full[d, j + 1] = unit[j, d]
        full[d, 0] = total / size
    for j in range(variables):
        full[dim, j] = 1.0
    for i in range(rows):
        full[i, variables + i] = 1.0
    table = np.zeros((rows, variables + rows + 1))
    table[:, :variables + rows] = full
    table[dim, variables + rows] = 1.0
    basis = np.arange(variables, variables + rows)
    cost = np.zeros(variables + rows)
    cost[variables:] = 1.0
    if _optimize(table, basis, cost, variables + rows) != 0:
        return UNDECIDED, 0.0
    infeasibility = 0.0
    for i in range(rows):
        if basis[i] >= variables:
            infeasibility += table[i, variables + rows]
    target = np.zeros(rows)
    target[dim] = 1.0
    if infeasibility > 1e-9:
        # Farkas vector: B^T y = c_B.
        matrix = np.empty((rows, rows))
        costs = np.empty(rows)
        for i in range(rows):
            for r in range(rows):
                matrix[i, r] = full[r, basis[i]]
            costs[i] = cost[basis[i]]
        y = np.linalg.solve(matrix, costs)
        length = 0.0
        for d in range(dim):
            length += y[d] * y[d]
        length = np.sqrt(length)
        if length == 0.0:
            return UNDECIDED, 0.0
        highest = -np.inf
        for j in range(size):
            dot = 0.0
            for d in range(dim):
                dot += unit[j, d] * y[d]
            highest = max(highest, dot)
        if highest < -margin * length:
            return NOT_IN_CLOSURE, -1.0
        if threshold > 0.0:
            # The same plane, at any distance beyond the dot products' rounding: still no
            # combination sums to zero (the exact LP is infeasible).
            weight = 0.0
            for d in range(dim):
                weight += abs(y[d])
            if highest < -_ROUNDING * (dim + 1) * weight:
                return NOT_IN_CLOSURE, -1.0
        return UNDECIDED, 0.0
    # Artificials at zero level: pivot them out where an original column allows it.
    for i in range(rows):
        if basis[i] >= variables:
            best = -1
            for j in range(variables):
                if abs(table[i, j]) > 1e-9:
                    best = j
                    break
            if best < 0:
                return UNDECIDED, 0.0
            _pivot(table, basis, i, best)
    cost2 = np.zeros(variables + rows)
    cost2[0] = -1.0
    if _optimize(table, basis, cost2, variables) != 0:
        return UNDECIDED, 0.0
    matrix = np.empty((rows, rows))
    for i in range(rows):
        for r in range(rows):
            matrix[r, i] = full[r, basis[i]]
    # Dual of the optimal basis, (u, c) with B^T (u, c) = e_t restricted to the basis; any
    # (u, c) with mean . u + c >= 1 and w_j . u + c >= 0 bounds t* <= c (weak duality). The
    # computed one is repaired: c raised by the largest violation, then all divided by the
    # left side of the t row.
    costs = np.zeros(rows)
    for i in range(rows):
        if basis[i] == 0:
            costs[i] = 1.0
    dual = np.linalg.solve(matrix.T, costs)
    lowest_slack = np.inf
    for j in range(size):
        dot = dual[dim]
        for d in range(dim):
            dot += unit[j, d] * dual[d]
        lowest_slack = min(lowest_slack, dot)
    raise_by = max(0.0, -lowest_slack)
    t_row = dual[dim] + raise_by
    for d in range(dim):
        t_row += full[d, 0] * dual[d]
    if t_row > 0.0:
        upper = (dual[dim] + raise_by) / t_row
        # The set without repeats: its margin is at most N_real copies / N times this one's.
        if upper * distinct * copies / size <= upper_limit:
            return NOT_IN_CLOSURE, max(upper * distinct * copies / size, 0.0)
    exact_set = threshold > 0.0 and distinct == size and copies == 1.0
    if exact_set and _rigorous_upper(full, dual, lowest_slack) < threshold - _NEAR_GAP:
        # The dual point's plain value is the optimum to roundoff (the optimal basis's).
        plain = (dual[dim] + raise_by) / t_row if t_row > 0.0 else 0.0
        return NOT_IN_CLOSURE, min(max(plain, 0.0), threshold)
    values = np.linalg.solve(matrix, target)
    x = np.zeros(variables)
    for i in range(rows):
        x[basis[i]] = values[i]
    beta = x[1:] + x[0] / size
    total = 0.0
    lowest = np.inf
    for j in range(size):
        total += beta[j]
        lowest = min(lowest, beta[j])
    if not lowest > 0.0 or not abs(total - 1.0) <= residual:
        return UNDECIDED, 0.0
    balance = 0.0
    for d in range(dim):
        dot = 0.0
        for j in range(size):
            dot += unit[j, d] * beta[j]
        balance += dot * dot
    if not np.sqrt(balance) <= residual:
        return UNDECIDED, 0.0
    bound = size * lowest / total
    # The set without repeated wrenches: margin at least distinct / N times, sigma at least
    # 1 / sqrt(copies) times those of this one.
    bound_real = bound * distinct / size
    if bound_real <= margin:
        if exact_set and bound_real > 0.5 * threshold:
            return _near_threshold(unit, beta, np.sqrt(balance) + abs(total - 1.0), threshold,
                                   bound_real)
        return UNDECIDED, bound_real
    gram = unit.T @ unit
    sigma = np.sqrt(max(np.linalg.eigvalsh(gram)[0], 0.0)) / np.sqrt(copies)
    if bound_real * sigma / distinct ** 1.5 > min_radius:
        return IN_CLOSURE, bound_real
    return UNDECIDED, bound_real


#: Gap (absolute, on the LP optimum t* in [0, 1]) between a rigorous bound and the threshold
#: that the near-threshold certificates demand: far above the bounds' own rounding (about
#: 1e-15 N / sigma) and above the change of t* that the rounding of the LP's mean column (a
#: relative 1e-16 against the exact mean of the rows) can make.
_NEAR_GAP = 1e-11
#: Smallest singular value of the normalized set, and of the set centred on its mean, that a
#: near-threshold closure certificate accepts: far above the rank cutoffs of evaluate_wrenches
#: (1e-9 times the largest singular value, at most 1e-9 sqrt(N)), and its square far above
#: the rounding of the Gram matrices it is computed from.
_NEAR_SIGMA = 1e-4
#: Smallest certified ball radius around the origin that a near-threshold closure certificate
#: accepts: 100 times the hull tolerance of evaluate_wrenches (1e-12).
_NEAR_RADIUS = 1e-10
#: Rounding allowance of a computed sum of k products, per term and per unit of the sum of
#: the terms' magnitudes: 9 times the unit roundoff 2^-53 (the textbook bound is k units).
_ROUNDING = 1e-15


@numba.njit(**_JIT)
def _rigorous_upper(full: np.ndarray, dual: np.ndarray, lowest: float) -> float:
    """
    Return an upper bound on the LP optimum t* from a dual point, rounding included.

    Any (u, c) with ``w_j . u + c >= 0`` for all j and ``T = mean . u + c > 0`` gives
    ``t* <= c / T`` (weak duality, after dividing by T). ``lowest`` is the smallest computed
    ``w_j . u + c``; ``c`` is raised by its violation plus the rounding allowance of the dot
    products, and ``T`` lowered by it, so the inequalities hold for the exact values. 2.0 (no
    bound) when T is not positive.
    """
    dim = dual.shape[0] - 1
    weight = 0.0
    for d in range(dim):
        weight += abs(dual[d])
    # Every |w_jd| and |mean_d| is at most 1 (rows of norm at most 1).
    allowance = _ROUNDING * (dim + 2) * (weight + abs(dual[dim]))
    constant = dual[dim] + max(0.0, -lowest) + 2.0 * allowance
    t_row = constant
    for d in range(dim):
        t_row += full[d, 0] * dual[d]
    t_row -= 2.0 * _ROUNDING * (dim + 2) * (weight + abs(constant))
    if not t_row > 0.0:
        return 2.0
    return max(constant, 0.0) / t_row * (1.0 + 1e-15)


@numba.njit(**_JIT)
def _near_threshold(unit: np.ndarray, beta: np.ndarray, residual: float, threshold: float,
                    bound: float) -> tuple[int, float]:
    """
    Certify closure of a set whose LP optimum is near ``threshold``, rounding included.

    ``beta`` (strictly positive) has ``|A beta - (0, 1)| <= residual`` for ``A = [W^T; 1^T]``
    as computed; with the dot products' rounding added, some exact solution ``beta*`` lies
    within ``residual / sigma_min(A)`` of it (the least-norm correction), so
    ``t* >= N min beta* >= N (min beta - residual / sigma_min(A))``. IN_CLOSURE (with the
    simplex's t*, ``bound``) when that lower bound exceeds ``threshold + _NEAR_GAP``, both
    singular value tests of evaluate_wrenches pass with :data:`_NEAR_SIGMA` to spare, and the
    ball of radius ``t sigma / N**1.5`` in the hull exceeds :data:`_NEAR_RADIUS`; else
    UNDECIDED.
    """
    size, dim = unit.shape
    rows = dim + 1
    weight = 1.0
    for j in range(size):
        weight += abs(beta[j])
    # Each of the n + 1 residual components was summed over N products of magnitude at most
    # |beta_j| (|w_jd| <= 1).
    residual += _ROUNDING * (size + 1) * weight * rows
    gram = np.empty((rows, rows))
    for a in range(rows):
        for b in range(rows):
            total = 0.0
            for j in range(size):
                left = unit[j, a] if a < dim else 1.0
                right = unit[j, b] if b < dim else 1.0
                total += left * right
            gram[a, b] = total
    values = np.linalg.eigvalsh(gram)
    # eigvalsh is backward stable: each eigenvalue within a small multiple of eps |gram|.
    smallest = values[0] - 1e-13 * values[rows - 1]
    if not smallest > 0.0:
        return UNDECIDED, bound
    lowest = np.inf
    for j in range(size):
        lowest = min(lowest, beta[j])
    lower = size * (lowest - residual / np.sqrt(smallest)) * (1.0 - 1e-15)
    if not lower > threshold + _NEAR_GAP:
        return UNDECIDED, bound
    sigma = _smallest_singular(unit, False)
    if not (sigma > _NEAR_SIGMA and _smallest_singular(unit, True) > _NEAR_SIGMA):
        return UNDECIDED, bound
    if not lower * sigma / size ** 1.5 > _NEAR_RADIUS:
        return UNDECIDED, bound
    # The simplex's own t* (to roundoff; above ``lower``) is the margin reported.
    return IN_CLOSURE, max(bound, lower)


@numba.njit(**_JIT)
def _smallest_singular(unit: np.ndarray, centred: bool) -> float:
    """Return a lower estimate of the smallest singular value of the set (or of it centred)."""
    size, dim = unit.shape
    mean = np.zeros(dim)
    if centred:
        for j in range(size):
            for d in range(dim):
                mean[d] += unit[j, d]
        mean /= size
    gram = np.zeros((dim, dim))
    for j in range(size):
        for a in range(dim):
            for b in range(dim):
                gram[a, b] += (unit[j, a] - mean[a]) * (unit[j, b] - mean[b])
    values = np.linalg.eigvalsh(gram)
    return np.sqrt(max(values[0] - 1e-13 * values[dim - 1], 0.0))


@numba.njit(**_JIT)
def decide_batch(unit: np.ndarray, distinct: np.ndarray, copies: np.ndarray, margin: float,
                 upper_limit: float, residual: float, min_radius: float,
                 threshold: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """
    Decide each (N, n) set of a (S, N, n) batch of normalized wrenches (codes, bounds).

    The bounds are those of :func:`_decide_one` (-1.0: a certified infeasible LP);
    ``threshold`` is its near-threshold decision level (0: none).
    """
    count = unit.shape[0]
    codes = np.empty(count, dtype=np.int64)
    bounds = np.zeros(count)
    for s in range(count):
        codes[s], bounds[s] = _decide_one(np.ascontiguousarray(unit[s]), distinct[s],
                                          copies[s], margin, upper_limit, residual,
                                          min_radius, threshold)
    return codes, bounds

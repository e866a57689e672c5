"""
Compiled bounds of the pruned search: the pair directions, the initial bounds, the refinement.

Each has its numpy oracle in :mod:`grasp_planner.core.search_bounds` (``*_oracle``), which
:mod:`grasp_planner.core.search_bounds` runs until this module has loaded:
:func:`pair_directions` (one-sided Jacobi instead of numpy's SVD), :func:`initial_bounds` (the
same table maxima and minima per combination) and :func:`refine`.

:func:`refine` runs, one combination at a time, the iteration of
:func:`grasp_planner.core.search_bounds.refine_bounds_oracle` (the numpy code, which stays the
test oracle): saddle-free Riemannian Newton on the unit sphere applied to the log-sum-exp
smoothing of the support function ``H_S``, for decreasing temperatures, with a trust radius,
the exact ``H_S`` evaluated at every iterate and the smallest value kept. The same arithmetic
in another order (and its own eigensolver instead of LAPACK's) moves the iterates by
roundoff, so the bounds agree with the oracle's to roundoff on most combinations and may
differ where the iteration branches (a trial accepted by one and rejected by the other); every
value returned is ``H_S`` at a unit direction, so it is a valid bound either way.

Per combination the work is a few small products per step instead of numpy calls on stacks,
and a combination stops as soon as its bound reaches its floor. Two things are cheaper than in
the oracle, with the same mathematics: the Riemannian Hessian is decomposed on the tangent
space, in an orthonormal basis of it (``n - 1`` dimensions; the oracle's ``n x n`` matrix
adds the eigenvector ``u`` with eigenvalue 1, on which the tangent gradient has no
component), by two Cholesky factorizations when every eigenvalue is above the floor (the
saddle-free step is then the Newton step) and otherwise by a tridiagonal QL iteration that
applies its rotations to the gradient instead of forming the eigenvectors
(:func:`_saddle_free_solve`; Jacobi rotations only if that fails); and the gradient and
Hessian at a trial direction are computed only when the trial is accepted.

numba: nopython, nogil, cached on disk, like :mod:`grasp_planner.core._socp_ipm`. The module
compiles in no function of another file.
"""

from __future__ import annotations

import numba
import numpy as np

_JIT = {'cache': True, 'nogil': True, 'error_model': 'numpy'}
#: Jacobi sweeps at most; a symmetric 5 x 5 matrix needs 5 to 8.
_MAX_SWEEPS = 30
#: Off-diagonal mass, relative to the whole, at which Jacobi stops (below double roundoff).
_JACOBI_TOLERANCE = 1e-32


@numba.njit(**_JIT)
def _unit(vector: np.ndarray, out: np.ndarray) -> None:
    """Write vector / |vector| into out; the zero vector becomes the first axis."""
    total = 0.0
    for i in range(vector.shape[0]):
        total += vector[i] * vector[i]
    norm = np.sqrt(total)
    if norm == 0.0:
        out[:] = 0.0
        out[0] = 1.0
    else:
        for i in range(vector.shape[0]):
            out[i] = vector[i] / norm


@numba.njit(**_JIT)
def _support(wrenches: np.ndarray, u: np.ndarray) -> float:
    """Return max_j u . w_j."""
    peak = -np.inf
    for j in range(wrenches.shape[0]):
        value = 0.0
        for i in range(u.shape[0]):
            value += wrenches[j, i] * u[i]
        if value > peak:
            peak = value
    return peak


@numba.njit(**_JIT)
def _value(wrenches: np.ndarray, u: np.ndarray, tau: float,
           weights: np.ndarray) -> tuple[float, float]:
    """Return (smoothed max, exact max) at u; weights gets the softmax weights."""
    count, dim = wrenches.shape
    peak = -np.inf
    for j in range(count):
        value = 0.0
        for i in range(dim):
            value += wrenches[j, i] * u[i]
        weights[j] = value
        if value > peak:
            peak = value
    total = 0.0
    for j in range(count):
        weights[j] = np.exp((weights[j] - peak) / tau)
        total += weights[j]
    for j in range(count):
        weights[j] /= total
    return peak + tau * np.log(total), peak


@numba.njit(**_JIT)
def _derivatives(wrenches: np.ndarray, weights: np.ndarray, tau: float, gradient: np.ndarray,
                 hessian: np.ndarray) -> None:
    """Write the smoothed max's gradient and Hessian from the weights of :func:`_value`."""
    count, dim = wrenches.shape
    gradient[:] = 0.0
    hessian[:, :] = 0.0
    for j in range(count):
        weight = weights[j]
        if weight == 0.0:
            # An exponential that underflowed adds exactly nothing.
            continue
        for a in range(dim):
            scaled = weight * wrenches[j, a]
            gradient[a] += scaled
            for b in range(a + 1):
                hessian[a, b] += scaled * wrenches[j, b]
    for a in range(dim):
        for b in range(a + 1):
            entry = (hessian[a, b] - gradient[a] * gradient[b]) / tau
            hessian[a, b] = entry
            hessian[b, a] = entry


@numba.njit(inline='always', **_JIT)
def _rotation(ratio: float) -> tuple[float, float]:
    """
    Return (cos, sin) of the Jacobi rotation for ``ratio = (a_qq - a_pp) / (2 a_pq)``.

    The smaller root of ``t^2 + 2 ratio t - 1 = 0`` as the tangent (the rotation of at most
    45 degrees); two-sided Jacobi, and one-sided Jacobi with the columns' Gram entries.
    """
    tangent = 1.0 / (abs(ratio) + np.sqrt(ratio * ratio + 1.0))
    if ratio < 0.0:
        tangent = -tangent
    cosine = 1.0 / np.sqrt(tangent * tangent + 1.0)
    return cosine, tangent * cosine


@numba.njit(inline='always', **_JIT)
def _rotate_columns(matrix: np.ndarray, p: int, q: int, cosine: float, sine: float) -> None:
    """Rotate columns p and q of matrix (rows, for its transpose) by (cosine, sine)."""
    for k in range(matrix.shape[0]):
        kp = matrix[k, p]
        kq = matrix[k, q]
        matrix[k, p] = cosine * kp - sine * kq
        matrix[k, q] = sine * kp + cosine * kq


@numba.njit(**_JIT)
def _jacobi(matrix: np.ndarray, values: np.ndarray, vectors: np.ndarray) -> None:
    """Eigen-decompose the symmetric matrix (overwritten): values, and vectors as columns."""
    dim = matrix.shape[0]
    vectors[:, :] = 0.0
    for i in range(dim):
        vectors[i, i] = 1.0
    whole = 0.0
    for a in range(dim):
        for b in range(dim):
            whole += matrix[a, b] * matrix[a, b]
    for _ in range(_MAX_SWEEPS):
        off = 0.0
        for p in range(dim):
            for q in range(p + 1, dim):
                off += matrix[p, q] * matrix[p, q]
        if not off > _JACOBI_TOLERANCE * whole:
            break
        for p in range(dim):
            for q in range(p + 1, dim):
                entry = matrix[p, q]
                if entry == 0.0:
                    continue
                cosine, sine = _rotation((matrix[q, q] - matrix[p, p]) / (2.0 * entry))
                _rotate_columns(matrix, p, q, cosine, sine)
                _rotate_columns(matrix.T, p, q, cosine, sine)
                _rotate_columns(vectors, p, q, cosine, sine)
    for i in range(dim):
        values[i] = matrix[i, i]


@numba.njit(**_JIT)
def _cholesky(matrix: np.ndarray, shift: float, factor: np.ndarray) -> bool:
    """Factor matrix - shift I = L L^T into factor's lower triangle; False unless positive."""
    dim = matrix.shape[0]
    for j in range(dim):
        total = matrix[j, j] - shift
        for k in range(j):
            total -= factor[j, k] * factor[j, k]
        if not total > 0.0:
            return False
        pivot = np.sqrt(total)
        factor[j, j] = pivot
        for i in range(j + 1, dim):
            total = matrix[i, j]
            for k in range(j):
                total -= factor[i, k] * factor[j, k]
            factor[i, j] = total / pivot
    return True


#: Rotations of the QL iteration kept for the way back (a 5 x 5 matrix needs about 30).
_MAX_ROTATIONS = 256
#: QL iterations per eigenvalue at most (two or three are usual).
_MAX_QL_ITERATIONS = 30


@numba.njit(inline='always', **_JIT)
def _reflect(reflector: np.ndarray, beta: float, first: int, stop: int,
             vector: np.ndarray) -> None:
    """Apply ``I - beta r r^T`` (r: reflector's entries first to stop) to vector, in place."""
    total = 0.0
    for i in range(first, stop):
        total += reflector[i] * vector[i]
    total *= beta
    for i in range(first, stop):
        vector[i] -= total * reflector[i]


@numba.njit(**_JIT)
def _saddle_free_solve(matrix: np.ndarray, tangent: np.ndarray, floor: float,
                       out: np.ndarray, scratch: np.ndarray, rotations: np.ndarray,
                       planes: np.ndarray) -> bool:
    """
    Write ``-sum_k v_k (v_k . tangent) / max(|lambda_k|, floor)`` into out; False if unsolved.

    The eigenpairs ``(lambda_k, v_k)`` of the symmetric matrix (overwritten) are never formed:
    Householder reflections bring it to tridiagonal form and implicit QL iterations with
    Wilkinson shifts diagonalize that, each orthogonal factor applied to the vector on the way
    in (``V^T tangent``) and, after the division by the floored magnitudes, backwards on the way
    out (``V ...``). That is a few products per factor instead of accumulating ``V``, and about
    half as many rotations as cyclic Jacobi needs. False (out is then undefined) when the QL
    iteration does not converge or needs more than ``rotations`` can hold; the caller uses
    :func:`_jacobi` then.

    scratch : (d + 2, d + 1) float, for a d x d matrix: the reflections (rows 0 to d - 3, their
    factor in the last column), the diagonal (row d) and the off-diagonal (row d + 1).
    rotations : (2, R) float, planes : (R,) int: the cosines, sines and planes of the rotations.
    """
    dim = matrix.shape[0]
    diagonal = scratch[dim]
    off = scratch[dim + 1]
    for i in range(dim):
        out[i] = tangent[i]
    for k in range(dim - 2):
        reflector = scratch[k]
        norm = 0.0
        for i in range(k + 1, dim):
            norm += matrix[i, k] * matrix[i, k]
        reflector[dim] = 0.0
        if norm == 0.0:
            continue
        norm = np.sqrt(norm)
        head = matrix[k + 1, k]
        alpha = -norm if head >= 0.0 else norm
        for i in range(k + 1, dim):
            reflector[i] = matrix[i, k]
        reflector[k + 1] = head - alpha
        length = 0.0
        for i in range(k + 1, dim):
            length += reflector[i] * reflector[i]
        beta = 2.0 / length
        reflector[dim] = beta
        # A <- P A P, P = I - beta r r^T, as A - r w^T - w r^T with w = p - (beta / 2)(r . p) r
        # and p = beta A r (in diagonal, free until the tridiagonal form is read out).
        along = 0.0
        for i in range(k + 1, dim):
            total = 0.0
            for j in range(k + 1, dim):
                total += matrix[i, j] * reflector[j]
            diagonal[i] = beta * total
            along += reflector[i] * diagonal[i]
        half = 0.5 * beta * along
        for i in range(k + 1, dim):
            diagonal[i] -= half * reflector[i]
        for i in range(k + 1, dim):
            for j in range(k + 1, i + 1):
                entry = matrix[i, j] - reflector[i] * diagonal[j] - diagonal[i] * reflector[j]
                matrix[i, j] = entry
                matrix[j, i] = entry
        matrix[k + 1, k] = alpha
        _reflect(reflector, beta, k + 1, dim, out)
    for i in range(dim):
        diagonal[i] = matrix[i, i]
        off[i] = matrix[i + 1, i] if i + 1 < dim else 0.0
    count = 0
    for first in range(dim):
        iterations = 0
        while True:
            last = first
            while last < dim - 1 and abs(off[last]) > 2.220446049250313e-16 * (
                    abs(diagonal[last]) + abs(diagonal[last + 1])):
                last += 1
            if last == first:
                break
            iterations += 1
            if iterations > _MAX_QL_ITERATIONS or count + last - first > planes.shape[0]:
                return False
            # The shift: the eigenvalue of the leading 2 x 2 block nearer diagonal[first].
            g = (diagonal[first + 1] - diagonal[first]) / (2.0 * off[first])
            r = np.sqrt(g * g + 1.0)
            g = diagonal[last] - diagonal[first] + off[first] / (g + (r if g >= 0.0 else -r))
            sine = 1.0
            cosine = 1.0
            shift = 0.0
            split = False
            for i in range(last - 1, first - 1, -1):
                f = sine * off[i]
                b = cosine * off[i]
                r = np.sqrt(f * f + g * g)
                off[i + 1] = r
                if r == 0.0:
                    # The tridiagonal matrix splits here: start again on the smaller block.
                    diagonal[i + 1] -= shift
                    off[last] = 0.0
                    split = True
                    break
                sine = f / r
                cosine = g / r
                g = diagonal[i + 1] - shift
                r = (diagonal[i] - g) * sine + 2.0 * cosine * b
                shift = sine * r
                diagonal[i + 1] = g + shift
                g = cosine * r - b
                zi = out[i]
                zj = out[i + 1]
                out[i] = cosine * zi - sine * zj
                out[i + 1] = sine * zi + cosine * zj
                rotations[0, count] = cosine
                rotations[1, count] = sine
                planes[count] = i
                count += 1
            if split:
                continue
            diagonal[first] -= shift
            off[first] = g
            off[last] = 0.0
    for i in range(dim):
        out[i] = -out[i] / max(abs(diagonal[i]), floor)
    for index in range(count - 1, -1, -1):
        i = planes[index]
        cosine = rotations[0, index]
        sine = rotations[1, index]
        zi = out[i]
        zj = out[i + 1]
        out[i] = cosine * zi + sine * zj
        out[i + 1] = cosine * zj - sine * zi
    for k in range(dim - 3, -1, -1):
        if scratch[k, dim] != 0.0:
            _reflect(scratch[k], scratch[k, dim], k + 1, dim, out)
    return True


@numba.njit(**_JIT)
def _newton_step(u: np.ndarray, gradient: np.ndarray, hessian: np.ndarray, floor: float,
                 work: np.ndarray, scratch: np.ndarray, rotations: np.ndarray,
                 planes: np.ndarray, step: np.ndarray) -> float:
    """
    Write the saddle-free Riemannian Newton step at u (unclipped) into step; return its length.

    The tangent space is spanned by the first ``n - 1`` columns of the Householder reflection
    ``Q = I - beta v v^T``, ``v = u + sign(u_n) e_n``, which maps ``u`` to ``-sign(u_n) e_n``.
    In that basis the Riemannian Hessian is ``T^T (H - (g . u) I) T`` and the tangent gradient
    ``T^T g``; each eigenvalue's magnitude is floored, as in the oracle.
    """
    dim = u.shape[0]
    inner = dim - 1
    v = work[0, 0]
    hv = work[0, 1]
    tangent = work[0, 2]
    coordinates = work[0, 3]
    values = work[0, 4]
    curvature = work[1]
    factor = work[2]
    vectors = work[3]
    for a in range(dim):
        v[a] = u[a]
    v[inner] += 1.0 if u[inner] >= 0.0 else -1.0
    vv = 0.0
    radial = 0.0
    vg = 0.0
    for a in range(dim):
        vv += v[a] * v[a]
        radial += gradient[a] * u[a]
        vg += v[a] * gradient[a]
    beta = 2.0 / vv
    vhv = 0.0
    for a in range(dim):
        total = 0.0
        for b in range(dim):
            total += hessian[a, b] * v[b]
        hv[a] = total
        vhv += v[a] * total
    for a in range(inner):
        tangent[a] = gradient[a] - beta * v[a] * vg
        for b in range(a + 1):
            entry = (hessian[a, b] - beta * (v[a] * hv[b] + hv[a] * v[b])
                     + beta * beta * vhv * v[a] * v[b])
            if a == b:
                entry -= radial
            curvature[a, b] = entry
            curvature[b, a] = entry
    # Every eigenvalue above the floor: the saddle-free step is the Newton step, by Cholesky.
    if _cholesky(curvature[:inner, :inner], floor, factor) and _cholesky(
            curvature[:inner, :inner], 0.0, factor):
        for a in range(inner):
            total = tangent[a]
            for k in range(a):
                total -= factor[a, k] * coordinates[k]
            coordinates[a] = total / factor[a, a]
        for a in range(inner - 1, -1, -1):
            total = coordinates[a]
            for k in range(a + 1, inner):
                total -= factor[k, a] * coordinates[k]
            coordinates[a] = total / factor[a, a]
        for a in range(inner):
            coordinates[a] = -coordinates[a]
    else:
        copy = factor[:inner, :inner]
        copy[:, :] = curvature[:inner, :inner]
        if not _saddle_free_solve(copy, tangent[:inner], floor, coordinates, scratch,
                                  rotations, planes):
            _jacobi(curvature[:inner, :inner], values, vectors[:inner, :inner])
            for a in range(inner):
                coordinates[a] = 0.0
            for k in range(inner):
                projection = 0.0
                for a in range(inner):
                    projection += vectors[a, k] * tangent[a]
                magnitude = max(abs(values[k]), floor)
                for a in range(inner):
                    coordinates[a] -= vectors[a, k] * projection / magnitude
    # step = T coordinates = coordinates (padded) - beta v (v[:inner] . coordinates).
    along = 0.0
    for a in range(inner):
        along += v[a] * coordinates[a]
    length = 0.0
    for a in range(dim):
        entry = -beta * v[a] * along
        if a < inner:
            entry += coordinates[a]
        step[a] = entry
        length += entry * entry
    return np.sqrt(length)


@numba.njit(**_JIT)
def refine(stacked: np.ndarray, starts: np.ndarray, scales: np.ndarray, floor: np.ndarray,
           temperatures: np.ndarray, steps: int) -> np.ndarray:
    """
    Return the refined bounds of every combination (see the module docstring).

    Parameters
    ----------
    stacked : (C, P, n) float
        Wrenches of each combination.
    starts : (C, S, n) float
        Starting directions (normalized here).
    scales : (C,) float
        Wrench scales R.
    floor : (C,) float
        Bounds at which a combination stops.
    temperatures : (T,) float
        Temperatures relative to R, coarse to fine.
    steps : int
        Newton steps per temperature.

    Returns
    -------
    (C,) float
        The smallest ``H_S`` over the starts and the iterates.

    """
    rows, count, dim = starts.shape
    best = np.full(rows, np.inf)
    u = np.empty(dim)
    trial = np.empty(dim)
    moved = np.empty(dim)
    gradient = np.empty(dim)
    hessian = np.empty((dim, dim))
    weights = np.empty(stacked.shape[1])
    trial_weights = np.empty(stacked.shape[1])
    work = np.empty((4, max(dim, 5), dim))
    scratch = np.empty((dim + 1, dim))
    rotations = np.empty((2, _MAX_ROTATIONS))
    planes = np.empty(_MAX_ROTATIONS, dtype=np.intp)
    step = np.empty(dim)
    for row in range(rows):
        wrenches = stacked[row]
        scale = scales[row]
        for start in range(count):
            _unit(starts[row, start], u)
            support = _support(wrenches, u)
            if support < best[row]:
                best[row] = support
            if not best[row] > floor[row]:
                continue
            trust = 0.2
            done = False
            for relative in temperatures:
                tau = relative * scale
                value, _ = _value(wrenches, u, tau, weights)
                _derivatives(wrenches, weights, tau, gradient, hessian)
                fresh = True
                length = 0.0
                for _ in range(steps):
                    # A rejected trial leaves u, and so the unclipped step, as they were.
                    if fresh:
                        length = _newton_step(u, gradient, hessian, 1e-3 * scale, work,
                                              scratch, rotations, planes, step)
                        fresh = False
                    factor = min(1.0, trust / max(length, 1e-300))
                    for a in range(dim):
                        moved[a] = u[a] + factor * step[a]
                    _unit(moved, trial)
                    new_value, peak = _value(wrenches, trial, tau, trial_weights)
                    if peak < best[row]:
                        best[row] = peak
                    if new_value < value:
                        u[:] = trial
                        value = new_value
                        _derivatives(wrenches, trial_weights, tau, gradient, hessian)
                        trust = min(2.0 * trust, 0.5)
                        fresh = True
                    else:
                        trust = 0.3 * trust
                    if not best[row] > floor[row]:
                        done = True
                        break
                if done:
                    break
    return best


@numba.njit(**_JIT)
def initial_bounds(support: np.ndarray, opposing_support: np.ndarray,
                   pair_support: np.ndarray, pair_directions: np.ndarray,
                   blocks: np.ndarray, combos: np.ndarray,
                   starts: int) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the bounds of :func:`grasp_planner.core.search_bounds.initial_bounds_oracle`.

    Per combination: the fixed directions' bound (the largest member support per direction),
    the members' opposing directions, and both signs of each pair's direction (``k (k - 1)
    / 2`` pairs in ``itertools.combinations`` order, their support on the other members
    computed here), in that column order; the bound is the smallest value.

    Returns
    -------
    bounds : (C,) float
    order : (C, starts) int
        The columns of the ``starts`` smallest values, smallest first, ties by column.

    """
    rows, fingers = combos.shape
    fixed_count = support.shape[1]
    pair_count = fingers * (fingers - 1) // 2
    width = fixed_count + fingers + 2 * pair_count
    padded, dim = blocks.shape[1], blocks.shape[2]
    count = min(starts, width)
    bounds = np.empty(rows)
    order = np.zeros((rows, max(count, 0)), dtype=np.intp)
    values = np.empty(width)
    for row in range(rows):
        members = combos[row]
        # Member by member along the contiguous rows of the table (the same maxima).
        first_row = support[members[0]]
        for d in range(fixed_count):
            values[d] = first_row[d]
        for q in range(1, fingers):
            member_row = support[members[q]]
            for d in range(fixed_count):
                if member_row[d] > values[d]:
                    values[d] = member_row[d]
        for a in range(fingers):
            peak = opposing_support[members[a], members[0]]
            for q in range(1, fingers):
                if opposing_support[members[a], members[q]] > peak:
                    peak = opposing_support[members[a], members[q]]
            values[fixed_count + a] = peak
        column = fixed_count + fingers
        for first in range(fingers):
            for second in range(first + 1, fingers):
                a = members[first]
                b = members[second]
                plus = pair_support[a, b, 0]
                minus = pair_support[a, b, 1]
                for q in range(fingers):
                    if q == first or q == second:
                        continue
                    c = members[q]
                    for j in range(padded):
                        value = 0.0
                        for i in range(dim):
                            value += blocks[c, j, i] * pair_directions[a, b, i]
                        if value > plus:
                            plus = value
                        if -value > minus:
                            minus = -value
                values[column] = plus
                values[column + 1] = minus
                column += 2
        smallest = values[0]
        for j in range(1, width):
            if values[j] < smallest:
                smallest = values[j]
        bounds[row] = smallest
        # The `count` smallest by (value, column): a selection pass per start.
        for s in range(count):
            pick = -1
            for j in range(width):
                taken = False
                for t in range(s):
                    if order[row, t] == j:
                        taken = True
                        break
                if taken:
                    continue
                if pick < 0 or values[j] < values[pick]:
                    pick = j
            order[row, s] = pick
    return bounds, order


@numba.njit(**_JIT)
def pair_directions(blocks: np.ndarray, first: np.ndarray,
                    second: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return each pair's least-singular right vector and its supports on it and its opposite.

    :func:`grasp_planner.core.search_bounds.pair_directions_oracle` (numpy's SVD of the
    stacked blocks) by one-sided Jacobi rotations (Hestenes): the columns of ``A V`` are
    orthogonalized pairwise until every pair is orthogonal to roundoff; the column of least
    norm is ``sigma_min u`` and its column of ``V`` the vector. One-sided Jacobi finds a
    singular value of zero to roundoff of the largest, so the vector of two 3D hard fingers
    (the moment about the line through them) is as orthogonal to both blocks as numpy's.

    Parameters
    ----------
    blocks : (N, M, n) float
        The candidates' padded wrench blocks.
    first, second : (C,) int
        The pairs.

    Returns
    -------
    directions : (C, n) float
        Unit vectors (the sign is arbitrary, as an SVD's).
    support : (C, 2) float
        The largest value of ``w . u`` and of ``-w . u`` over both blocks.

    """
    count = first.shape[0]
    padded, dim = blocks.shape[1], blocks.shape[2]
    rows = 2 * padded
    directions = np.empty((count, dim))
    support = np.empty((count, 2))
    matrix = np.empty((rows, dim))
    vectors = np.empty((dim, dim))
    for pair in range(count):
        for j in range(padded):
            for i in range(dim):
                matrix[j, i] = blocks[first[pair], j, i]
                matrix[padded + j, i] = blocks[second[pair], j, i]
        vectors[:, :] = 0.0
        for i in range(dim):
            vectors[i, i] = 1.0
        for _ in range(_MAX_SWEEPS):
            rotated = False
            for p in range(dim):
                for q in range(p + 1, dim):
                    alpha = 0.0
                    beta = 0.0
                    gamma = 0.0
                    for j in range(rows):
                        alpha += matrix[j, p] * matrix[j, p]
                        beta += matrix[j, q] * matrix[j, q]
                        gamma += matrix[j, p] * matrix[j, q]
                    if not abs(gamma) > 1e-15 * np.sqrt(alpha * beta):
                        continue
                    rotated = True
                    cosine, sine = _rotation((beta - alpha) / (2.0 * gamma))
                    _rotate_columns(matrix, p, q, cosine, sine)
                    _rotate_columns(vectors, p, q, cosine, sine)
            if not rotated:
                break
        least = 0
        smallest = np.inf
        for i in range(dim):
            norm = 0.0
            for j in range(rows):
                norm += matrix[j, i] * matrix[j, i]
            if norm < smallest:
                smallest = norm
                least = i
        length = 0.0
        for i in range(dim):
            length += vectors[i, least] * vectors[i, least]
        length = np.sqrt(length)
        for i in range(dim):
            directions[pair, i] = vectors[i, least] / length
        plus = -np.inf
        minus = -np.inf
        for block in (first[pair], second[pair]):
            for j in range(padded):
                value = 0.0
                for i in range(dim):
                    value += blocks[block, j, i] * directions[pair, i]
                if value > plus:
                    plus = value
                if -value > minus:
                    minus = -value
        support[pair, 0] = plus
        support[pair, 1] = minus
    return directions, support

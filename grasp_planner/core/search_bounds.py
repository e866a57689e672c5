"""
Wrench blocks and the bounds the pruned search prunes on (:mod:`grasp_planner.core.search_fast`).

Conventions are stated once in :mod:`grasp_planner.core`; docs/search.md explains the algorithm
and why each rule is safe. Everything here is vectorized over combinations, given as ``(C, k)``
integer arrays of candidate indices (one row per grasp).

For a combination ``S`` with primitive wrenches ``w_j`` (torques scaled by lambda, as the quality
metrics use them) and any unit direction ``u``, the support value is
``H_S(u) = max_j u . w_j = max_{c in S} h_c(u)``, with ``h_c`` the support of candidate ``c``'s
wrench block. Three facts make the search exact:

- closure certificate: ``H_S(u) <= 0`` puts every wrench in a closed half-space, so the origin is
  not interior to the hull and ``S`` is not in force closure (Theorem 5.2.3); a value within
  roundoff of 0 (:data:`grasp_planner.core.search_fast.CERTIFICATE_LEVEL`) is enough, as the
  exact test needs a radius above its hull tolerance;
- epsilon bound: ``epsilon_S <= H_S(u)``, since the ball of radius epsilon lies in the hull;
- volume bound: ``volume_S <= prod_i (H_S(e_i) + H_S(-e_i))`` for any orthonormal basis ``e_i``
  (the hull lies in that box).

Each metric supplies its own bound (:mod:`grasp_planner.core.metrics`); a metric without one
is never pruned on its score, only on non-closure certificates.

Any direction gives a valid bound; good directions give tight ones. The directions tried are the
signed axes, fixed-seed random directions, for every pair of members the direction orthogonal to
both wrench blocks (the moment about the line through two point contacts), the directions
opposing each member's mean wrench, and then a local minimization of ``H_S`` over the unit
sphere (Newton's method on a log-sum-exp smoothing, evaluated on the exact ``H_S``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import itertools
from typing import Optional, Sequence

from grasp_planner.core._fast_hull import KERNELS
from grasp_planner.core._typing import FloatArray, IntArray
from grasp_planner.core.contact import Contact
from grasp_planner.core.wrench import contact_primitive_wrenches
import numpy as np

#: Seed of the fixed random directions (a local generator: no global random state).
DIRECTION_SEED = 20240607
#: Fixed random unit directions added to the signed axes.
RANDOM_DIRECTIONS = 48
#: Rows of combinations handled at once when streaming; bounds the per-chunk memory.
CHUNK_ROWS = 4096
#: Temperatures of the log-sum-exp smoothing, relative to the wrench scale, coarse to fine.
TEMPERATURES = (0.03, 0.006, 0.001)
#: Newton iterations per temperature.
NEWTON_STEPS = 6


@dataclass(frozen=True, eq=False)
class WrenchBlocks:
    """
    Primitive wrench blocks of every candidate, padded to a common size.

    Attributes
    ----------
    blocks : (N, M, n) float
        Candidate c's primitive wrenches (:func:`contact_primitive_wrenches`, lambda-scaled
        torques) in rows ``[:counts[c]]``; the remaining rows repeat the first one, which
        changes no maximum, minimum or hull.
    counts : (N,) int
        Number of primitive wrenches of each candidate (1, 2, m or 2m).
    directions : (D, n) float
        The fixed unit directions tried on every combination.
    support : (N, D) float
        ``support[c, d] = max_j directions[d] . blocks[c, j]``.
    opposing : (N, n) float
        Unit vectors opposing each candidate's mean wrench (never zero: the mean force has
        the unit normal component).
    opposing_support : (N, N) float
        ``opposing_support[a, c]``: support of candidate c's block on ``opposing[a]``.
    pair_directions : (N, N, n) float
        ``pair_directions[a, b]``: a unit vector with the smallest component on the wrenches
        of candidates a and b together (exactly orthogonal to both blocks for two 3D hard
        fingers: the moment about the line through the two contacts).
    pair_support : (N, N, 2) float
        Support of the blocks of a and b together on ``+pair_directions[a, b]`` (``[..., 0]``)
        and on its opposite (``[..., 1]``).
    scales : (N,) float
        Each candidate's ``R = max_j ||w_j||``; a combination's is the largest of its
        members' (:func:`combination_scales`).

    """

    blocks: FloatArray
    counts: IntArray
    directions: FloatArray
    support: FloatArray
    opposing: FloatArray
    opposing_support: FloatArray
    pair_directions: FloatArray
    pair_support: FloatArray
    scales: FloatArray
    wrench_dim: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'wrench_dim', int(self.blocks.shape[2]))

    def gather(self, combos: IntArray) -> FloatArray:
        """Return the ``(C, k M, n)`` stacked wrenches of the combinations (padded rows kept)."""
        stacked = self.blocks[combos]
        return np.asarray(stacked.reshape(combos.shape[0], -1, self.wrench_dim),
                          dtype=np.float64)


def wrench_blocks(contacts: Sequence[Contact], center_of_mass: FloatArray, cone_edges: int,
                  torque_scale: float) -> WrenchBlocks:
    """
    Precompute every candidate's primitive wrenches and the fixed-direction supports.

    Parameters
    ----------
    contacts : sequence of Contact
        N >= 1 candidates of one dimension.
    center_of_mass : (dim,) float
        Centre of mass [m].
    cone_edges : int
        m, edges per linearized cone.
    torque_scale : float
        lambda [1/m].

    Returns
    -------
    WrenchBlocks

    """
    raw = [contact_primitive_wrenches(c, center_of_mass, cone_edges, torque_scale)
           for c in contacts]
    counts = np.array([block.shape[0] for block in raw], dtype=np.intp)
    size = int(counts.max())
    dim = int(raw[0].shape[1])
    blocks = np.empty((len(raw), size, dim))
    for index, block in enumerate(raw):
        blocks[index, :block.shape[0]] = block
        blocks[index, block.shape[0]:] = block[0]
    directions = fixed_directions(dim)
    support = np.max(np.einsum('cmn,dn->cdm', blocks, directions), axis=2)
    means = np.array([block.mean(axis=0) for block in raw])
    opposing = -_normalized_rows(means)
    opposing_support = np.max(np.einsum('cmn,an->acm', blocks, opposing), axis=2)
    pair_directions, pair_support = _pair_directions(blocks)
    return WrenchBlocks(blocks, counts, directions, support, opposing, opposing_support,
                        pair_directions, pair_support, wrench_scales(blocks))


def fixed_directions(dim: int) -> FloatArray:
    """Return the ``(2 dim + RANDOM_DIRECTIONS, dim)`` signed axes and seeded random units."""
    rng = np.random.default_rng(DIRECTION_SEED + dim)
    random = _normalized_rows(rng.normal(size=(RANDOM_DIRECTIONS, dim)))
    axes = np.eye(dim)
    return np.vstack([axes, -axes, random])


def _normalized_rows(vectors: FloatArray) -> FloatArray:
    """
    Return the rows scaled to unit length; a zero row becomes the first axis.

    Every direction must be a unit vector: the zero vector would have support 0 and
    "certify" any set.
    """
    norms = np.linalg.norm(vectors, axis=-1, keepdims=True)
    zero = norms[..., 0] == 0.0
    unit = vectors / np.where(zero[..., None], 1.0, norms)
    unit[zero] = np.eye(vectors.shape[-1])[0]
    return np.asarray(unit, dtype=np.float64)


def _pair_directions(blocks: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Return every pair's least-singular right vector (N, N, n) and its supports (N, N, 2)."""
    count, _, dim = blocks.shape
    directions = np.zeros((count, count, dim))
    support = np.zeros((count, count, 2))
    first, second = np.triu_indices(count, k=1)
    kernel = KERNELS.search()
    for start in range(0, first.shape[0], CHUNK_ROWS):
        a = first[start:start + CHUNK_ROWS]
        b = second[start:start + CHUNK_ROWS]
        if kernel is None:
            vector, both = pair_directions_oracle(blocks, a, b)
        else:
            vector, both = kernel.pair_directions(np.ascontiguousarray(blocks, np.float64),
                                                  np.ascontiguousarray(a, np.intp),
                                                  np.ascontiguousarray(b, np.intp))
        directions[a, b] = vector
        directions[b, a] = vector
        support[a, b] = both
        support[b, a] = both
    return directions, support


def pair_directions_oracle(blocks: FloatArray, first: IntArray,
                           second: IntArray) -> tuple[FloatArray, FloatArray]:
    """
    Return the pairs' least-singular right vectors (C, n) and their supports (C, 2) (numpy).

    The right singular vector of the smallest singular value of the stacked blocks: the
    direction on which both blocks have the smallest components (exactly zero when they
    leave one free). The compiled path (:func:`grasp_planner.core._search_kernel.
    pair_directions`, one-sided Jacobi) finds the same vector up to sign and roundoff where
    the smallest singular value is simple.
    """
    stacked = np.concatenate([blocks[first], blocks[second]], axis=1)
    _, _, right = np.linalg.svd(stacked, full_matrices=True)
    vector = right[:, -1, :]
    values = np.einsum('cpn,cn->cp', stacked, vector)
    both = np.column_stack([np.max(values, axis=1), np.max(-values, axis=1)])
    return vector, both


class DirectionMasks:
    """
    The fixed-direction bound of whole chunks at a level, as a bit test per combination.

    Bit ``d`` of candidate ``c``'s mask is set when its support on fixed direction ``d`` is
    below the level (``support[c, d] < level``, or ``<=`` with ``inclusive``). A combination
    whose members' masks share a bit has ``H_S(d)`` below the level there (``H_S(d)`` is the
    largest of its members' supports), so its fixed-direction bound, and the bound of
    :func:`initial_bounds`, are below it: :meth:`passing` finds those combinations at a cost
    of a few integer operations per row instead of the bounds' table gathers.
    """

    def __init__(self, context: WrenchBlocks) -> None:
        norms = np.sqrt(np.max(np.einsum('cmn,cmn->cm', context.blocks, context.blocks),
                               axis=1))
        #: The smallest and largest R of a single candidate: R_S of a combination lies
        #: between them (it is the largest of its members').
        self.smallest_scale = float(np.min(norms))
        self.largest_scale = float(np.max(norms))
        self._support = context.support
        words = -(-context.support.shape[1] // 64)
        self._bits = np.zeros((context.support.shape[0], 64 * words), dtype=bool)
        self._weights = np.left_shift(np.uint64(1), np.arange(64, dtype=np.uint64))
        self._masks = np.zeros((context.support.shape[0], words), dtype=np.uint64)
        self._level: Optional[tuple[float, bool]] = None

    def passing(self, combos: IntArray, level: float, inclusive: bool) -> IntArray:
        """Return the ``(C,)`` bool mask of the rows whose fixed-direction bound may reach it."""
        if self._level != (level, inclusive):
            count = self._support.shape[1]
            below = (self._support <= level) if inclusive else (self._support < level)
            self._bits[:, :count] = below
            self._masks = np.sum(self._bits.reshape(self._bits.shape[0], -1, 64)
                                 * self._weights, axis=2, dtype=np.uint64)
            self._level = (level, inclusive)
        shared = self._masks[combos[:, 0]].copy()
        for position in range(1, combos.shape[1]):
            shared &= self._masks[combos[:, position]]
        return np.asarray(~np.any(shared != 0, axis=1), dtype=bool)


def total_counts(context: WrenchBlocks, combos: IntArray) -> IntArray:
    """Return the number of primitive wrenches of each combination, ``(C,)``."""
    return np.asarray(context.counts[combos].sum(axis=1), dtype=np.intp)


def combination_scales(context: WrenchBlocks, combos: IntArray) -> FloatArray:
    """
    Return ``R = max_j ||w_j||`` of each combination, ``(C,)``, from its members' scales.

    The same numbers as :func:`wrench_scales` of the gathered wrenches (the square root of
    the largest of the same dot products), without gathering them.
    """
    return np.asarray(np.max(context.scales[combos], axis=1), dtype=np.float64)


def wrench_scales(stacked: FloatArray) -> FloatArray:
    """Return ``R = max_j ||w_j||`` of each stacked combination (or candidate), ``(C,)``."""
    return np.asarray(np.sqrt(np.max(np.einsum('cpn,cpn->cp', stacked, stacked), axis=1)),
                      dtype=np.float64)


def initial_bounds(context: WrenchBlocks, combos: IntArray,
                   starts: int = 0) -> tuple[FloatArray, FloatArray]:
    """
    Return epsilon upper bounds from the fixed and the combination-specific directions.

    :func:`initial_bounds_oracle`, compiled
    (:func:`grasp_planner.core._search_kernel.initial_bounds`) once its kernel has loaded: the
    same values (maxima and minima of the same table entries; the pair directions' supports on
    the other members are dot products summed in another order, so they agree to roundoff),
    and the best directions chosen by (value, column) where numpy's sort may order ties
    otherwise. Parameters and returns as :func:`initial_bounds_oracle`.
    """
    kernel = KERNELS.search()
    if kernel is None or combos.shape[0] == 0:
        return initial_bounds_oracle(context, combos, starts)
    fingers = combos.shape[1]
    bounds, order = kernel.initial_bounds(
        context.support, context.opposing_support, context.pair_support,
        context.pair_directions, context.blocks,
        np.ascontiguousarray(combos, dtype=np.intp), int(max(starts, 0)))
    if starts <= 0:
        return bounds, np.empty((combos.shape[0], 0, context.wrench_dim))
    pairs = list(itertools.combinations(range(fingers), 2))
    return bounds, _directions_of(context, combos, pairs, order)


def initial_bounds_oracle(context: WrenchBlocks, combos: IntArray,
                          starts: int = 0) -> tuple[FloatArray, FloatArray]:
    """
    Return epsilon upper bounds from the fixed and the combination-specific directions (numpy).

    Per combination the directions are the fixed ones, the ``k`` directions opposing a
    member's mean wrench, and both signs of the ``k (k - 1) / 2`` pair directions; the supports
    come from the precomputed tables, except those of the pair directions on the other
    ``k - 2`` members, computed here.

    Parameters
    ----------
    context : WrenchBlocks
        The candidates' blocks.
    combos : (C, k) int
        Combinations.
    starts : int
        Number of best directions to return per combination (0 for none).

    Returns
    -------
    bounds : (C,) float
        ``min_u H_S(u)`` over the directions tried; ``<= 0`` certifies non-closure.
    best : (C, starts, n) float
        The directions of the ``starts`` smallest support values, best first.

    """
    rows, fingers = combos.shape
    dim = context.wrench_dim
    fixed = context.support[combos[:, 0]].copy()
    for position in range(1, fingers):
        np.maximum(fixed, context.support[combos[:, position]], out=fixed)
    # opposing[combos[:, q]] on every member: a (C, k, k) gather of the (N, N) table.
    opposing = np.max(context.opposing_support[combos[:, :, None], combos[:, None, :]], axis=2)
    pairs = list(itertools.combinations(range(fingers), 2))
    paired = np.empty((rows, 2 * len(pairs)))
    for column, (first, second) in enumerate(pairs):
        a = combos[:, first]
        b = combos[:, second]
        both = context.pair_support[a, b].copy()
        others = [q for q in range(fingers) if q not in (first, second)]
        if others:
            vector = context.pair_directions[a, b]
            members = context.blocks[combos[:, others]].reshape(rows, -1, dim)
            values = np.matmul(members, vector[:, :, None])[:, :, 0]
            np.maximum(both[:, 0], np.max(values, axis=1), out=both[:, 0])
            np.maximum(both[:, 1], np.max(-values, axis=1), out=both[:, 1])
        paired[:, 2 * column:2 * column + 2] = both
    values = np.concatenate([fixed, opposing, paired], axis=1)
    bounds = np.min(values, axis=1)
    if starts <= 0:
        return bounds, np.empty((rows, 0, dim))
    count = min(starts, values.shape[1])
    order = np.argsort(values, axis=1)[:, :count]
    return bounds, _directions_of(context, combos, pairs, order)


def _directions_of(context: WrenchBlocks, combos: IntArray, pairs: list[tuple[int, int]],
                   order: IntArray) -> FloatArray:
    """Map column numbers of :func:`initial_bounds`' value table to unit directions."""
    rows, count = order.shape
    fingers = combos.shape[1]
    fixed_count = context.directions.shape[0]
    result = np.empty((rows, count, context.wrench_dim))
    row_of = np.broadcast_to(np.arange(rows)[:, None], order.shape)
    is_fixed = order < fixed_count
    result[is_fixed] = context.directions[order[is_fixed]]
    is_opposing = (order >= fixed_count) & (order < fixed_count + fingers)
    member = combos[row_of[is_opposing], order[is_opposing] - fixed_count]
    result[is_opposing] = context.opposing[member]
    is_pair = order >= fixed_count + fingers
    column = order[is_pair] - fixed_count - fingers
    table = np.array(pairs, dtype=np.intp).reshape(-1, 2)
    rows_pair = row_of[is_pair]
    a = combos[rows_pair, table[column // 2, 0]]
    b = combos[rows_pair, table[column // 2, 1]]
    sign = np.where(column % 2 == 0, 1.0, -1.0)
    result[is_pair] = sign[:, None] * context.pair_directions[a, b]
    return result


def refine_bounds(stacked: FloatArray, starts: FloatArray, scales: FloatArray,
                  floor: FloatArray) -> FloatArray:
    """
    Lower epsilon upper bounds by minimizing ``H_S`` locally on the unit sphere.

    The iteration of :func:`refine_bounds_oracle`, compiled
    (:func:`grasp_planner.core._search_kernel.refine`: one combination at a time, the same
    mathematics in another order of operations) once its kernel has loaded, the numpy code
    until then. Both return ``H_S`` at unit directions, so valid bounds; they agree to roundoff
    except where the iteration branches on values within roundoff, and the search's answer is
    the same with either (its exact evaluations decide it).

    Parameters and returns as :func:`refine_bounds_oracle`.
    """
    kernel = KERNELS.search()
    if kernel is None:
        return refine_bounds_oracle(stacked, starts, scales, floor)
    return np.asarray(kernel.refine(np.ascontiguousarray(stacked, dtype=np.float64),
                                    np.ascontiguousarray(starts, dtype=np.float64),
                                    np.ascontiguousarray(scales, dtype=np.float64),
                                    np.ascontiguousarray(floor, dtype=np.float64),
                                    np.array(TEMPERATURES, dtype=np.float64), NEWTON_STEPS),
                      dtype=np.float64)


def refine_bounds_oracle(stacked: FloatArray, starts: FloatArray, scales: FloatArray,
                         floor: FloatArray) -> FloatArray:
    """
    Lower epsilon upper bounds by minimizing ``H_S`` locally on the unit sphere (numpy).

    Riemannian Newton steps (saddle-free: absolute eigenvalues, a trust radius) on the
    log-sum-exp smoothing ``tau log sum_j exp(u . w_j / tau)`` for decreasing temperatures
    ``tau``; the exact ``H_S`` is evaluated at every iterate and the smallest value kept, so
    the result is a valid bound whatever the iteration does. A combination stops early once
    its bound is at most its ``floor`` (it can be pruned or is certified non-closure).

    Parameters
    ----------
    stacked : (C, P, n) float
        Wrenches of each combination.
    starts : (C, S, n) float
        Unit starting directions.
    scales : (C,) float
        Wrench scales R (set the temperatures).
    floor : (C,) float
        Bounds at which refining a combination stops.

    Returns
    -------
    (C,) float
        Bounds ``<=`` the smallest support value at the starts (to roundoff when compiled:
        the kernel sums those supports again, in its own order).

    """
    rows, count, dim = starts.shape
    best = np.full(rows, np.inf)
    for start in range(count):
        direction = _normalized_rows(starts[:, start, :])
        best = np.minimum(best, np.max(np.einsum('cpn,cn->cp', stacked, direction), axis=1))
        active = np.flatnonzero(best > floor)
        if active.size == 0:
            continue
        found = _newton(stacked[active], direction[active], scales[active], best[active],
                        floor[active])
        best[active] = np.minimum(best[active], found)
    return best


def _smoothed(stacked: FloatArray, direction: FloatArray,
              tau: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Return the smoothed max, its gradient and Hessian, and the exact support value."""
    values = np.einsum('cpn,cn->cp', stacked, direction)
    peak = np.max(values, axis=1)
    weights = np.exp((values - peak[:, None]) / tau[:, None])
    total = np.sum(weights, axis=1)
    weights /= total[:, None]
    smooth = peak + tau * np.log(total)
    gradient = np.einsum('cp,cpn->cn', weights, stacked)
    second = np.matmul(np.swapaxes(stacked, 1, 2) * weights[:, None, :], stacked)
    hessian = (second - gradient[:, :, None] * gradient[:, None, :]) / tau[:, None, None]
    return smooth, gradient, hessian, peak


def _newton(stacked: FloatArray, direction: FloatArray, scales: FloatArray,
            best: FloatArray, floor: FloatArray) -> FloatArray:
    """Run the smoothed Riemannian Newton iterations of :func:`refine_bounds` on a subset."""
    best = best.copy()
    rows, _, dim = stacked.shape
    identity = np.eye(dim)
    radius = np.full(rows, 0.2)
    keep = np.arange(rows)
    for relative in TEMPERATURES:
        if keep.size == 0:
            break
        wrenches = stacked[keep]
        u = direction[keep]
        tau = relative * scales[keep]
        value, gradient, hessian, _ = _smoothed(wrenches, u, tau)
        trust = radius[keep]
        scale = scales[keep]
        for _ in range(NEWTON_STEPS):
            projector = identity - u[:, :, None] * u[:, None, :]
            radial = np.sum(gradient * u, axis=1)
            tangent = np.einsum('cnm,cm->cn', projector, gradient)
            # Riemannian Hessian on the sphere; the u u^T term keeps u an eigenvector.
            curvature = (projector @ hessian @ projector - radial[:, None, None] * projector
                         + u[:, :, None] * u[:, None, :])
            eigenvalues, vectors = np.linalg.eigh(curvature)
            eigenvalues = np.maximum(np.abs(eigenvalues), 1e-3 * scale[:, None])
            coordinates = np.einsum('cnk,cn->ck', vectors, tangent) / eigenvalues
            step = -np.einsum('cnk,ck->cn', vectors, coordinates)
            length = np.linalg.norm(step, axis=1)
            step *= np.minimum(1.0, trust / np.maximum(length, 1e-300))[:, None]
            trial = _normalized_rows(u + step)
            new_value, new_gradient, new_hessian, peak = _smoothed(wrenches, trial, tau)
            best[keep] = np.minimum(best[keep], peak)
            better = new_value < value
            u = np.where(better[:, None], trial, u)
            value = np.where(better, new_value, value)
            gradient = np.where(better[:, None], new_gradient, gradient)
            hessian = np.where(better[:, None, None], new_hessian, hessian)
            trust = np.where(better, np.minimum(2.0 * trust, 0.5), 0.3 * trust)
            # A row whose bound reached its floor is done (for every temperature): the
            # others go on alone, so that rows pruned after a step or two cost no more.
            still = best[keep] > floor[keep]
            if not np.all(still):
                keep = keep[still]
                if keep.size == 0:
                    break
                wrenches, u, tau, scale, trust = (wrenches[still], u[still], tau[still],
                                                  scale[still], trust[still])
                value, gradient, hessian = value[still], gradient[still], hessian[still]
        if keep.size == 0:
            break
        direction[keep] = u
        radius[keep] = trust
    return best


def volume_bounds(stacked: FloatArray) -> FloatArray:
    """
    Return upper bounds on the hull volumes: the smaller of two bounding-box volumes.

    The boxes are aligned with the coordinate axes and with the principal axes of each
    combination's wrenches; the hull lies in both.

    Parameters
    ----------
    stacked : (C, P, n) float
        Wrenches of each combination.

    Returns
    -------
    (C,) float
        Bounds >= the hull volume (in the units of the wrenches to the power n).

    """
    axis_box = np.prod(np.max(stacked, axis=1) - np.min(stacked, axis=1), axis=1)
    centred = stacked - np.mean(stacked, axis=1, keepdims=True)
    _, frames = np.linalg.eigh(np.matmul(np.swapaxes(centred, 1, 2), centred))
    projected = np.matmul(stacked, frames)
    principal_box = np.prod(np.max(projected, axis=1) - np.min(projected, axis=1), axis=1)
    return np.asarray(np.minimum(axis_box, principal_box), dtype=np.float64)

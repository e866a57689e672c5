"""
Force closure and grasp quality on the grasp wrench hull (sections 5.2.1-5.2.3).

Conventions are stated once in :mod:`grasp_planner.core`. The metrics here use the primitive
wrenches of :func:`grasp_planner.core.wrench.primitive_wrenches` with the grasp's
``torque_scale`` (lambda): wrenches ``[f; lambda (d x f)]`` whose forces have unit normal
components.

How the answers are computed
----------------------------
Every computation works on the wrenches divided by the wrench scale ``R = max_k ||w_k||``, so
the tolerances of :class:`QualityTolerances` are relative; the metrics are scaled back at the
end (epsilon by ``R``, volume by ``R**n``).

- Force closure follows Theorem 5.2.3: at least ``n + 1`` primitive wrenches, numerical rank
  ``n`` and a strictly positive combination summing to zero. The last condition is the linear
  program ``max t  s.t.  W^T beta = 0, sum beta = 1, beta_k >= t / N`` (the compiled simplex of
  :mod:`grasp_planner.core._fast_hull` where it certifies its answer, HiGHS otherwise). Its optimum
  ``t*`` in ``[0, 1]`` (the smallest weight of the best combination relative to the mean
  weight ``1 / N``) is reported as ``closure_margin``; the LP is infeasible (margin 0) when
  the origin lies outside the wrench hull.
- The wrench hull is the compiled one of :mod:`grasp_planner.core._fast_hull` (a hull of a
  fixed joggled copy, its metrics on the original wrenches, checked), or qhull
  (``scipy.spatial.ConvexHull``) wherever that falls back; qhull and HiGHS are the oracle of
  the tests (``_evaluate(..., compiled=False)``). Epsilon is the smallest distance from the
  origin to a facet plane, the weakest direction is minus that facet's outward unit normal,
  and the volume is the hull's volume. The volume is also computed for grasps that are not in
  closure, whenever the wrenches span ``R^n`` affinely.

The two tests agree up to the tolerances. With ``sigma`` the smallest singular value of the
(N, n) matrix ``W``, the LP optimum ``t*`` and the hull radius ``epsilon`` satisfy
``t* >= epsilon / (R + epsilon)`` and ``epsilon >= t* sigma / (N (1 + t*))``. So a hull radius
above ``2 closure R`` forces an LP margin above ``closure``; and an LP margin above ``closure``
with rank ``n`` gives a positive radius, which qhull confirms unless the set is within its
roundoff of degenerate: such a grasp is reported as not in closure (the ``hull`` tolerance),
so that ``force_closure`` holds exactly when ``epsilon > 0``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

from grasp_planner.core import _fast_hull
from grasp_planner.core._typing import ArrayLike, FloatArray
from grasp_planner.core.contact import Grasp
from grasp_planner.core.errors import InvalidInputError, SolverError
from grasp_planner.core.wrench import (
    check_cone_edges,
    contact_primitive_wrenches,
    primitive_wrenches,
)
import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError


@dataclass(frozen=True)
class QualityTolerances:
    """
    Relative tolerances of the closure test and the hull metrics.

    All are dimensionless, relative to the wrench scale ``R = max_k ||w_k||``.

    Attributes
    ----------
    rank : float
        A singular value of the normalized wrench matrix counts towards the rank (and towards
        the affine rank that decides a non-zero volume) when it exceeds ``rank`` times the
        largest one. 1e-9 is far above double roundoff (1e-16), far below any physical
        asymmetry, and keeps qhull away from sets it would call flat.
    closure : float
        The LP margin ``t*`` (in ``[0, 1]``) must exceed this for force closure. HiGHS meets
        a primal feasibility tolerance of 1e-7 on the unit-scaled rows; 1e-6 is safely above
        that noise and only rejects grasps whose epsilon is below about 1e-6 R.
    hull : float
        The qhull radius ``epsilon / R`` must exceed this for an LP-closure grasp to stand; it
        guards against qhull roundoff (about 1e-15) on nearly degenerate sets.

    """

    rank: float = 1e-9
    closure: float = 1e-6
    hull: float = 1e-12

    def __post_init__(self) -> None:
        for name in ('rank', 'closure', 'hull'):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not 0.0 < value < 1.0):
                raise InvalidInputError(f'{name} must be a number in (0, 1), got {value!r}')


#: The tolerances every function uses unless given others (immutable).
DEFAULT_TOLERANCES = QualityTolerances()


@dataclass(frozen=True, eq=False)
class GraspQuality:
    """
    Force closure and the wrench hull metrics of a grasp.

    Attributes
    ----------
    force_closure : bool
        True when the primitive wrenches positively span R^n (Theorem 5.2.3).
    epsilon : float
        Radius of the largest origin-centred ball inside the wrench hull, in the units of the
        scaled wrenches (N for forces, N times lambda m for torques); 0.0 when not in force
        closure.
    volume : float
        n-dimensional volume of the wrench hull (units of epsilon to the power n); 0.0 when
        the primitive wrenches do not span R^n affinely.
    weakest_direction : (n,) float
        Unit external wrench direction the grasp resists worst (minus the outward normal of
        the hull facet nearest the origin); zeros when not in force closure. An external
        wrench ``s * weakest_direction`` is balanced by a wrench of the hull exactly for
        ``s <= epsilon``.
    closure_margin : float
        Optimum ``t*`` in [0, 1] of the closure LP (the smallest weight of the best positive
        combination relative to the mean weight); 0.0 when the LP is infeasible or not run.
    rank : int
        Numerical rank of the (N, n) primitive wrench matrix.
    num_wrenches : int
        N, the number of primitive wrenches.
    num_facets : int
        Number of (triangulated) facets of the wrench hull; 0 when no hull was built. The
        compiled hull triangulates a facet of coplanar wrenches into more simplices than qhull.
    wrench_scale : float
        R = max_k ||w_k||, the scale the tolerances are relative to.

    """

    force_closure: bool
    epsilon: float
    volume: float
    weakest_direction: FloatArray
    closure_margin: float = 0.0
    rank: int = 0
    num_wrenches: int = 0
    num_facets: int = 0
    wrench_scale: float = 0.0

    @property
    def wrench_dim(self) -> int:
        """Dimension n of the wrench space (6 in 3D, 3 in the plane)."""
        return int(self.weakest_direction.shape[0])


def load_quality_kernels(timeout: Optional[float] = None) -> bool:
    """
    Load the compiled hull and closure LP of :func:`evaluate_grasp` now, and wait for them.

    Until they are loaded (a background thread, about 1 s from numba's cache, about 20 s when
    it compiles them) evaluate_grasp answers on the qhull path: the same answers to roundoff,
    but another ``num_facets`` and, among tied facets, possibly another weakest direction. A
    tool whose outputs must be the same in every process of a run (the dataset's workers, the
    demo) calls this first, so that every evaluation takes the same path.

    Parameters
    ----------
    timeout : float or None [s]
        The longest wait, >= 0; None waits until they are loaded.

    Returns
    -------
    bool
        True when the compiled path serves evaluate_grasp, False when it cannot be loaded
        (numba missing or its compiler failed: the qhull path serves, in every process alike)
        or the timeout ran out.

    """
    if timeout is not None and (isinstance(timeout, bool)
                                or not isinstance(timeout, (int, float))
                                or not math.isfinite(timeout) or timeout < 0.0):
        raise InvalidInputError(f'timeout must be None or a finite number >= 0 [s], got '
                                f'{timeout!r}')
    return _fast_hull.KERNELS.wait(timeout)


def evaluate_grasp(grasp: Grasp, cone_edges: int = 8, *,
                   tolerances: QualityTolerances = DEFAULT_TOLERANCES) -> GraspQuality:
    """
    Decide force closure and compute epsilon, volume and the weakest direction.

    Parameters
    ----------
    grasp : Grasp
        The grasp; its ``torque_scale`` scales the torques of every metric.
    cone_edges : int
        m >= 3, edges per linearized friction cone (3D contacts with friction).
    tolerances : QualityTolerances
        Relative tolerances of the closure test and the hull.

    Returns
    -------
    GraspQuality
        Never NaN; epsilon 0.0 without force closure, volume 0.0 for a degenerate hull.

    Raises
    ------
    InvalidInputError
        If grasp is not a Grasp or cone_edges is not an integer >= 3.
    SolverError
        If HiGHS or qhull fail on a non-degenerate problem (not expected in practice).

    """
    if not isinstance(grasp, Grasp):
        raise InvalidInputError(f'grasp must be a Grasp, got {type(grasp).__name__}')
    wrenches, _ = primitive_wrenches(grasp, check_cone_edges(cone_edges))
    return evaluate_wrenches(wrenches, tolerances=tolerances)


def evaluate_wrenches(wrenches: ArrayLike, *,
                      tolerances: QualityTolerances = DEFAULT_TOLERANCES) -> GraspQuality:
    """
    Compute closure and the hull metrics of an explicit set of primitive wrenches.

    Parameters
    ----------
    wrenches : (N, n) float
        Primitive wrenches as rows, N >= 1, n >= 2.
    tolerances : QualityTolerances
        Relative tolerances of the closure test and the hull.

    Returns
    -------
    GraspQuality
        As :func:`evaluate_grasp`.

    Raises
    ------
    InvalidInputError
        For a malformed or non-finite wrench array.
    SolverError
        As :func:`evaluate_grasp`.

    """
    return _evaluate(_check_wrenches(wrenches), tolerances, compiled=True)


def _evaluate(points: FloatArray, tolerances: QualityTolerances,
              compiled: bool) -> GraspQuality:
    """
    Evaluate checked (N, n) wrenches; ``compiled=False`` is the qhull and HiGHS oracle.

    With ``compiled=True`` the closure LP and the hull are the compiled ones of
    :mod:`grasp_planner.core._fast_hull` wherever they vouch for their answer (the same
    decisions; epsilon and volume to roundoff), and the oracle's everywhere else.
    """
    count, dim = points.shape
    zeros = np.zeros(dim)
    zeros.setflags(write=False)
    scale = float(np.max(np.linalg.norm(points, axis=1)))
    if scale == 0.0:
        return GraspQuality(False, 0.0, 0.0, zeros, num_wrenches=count)
    unit = points / scale
    singular = np.linalg.svd(unit, compute_uv=False)
    cutoff = tolerances.rank * float(singular[0])
    rank = int(np.count_nonzero(singular > cutoff))
    centred = unit - unit.mean(axis=0)
    affine_rank = int(np.count_nonzero(np.linalg.svd(centred, compute_uv=False) > cutoff))
    margin = 0.0
    if count >= dim + 1 and rank == dim:
        # None where the compiled simplex certifies nothing (a basis singular to machine
        # precision included): HiGHS.
        fast_margin = _fast_hull.closure_margin(unit) if compiled else None
        margin = _closure_margin(unit) if fast_margin is None else fast_margin
    if affine_rank < dim:
        return GraspQuality(False, 0.0, 0.0, zeros, margin, rank, count, 0, scale)
    closure = margin > tolerances.closure
    fast = _fast_hull.hull_metrics(unit, need_epsilon=closure) if compiled else None
    if fast is not None:
        weakest = zeros
        if closure:
            weakest = -fast.normal
            weakest.setflags(write=False)
        return GraspQuality(closure, fast.epsilon * scale if closure else 0.0,
                            fast.volume * scale ** dim, weakest, margin, rank, count,
                            fast.facets, scale)
    hull = _wrench_hull(unit, joggle=not closure)
    volume = float(hull.volume) * scale ** dim
    if not math.isfinite(volume):
        raise SolverError(f'qhull returned a non-finite hull volume {volume!r}')
    epsilon = 0.0
    weakest = zeros
    if closure:
        distances = -hull.equations[:, -1]
        nearest = int(np.argmin(distances))
        closure = bool(distances[nearest] > tolerances.hull)
        if closure:
            epsilon = float(distances[nearest]) * scale
            normal = hull.equations[nearest, :-1]
            weakest = -normal / np.linalg.norm(normal)
            weakest.setflags(write=False)
    return GraspQuality(closure, epsilon, volume, weakest, margin, rank, count,
                        int(hull.simplices.shape[0]), scale)


def gws_epsilon(grasp: Grasp, cone_edges: int = 8, *, max_points: int = 5000,
                tolerances: QualityTolerances = DEFAULT_TOLERANCES) -> float:
    """
    Compute epsilon of the grasp wrench space with a unit force budget per contact.

    The grasp wrench space of Definition 5.1.2 / Example 5.1.1 with ``sum_j alpha_ij <= 1`` for
    each contact is the Minkowski sum of the per-contact polytopes ``conv({0} u {w_ij})``. It
    contains the wrench hull, so its epsilon is never smaller than that of
    :func:`evaluate_grasp` (and, for k contacts, at most k times it). Force closure is decided
    by :func:`evaluate_grasp`; without it the result is 0.0.

    The sum is exact: contacts are added one at a time, each partial sum is reduced to its
    hull vertices (qhull on the partial sum's affine span), and epsilon is the smallest facet
    distance of the hull of the full sum. Before the last reduction the sum has at most
    ``V (m_k + 1)`` points for ``V`` vertices of the previous partial sum, in the worst case
    ``prod_i (m_i + 1)``. In 6D qhull needs roughly 1 s per thousand points (three hard
    fingers: m = 4, 125 points, 0.04 s; m = 8, 729 points, 0.7 s; m = 12, 2197 points, 4.5 s),
    hence the ``max_points`` limit.

    Parameters
    ----------
    grasp : Grasp
        The grasp; its torque_scale applies.
    cone_edges : int
        m >= 3, edges per linearized friction cone.
    max_points : int
        Size limit on any partial Minkowski sum before its reduction to vertices.
    tolerances : QualityTolerances
        Relative tolerances, as for :func:`evaluate_grasp`.

    Returns
    -------
    float
        GWS epsilon, in the units of :attr:`GraspQuality.epsilon`; never NaN.

    Raises
    ------
    InvalidInputError
        For bad arguments, or naming max_points when a partial sum would exceed it.
    SolverError
        When qhull fails on the Minkowski sum.

    """
    if isinstance(max_points, bool) or int(max_points) != max_points or max_points < 1:
        raise InvalidInputError(f'max_points must be an integer >= 1, got {max_points!r}')
    quality = evaluate_grasp(grasp, cone_edges, tolerances=tolerances)
    if not quality.force_closure:
        return 0.0
    scale = quality.wrench_scale
    assert grasp.center_of_mass is not None
    dim = grasp.wrench_dim
    origin = np.zeros((1, dim))
    points = origin
    for index, contact in enumerate(grasp.contacts):
        if index > 0:
            points = _hull_vertices(points, tolerances.rank)
        block = contact_primitive_wrenches(contact, grasp.center_of_mass, cone_edges,
                                           grasp.torque_scale) / scale
        summand = np.vstack([origin, block])
        total = points.shape[0] * summand.shape[0]
        if total > max_points:
            raise InvalidInputError(
                f'max_points={max_points} is exceeded by a partial Minkowski sum of {total} '
                'points; lower cone_edges or the number of contacts, or raise max_points')
        points = (points[:, np.newaxis, :] + summand[np.newaxis, :, :]).reshape(-1, dim)
    try:
        hull = ConvexHull(np.unique(points, axis=0))
    except QhullError as error:
        raise SolverError(f'qhull failed on the grasp wrench space: {error}') from error
    distance = float(np.min(-hull.equations[:, -1]))
    return max(distance, 0.0) * scale


def _check_wrenches(wrenches: ArrayLike) -> FloatArray:
    try:
        points = np.array(wrenches, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InvalidInputError(f'wrenches must be a numeric (N, n) array: {error}') from error
    if points.ndim != 2 or points.shape[0] < 1 or points.shape[1] < 2:
        raise InvalidInputError(
            f'wrenches must have shape (N, n), N >= 1, n >= 2, got {points.shape}')
    if not np.all(np.isfinite(points)):
        raise InvalidInputError('wrenches must be finite')
    return points


def _closure_margin(unit: FloatArray) -> float:
    """
    Return the LP optimum t* of Theorem 5.2.3's positive-combination test.

    With ``beta = t / N + s``, ``s >= 0``, the LP ``max t  s.t.  W^T beta = 0, sum beta = 1,
    beta_k >= t / N`` has n + 1 equality rows and non-negative variables (t, s) only.
    ``unit`` is the (N, n) normalized wrench matrix.
    """
    count, dim = unit.shape
    a_eq = np.empty((dim + 1, count + 1))
    a_eq[:dim, 0] = unit.mean(axis=0)
    a_eq[:dim, 1:] = unit.T
    a_eq[dim, :] = 1.0
    b_eq = np.zeros(dim + 1)
    b_eq[dim] = 1.0
    cost = np.zeros(count + 1)
    cost[0] = -1.0
    # HiGHS's default (dual simplex) can end undecided ('model_status is Unknown') on nearly
    # degenerate sets; its interior point method then settles the same LP.
    for method in ('highs', 'highs-ipm'):
        result = linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=(0.0, None), method=method)
        if result.status == 2:
            return 0.0
        if result.status == 0 and result.x is not None:
            break
    else:
        raise SolverError(f'HiGHS failed on the force closure LP: {result.message}')
    margin = float(result.x[0])
    return 0.0 if margin <= 0.0 else min(margin, 1.0)


def _wrench_hull(unit: FloatArray, joggle: bool) -> ConvexHull:
    """
    Build qhull's hull of full-dimensional normalized wrenches.

    Option 'QJ' is retried only when ``joggle`` allows it: joggling perturbs the points by
    about 1e-11 and is used for the volume of a set that is not in closure, never for epsilon.
    """
    try:
        return ConvexHull(unit)
    except QhullError as error:
        if not joggle:
            raise SolverError(f'qhull failed on the wrench hull: {error}') from error
        first: Optional[QhullError] = error
    try:
        return ConvexHull(unit, qhull_options='QJ')
    except QhullError as error:
        raise SolverError(f'qhull failed on the wrench hull, also joggled: {error}') from first


def _hull_vertices(points: FloatArray, rank_tolerance: float) -> FloatArray:
    """Return the vertices of conv(points) for (p, n) points, found in their affine span."""
    points = np.unique(points, axis=0)
    if points.shape[0] <= 2:
        return points
    centred = points - points.mean(axis=0)
    _, singular, basis = np.linalg.svd(centred, full_matrices=False)
    cutoff = rank_tolerance * max(1.0, float(np.max(np.linalg.norm(points, axis=1))))
    span = int(np.count_nonzero(singular > cutoff))
    if span == 0:
        return points[:1]
    projected = centred @ basis[:span].T
    if span == 1:
        return points[[int(np.argmin(projected[:, 0])), int(np.argmax(projected[:, 0]))]]
    try:
        hull = ConvexHull(projected)
    except QhullError:
        try:
            hull = ConvexHull(projected, qhull_options='QJ')
        except QhullError as error:
            raise SolverError(f'qhull failed on a partial Minkowski sum: {error}') from error
    return np.asarray(points[np.sort(hull.vertices)], dtype=np.float64)

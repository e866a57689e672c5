"""
Batched force closure decisions with certificates, and the exact test where they cannot decide.

:func:`closure_decisions` decides force closure for many wrench sets at once as
:func:`grasp_planner.core.quality.evaluate_wrenches` decides it for one (closure LP margin above
its tolerance 1e-6, then the hull radius above its own). Each set's closure LP (the same LP,
on the wrenches divided by their scale R) is solved by a compiled dense simplex
(:mod:`grasp_planner.core._closure_lp`), and its answer is only used once it is checked against
the original wrenches, with margins far from the tolerances of evaluate_wrenches:

- **Not in closure**, when phase 1 ends infeasible and its Farkas vector ``u`` puts every
  normalized wrench beyond a plane at distance :data:`DECISIVE_MARGIN` from the origin; or when
  the optimal basis gives a dual point, repaired to be feasible, that bounds the LP margin by
  :data:`MAX_ZERO_MARGIN` (1 / 100 of the LP tolerance; this catches the many sets whose hull
  has the origin on its boundary, margin exactly 0).
- **In closure**, when the optimal basis, re-solved from the original columns, gives a strictly
  positive combination ``beta`` with ``W^T beta = 0`` and ``sum beta = 1`` to
  :data:`MAX_RESIDUAL`, whose margin ``t = N min beta`` exceeds :data:`DECISIVE_MARGIN` (10
  times the LP tolerance), and whose ball radius ``t sigma / N**1.5`` exceeds
  :data:`MIN_CERTIFIED_RADIUS` (sigma the smallest singular value of the set). For every unit
  ``u``, ``sum_j beta_j u . w_j = 0``, ``beta_j >= t / N`` and some ``|u . w_j| >= sigma /
  sqrt(N)`` give ``max_j u . w_j >= t sigma / N**1.5``: that ball lies in the hull, which is
  then 1e4 times the hull tolerance away from the boundary and above the rank cutoffs (at most
  1e-9 sqrt(N) on unit rows; a ball of radius e bounds both singular value tests from below by
  e).

Near the LP tolerance, a set without repeated wrenches is also decided by rigorous bounds on
t*, the rounding of every dot product allowed for (:data:`CLOSURE_THRESHOLD`; docs/core.md):
in closure when a lower bound, from the combination corrected by its residual, exceeds it by
1e-11 (with singular values above 1e-4 and a certified ball above 1e-10); not in closure when
an upper bound, from the repaired dual point, is 1e-11 below it, or when a Farkas plane
separates every wrench by more than the rounding. Those decisions are the exact LP's, where
HiGHS's t* may be up to its primal tolerance (1e-7) off.

A set no check accepts (within those margins of the boundary, nearly degenerate, or a simplex
that stalled) is decided by ``evaluate_wrenches`` itself, which stays the oracle. The sets of
a batch share one shape ``(N, n)``; a set may repeat a wrench (a frictionless contact written
as m equal cone edges), which changes neither closure nor the hull; the bounds are carried over
to the set without repeats through its number of distinct wrenches and the largest number of
copies of one.
"""

from __future__ import annotations

from typing import Callable, Optional

from grasp_planner.core._closure_lp import decide_batch, IN_CLOSURE, NOT_IN_CLOSURE, UNDECIDED
from grasp_planner.core._typing import BoolArray, FloatArray, IntArray
from grasp_planner.core.errors import InvalidInputError
from grasp_planner.core.quality import DEFAULT_TOLERANCES, evaluate_wrenches
import numpy as np

#: Relative margin of the certificates: 10 times the closure LP tolerance (1e-6), 100 times
#: HiGHS's feasibility tolerance (1e-7).
DECISIVE_MARGIN = 1e-5
#: Smallest relative ball radius a closure certificate accepts (the hull tolerance is 1e-12).
MIN_CERTIFIED_RADIUS = 1e-8
#: Largest certified upper bound on the LP margin that counts as "not in closure" (the LP
#: tolerance is 1e-6).
MAX_ZERO_MARGIN = 1e-8
#: Largest residual |W^T beta| of a projected combination that a certificate accepts.
MAX_RESIDUAL = 1e-10
#: The closure LP tolerance of evaluate_wrenches, at which the near-threshold certificates
#: decide a set without repeated wrenches (rigorous bounds on t*, rounding included, at least
#: 1e-11 from it).
CLOSURE_THRESHOLD = DEFAULT_TOLERANCES.closure

__all__ = ['certified_margins', 'certify_closure', 'closure_decisions', 'IN_CLOSURE',
           'NOT_IN_CLOSURE', 'UNDECIDED']


def certify_closure(wrenches: FloatArray, multiplicity: Optional[IntArray] = None,
                    distinct: Optional[IntArray] = None) -> IntArray:
    """
    Decide force closure of a batch by certificates where they are conclusive.

    Parameters
    ----------
    wrenches : (S, N, n) float
        S wrench sets of N wrenches each, finite.
    multiplicity : (S,) int, optional
        Largest number of copies of one wrench in each set (1 when omitted).
    distinct : (S,) int, optional
        Number of distinct wrenches of each set (N when omitted).

    Returns
    -------
    (S,) int
        :data:`NOT_IN_CLOSURE`, :data:`IN_CLOSURE` or :data:`UNDECIDED` per set.

    """
    return certified_margins(wrenches, multiplicity, distinct)[0]


def certified_margins(wrenches: FloatArray, multiplicity: Optional[IntArray] = None,
                      distinct: Optional[IntArray] = None) -> tuple[IntArray, FloatArray]:
    """
    Decide force closure as :func:`certify_closure`, with each set's certified LP margin.

    Parameters are those of :func:`certify_closure`.

    Returns
    -------
    codes : (S,) int
        As :func:`certify_closure` returns them.
    margins : (S,) float
        A lower bound on the closure LP's optimum t* from a checked positive combination (the
        optimum itself, to roundoff, when the simplex ended optimal), for the sets in closure
        and for the undecided sets that have one; -1.0 for a set whose LP a Farkas plane
        proves infeasible; the dual bound (t* to roundoff, at least 0) for a set a dual bound
        puts out of closure; 0.0 otherwise.

    """
    points = np.asarray(wrenches, dtype=np.float64)
    count, size, dim = points.shape
    copies = np.ones(count) if multiplicity is None else np.asarray(multiplicity, float)
    real = np.full(count, float(size)) if distinct is None else np.asarray(distinct, float)
    result = np.full(count, UNDECIDED, dtype=np.int64)
    margins = np.zeros(count)
    if count == 0:
        return result, margins
    scale = np.max(np.linalg.norm(points, axis=2), axis=1)
    live = scale > 0.0
    result[~live] = NOT_IN_CLOSURE
    todo = np.flatnonzero(live & (real >= dim + 1))
    if todo.size:
        unit = np.ascontiguousarray(points[todo] / scale[todo, None, None])
        result[todo], margins[todo] = _decide(unit, real[todo], copies[todo])
    # Fewer than n + 1 wrenches: never in closure (evaluate_wrenches runs no LP either).
    result[live & (real < dim + 1)] = NOT_IN_CLOSURE
    return result, margins


def _decide(unit: FloatArray, real: FloatArray,
            copies: FloatArray) -> tuple[IntArray, FloatArray]:
    """
    Run the compiled decisions; a set whose simplex meets a singular basis stays undecided.

    numba's ``np.linalg.solve`` raises LinAlgError on a basis matrix singular to machine
    precision (seen on one random 3-finger grasp in 25,000): the batch is then decided set by
    set and only that set is left to the exact test.
    """
    try:
        return decide_batch(unit, real, copies, DECISIVE_MARGIN, MAX_ZERO_MARGIN,
                            MAX_RESIDUAL, MIN_CERTIFIED_RADIUS, CLOSURE_THRESHOLD)
    except np.linalg.LinAlgError:
        codes = np.full(unit.shape[0], UNDECIDED, dtype=np.int64)
        bounds = np.zeros(unit.shape[0])
        for s in range(unit.shape[0]):
            try:
                single = decide_batch(unit[s:s + 1], real[s:s + 1], copies[s:s + 1],
                                      DECISIVE_MARGIN, MAX_ZERO_MARGIN, MAX_RESIDUAL,
                                      MIN_CERTIFIED_RADIUS, CLOSURE_THRESHOLD)
            except np.linalg.LinAlgError:
                continue
            codes[s], bounds[s] = single[0][0], single[1][0]
        return codes, bounds


def closure_decisions(wrenches: FloatArray,
                      exact: Optional[Callable[[int], bool]] = None) -> BoolArray:
    """
    Decide force closure of every set of a batch, as evaluate_wrenches decides it.

    Parameters
    ----------
    wrenches : (S, N, n) float
        S wrench sets of N >= 1 wrenches in n >= 2 dimensions, finite.
    exact : callable, optional
        ``exact(s)`` decides set s exactly when the certificates cannot; the default is
        ``evaluate_wrenches(wrenches[s]).force_closure``.

    Returns
    -------
    (S,) bool
        Force closure per set.

    Raises
    ------
    InvalidInputError
        For a malformed or non-finite array.

    """
    points = np.asarray(wrenches, dtype=np.float64)
    if points.ndim != 3 or points.shape[1] < 1 or points.shape[2] < 2:
        raise InvalidInputError(
            f'wrenches must have shape (S, N, n), N >= 1, n >= 2, got {points.shape}')
    if not np.all(np.isfinite(points)):
        raise InvalidInputError('wrenches must be finite')
    codes = certify_closure(points)
    decided = codes == IN_CLOSURE
    for index in np.flatnonzero(codes == UNDECIDED):
        decided[index] = exact(int(index)) if exact is not None else bool(
            evaluate_wrenches(points[index], tolerances=DEFAULT_TOLERANCES).force_closure)
    return decided

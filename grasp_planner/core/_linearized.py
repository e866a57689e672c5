"""
The linearized force optimization QP behind :func:`grasp_planner.core.optimize_forces_linearized`.

The QP is the exact 'min_sum_squares' problem of :mod:`grasp_planner.core.forces` (the same
variables, wrench rows, rows fixing variables to 0, ``f_z >= 0``, torsion and planar rows,
normal bound) with each 3D friction cone replaced by the m facets of its inscribed pyramid:
with the edges at ``theta_j = 2 pi j / m``, facet j (between edges j and j + 1, its outward
direction at ``phi_j = theta_j + pi / m``) is ``mu cos(pi / m) f_z >= cos(phi_j) f_x +
sin(phi_j) f_y``. The pyramid is the conic hull of the edges, so this is the same feasible set
as nonnegative edge weights, with a unique optimum (the objective is strictly convex in the
forces, not in edge weights).

It is solved for ``w / s`` (:func:`grasp_planner.core._answer_check.solve_scale`, the bound
scaled alike) by OSQP through qpsolvers, and an OSQP answer is taken only when it can be
trusted: a solution that OSQP has polished (the exact solution of the guessed active set) and
that passes the check of the answer to :data:`POLISHED_TOLERANCE`, or an infeasibility
certificate that passes :func:`certifies_infeasibility`. Anything else (the iteration limit,
a failed polish, a loose certificate) goes to Clarabel, an interior point method, on the same
QP. :class:`LinearizedBackend` is the 'linearized' force solver backend: the QP built once per
problem, one :func:`solve` per wrench.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import time
from typing import Any, Optional
import warnings

import clarabel
from grasp_planner.core._answer_check import (
    answer_violation,
    bound_was_lowered,
    near_lowered_bound,
    scaled_bound,
    solve_scale,
)
from grasp_planner.core._clarabel_backend import _clarabel_settings, _clarabel_status_map
from grasp_planner.core._force_backend import ForceBackend, ForceProblem
from grasp_planner.core._force_problem import (
    _build_socp,
    _checked,
    _Layout,
    _make_solution,
    ForceObjective,
    ForceSolution,
    SolveStatus,
)
from grasp_planner.core._typing import FloatArray, IntArray
from grasp_planner.core.contact import Grasp
from grasp_planner.core.errors import InvalidInputError, SolverError
import numpy as np
import scipy.sparse as sparse

#: An OSQP certificate proves infeasibility when every feasible point would need forces of
#: more than 1 / this times the (scaled) wrench, or more than the bound allows.
CERTIFICATE_TOLERANCE = 1e-10
#: OSQP tolerances (absolute, relative and primal infeasibility, on the QP scaled as every
#: force problem is: see grasp_planner.core._answer_check) and iteration limit of the
#: linearized QP, whose polished answers are taken (a polished answer is exact on its active
#: set); what OSQP leaves undecided goes to Clarabel.
OSQP_TOLERANCE = 1e-6
OSQP_MAX_ITERATIONS = 4000

#: An OSQP answer is taken only if it is polished and within this relative tolerance of the
#: problem (see :func:`grasp_planner.core._answer_check.answer_violation`); a polished answer
#: solves its active set to rounding.
POLISHED_TOLERANCE = 1e-8


@dataclass(frozen=True, eq=False)
class LinearizedQp:
    """
    The QP ``min 1/2 x'Px  s.t.  E x = e, A x <= a`` for one grasp, wrench and bound free.

    ``e`` has the wrench in its first n rows (written per solve), ``a`` the bound in
    ``bound_rows`` (written per solve).
    """

    hessian: Any               # (N, N) sparse
    equality: Any              # (ne, N) sparse
    equality_rhs: FloatArray   # (ne,), zeros in the wrench rows
    inequality: Any            # (ni, N) sparse
    inequality_rhs: FloatArray  # (ni,)
    bound_rows: IntArray       # rows of the inequalities holding the bound
    normal_rows: IntArray      # rows of the inequalities -f_z <= -F (F the minimum normal force)
    wrench_rows: int           # n
    radius: float              # feasible x have ||x|| <= radius * scaled bound (bounded)
    num_variables: int         # N


def _dense(triplets: Any, shape: tuple[int, int]) -> FloatArray:
    matrix = np.zeros(shape)
    matrix[triplets[0], triplets[1]] = triplets[2]
    return matrix


def build(grasp: Grasp, layout: _Layout, cone_edges: int,
          bound: Optional[float]) -> LinearizedQp:
    """Return the linearized QP of a grasp (its rows as described in the module docstring)."""
    socp = _build_socp(grasp, layout, ForceObjective.MIN_SUM_SQUARES, bound)
    total = layout.num_variables
    rows = _dense(socp.A, (socp.b.shape[0], total))
    zero = socp.zero_rows
    nonnegative = zero + socp.nonnegative_rows
    # b - A x in the nonnegative cone is A x <= b; a friction cone's rows give
    # s = -A x = (mu f_z, f_x, f_y), and facet j is T_j s >= 0, i.e. (T_j A) x <= 0.
    phi = 2.0 * np.pi * (np.arange(cone_edges) + 0.5) / cone_edges
    facet = np.column_stack([np.full(cone_edges, math.cos(math.pi / cone_edges)),
                             -np.cos(phi), -np.sin(phi)])
    blocks = [rows[zero:nonnegative]]
    at = nonnegative
    for dim in socp.soc_dims:   # friction cones only: 'min_sum_squares' has no epigraph
        block = facet @ rows[at:at + dim]
        blocks.append(block / np.linalg.norm(block, axis=1)[:, np.newaxis])
        at += dim
    inequality = np.vstack(blocks)
    facets = inequality.shape[0] - socp.nonnegative_rows
    rhs = np.concatenate([socp.b[zero:nonnegative], np.zeros(facets)])
    hessian = _dense(socp.P, (total, total))
    friction = float(np.max(layout.friction)) if layout.num_contacts else 0.0
    torsional = float(np.max(layout.torsional_friction)) if layout.num_contacts else 0.0
    radius = math.sqrt(layout.num_contacts) * (1.0 + friction + torsional)
    return LinearizedQp(
        sparse.csc_matrix(hessian), sparse.csc_matrix(rows[:zero]), socp.b[:zero].copy(),
        sparse.csc_matrix(inequality), rhs,
        np.asarray(socp.bound_rows, dtype=np.intp) - zero,
        np.asarray(socp.normal_rows, dtype=np.intp) - zero, socp.wrench_rows, radius, total)


def certifies_infeasibility(qp: LinearizedQp, certificate: Optional[FloatArray],
                            equality_rhs: FloatArray, inequality_rhs: FloatArray,
                            bound: Optional[float]) -> bool:
    """
    Return True when OSQP's certificate proves the scaled QP infeasible.

    ``certificate`` y (inequality rows first, as qpsolvers stacks them) is made valid (y >= 0
    on the inequality rows); then every feasible x satisfies ``-||A'y|| ||x|| <= a'y + e'y``,
    so ``a'y + e'y < 0`` proves that feasible points have ``||x|| >= -(a'y + e'y) / ||A'y||``.
    That must exceed 1 / :data:`CERTIFICATE_TOLERANCE` (relative to the wrench), or the
    largest norm the normal bound allows, whichever is smaller.
    """
    if certificate is None:
        return False
    y = np.asarray(certificate, dtype=np.float64)
    count = qp.inequality.shape[0]
    if y.shape != (count + qp.equality.shape[0],) or not np.isfinite(y).all():
        return False
    y_in = np.maximum(y[:count], 0.0)
    y_eq = y[count:]
    support = float(inequality_rhs @ y_in + equality_rhs @ y_eq)
    if not support < 0.0:
        return False
    slope = float(np.linalg.norm(qp.inequality.T @ y_in + qp.equality.T @ y_eq))
    radius = 1.0 / CERTIFICATE_TOLERANCE
    if bound is not None:
        radius = min(radius, qp.radius * bound)
    return slope * radius < -support


def _osqp(qp: LinearizedQp, equality_rhs: FloatArray, inequality_rhs: FloatArray,
          initial: Optional[FloatArray]) -> Any:
    import qpsolvers  # here, not at the top: importing it takes about a second

    problem = qpsolvers.Problem(qp.hessian, np.zeros(qp.num_variables), qp.inequality,
                                inequality_rhs, qp.equality, equality_rhs)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')  # qpsolvers warns on failure; the status says it
            return qpsolvers.solve_problem(
                problem, solver='osqp', initvals=initial, eps_abs=OSQP_TOLERANCE,
                eps_rel=OSQP_TOLERANCE, eps_prim_inf=OSQP_TOLERANCE,
                max_iter=OSQP_MAX_ITERATIONS, polishing=True)
    except Exception as error:  # noqa: B902 - backends raise plain exceptions
        raise SolverError(f'OSQP failed: {error}') from error


def _clarabel(qp: LinearizedQp, equality_rhs: FloatArray,
              inequality_rhs: FloatArray) -> Any:
    try:
        solver = clarabel.DefaultSolver(
            qp.hessian, np.zeros(qp.num_variables),
            sparse.vstack([qp.equality, qp.inequality], format='csc'),
            np.concatenate([equality_rhs, inequality_rhs]),
            [clarabel.ZeroConeT(qp.equality.shape[0]),
             clarabel.NonnegativeConeT(qp.inequality.shape[0])], _clarabel_settings())
        return solver.solve()
    except Exception as error:  # noqa: B902 - Clarabel raises plain exceptions
        raise SolverError(f'Clarabel failed: {error}') from error


def _solve_scaled(qp: LinearizedQp, layout: _Layout, target: FloatArray, scale: float,
                  bound: Optional[float], full: bool, initial: Optional[FloatArray],
                  least: float = 0.0) -> tuple[SolveStatus, Optional[FloatArray], int, str]:
    """Solve for target / scale; return (status, scaled x or None, iterations, solver)."""
    equality_rhs = qp.equality_rhs.copy()
    equality_rhs[:qp.wrench_rows] = target / scale
    inequality_rhs = qp.inequality_rhs.copy()
    value = scaled_bound(bound, scale, full)
    if value is not None:
        inequality_rhs[qp.bound_rows] = value
    if least > 0.0:
        inequality_rhs[qp.normal_rows] = -least / scale
    result = _osqp(qp, equality_rhs, inequality_rhs, initial)
    info = result.extras.get('info')
    name = str(getattr(info, 'status', 'failed'))
    iterations = int(getattr(info, 'iter', 0))
    if name == 'solved' and int(getattr(info, 'status_polish', 0)) == 1 and (
            result.x is not None):
        x = np.asarray(result.x, dtype=np.float64)
        if _violation(layout, x, scale, target, bound, least) <= POLISHED_TOLERANCE:
            return SolveStatus.OPTIMAL, x, iterations, 'osqp'
    if name.startswith('primal infeasible') and certifies_infeasibility(
            qp, result.extras.get('prim_inf_cert'), equality_rhs, inequality_rhs, value):
        return SolveStatus.INFEASIBLE, None, iterations, 'osqp'
    answer = _clarabel(qp, equality_rhs, inequality_rhs)
    status = _clarabel_status_map().get(answer.status, SolveStatus.FAILED)
    x: Optional[FloatArray] = None
    if status in (SolveStatus.OPTIMAL, SolveStatus.INACCURATE):
        x = np.asarray(answer.x, dtype=np.float64)
    return status, x, iterations + int(answer.iterations), 'clarabel'


def _violation(layout: _Layout, x: FloatArray, scale: float, target: FloatArray,
               bound: Optional[float], least: float = 0.0) -> float:
    """Return the relative violation of the scaled variables x (see answer_violation)."""
    padded = np.append(x, 0.0)
    error = layout.grasp_map @ x - target / scale
    return answer_violation(layout.friction, layout.torsional_friction,
                            padded[layout.force_index], padded[layout.torsion_index],
                            math.sqrt(float(error @ error)), target / scale,
                            None if bound is None else bound / scale, least / scale)


def solve(qp: LinearizedQp, layout: _Layout, target: FloatArray, bound: Optional[float],
          initial: Optional[FloatArray],
          least: float = 0.0) -> tuple[SolveStatus, Optional[FloatArray], int, str]:
    """
    Solve the QP for a wrench; return (status, x or None, iterations, solver).

    ``initial`` is a guess of x in the units of the wrench (or None). x is in those units
    too; a zero wrench gives zero forces.
    """
    scale = solve_scale(target, least)
    if scale == 0.0:
        return SolveStatus.OPTIMAL, np.zeros(qp.num_variables), 0, 'osqp'
    guess = None if initial is None else initial / scale
    status, x, iterations, solver = _solve_scaled(qp, layout, target, scale, bound, False,
                                                  guess, least)
    if bound_was_lowered(bound, scale) and (
            status is not SolveStatus.OPTIMAL or x is None
            or near_lowered_bound(np.append(x, 0.0)[layout.force_index[:, 2]], 1.0)):
        status, x, more, solver = _solve_scaled(qp, layout, target, scale, bound, True, guess,
                                                least)
        iterations += more
    if x is not None:
        with np.errstate(over='ignore'):
            x = x * scale
    return status, x, iterations, solver


def solution(problem: ForceProblem, qp: LinearizedQp, target: FloatArray,
             initial: Optional[FloatArray], start: float) -> ForceSolution:
    """Solve the QP for a checked wrench; return the checked ForceSolution."""
    layout = problem.layout
    bound = problem.max_normal_force
    least = problem.min_normal_force
    status, values, iterations, solver = solve(qp, layout, target, bound, initial, least)
    padded = None if values is None else np.append(values, 0.0)
    answer = _make_solution(layout, ForceObjective.MIN_SUM_SQUARES, status, padded, target,
                            iterations, time.perf_counter() - start, solver)
    return _checked(answer, layout, bound, target, least)


class LinearizedBackend(ForceBackend):
    """
    'linearized': the 'min_sum_squares' QP over the inner pyramids, built once.

    It honours the friction margin (the pyramids of the lowered cones) and the minimum normal
    force; its optimum is unique already, so an optimum tolerance (a 'min_max_force' option)
    does not apply to it.
    """

    name = 'linearized'

    def __init__(self, problem: ForceProblem) -> None:
        super().__init__(problem)
        if problem.objective is not ForceObjective.MIN_SUM_SQUARES:
            raise InvalidInputError(f'solver linearized solves the objective min_sum_squares '
                                    f'only, got {problem.objective.value!r}')
        self._qp = build(problem.cone_grasp, problem.layout, problem.cone_edges,
                         problem.max_normal_force)

    def solve(self, target: FloatArray, start: float) -> ForceSolution:
        """Solve the QP for the wrench (no warm start: the answer never depends on history)."""
        return solution(self.problem, self._qp, target, None, start)

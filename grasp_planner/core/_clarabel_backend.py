"""
The Clarabel backend of the force optimization: the exact SOCP, the reference answer.

Settings, the status map and the assembly of a :class:`ForceSolution` from Clarabel's result;
:class:`ClarabelBackend` builds the solver once per problem and updates its right-hand side per
wrench (the interior point backend keeps one for the solves it cannot decide).
"""

from __future__ import annotations

import time
from typing import Any, Optional

import clarabel
from grasp_planner.core._answer_check import (
    bound_was_lowered,
    near_lowered_bound,
    scaled_bound,
    solve_scale,
)
from grasp_planner.core._force_backend import ForceBackend, ForceProblem
from grasp_planner.core._force_problem import (
    _checked,
    _Layout,
    _make_solution,
    _Socp,
    ForceObjective,
    ForceSolution,
    SolveStatus,
)
from grasp_planner.core._typing import FloatArray
from grasp_planner.core.errors import SolverError
import numpy as np

#: Clarabel tolerances (absolute and relative duality gap, feasibility, infeasibility
#: certificates) and iteration limit used by every exact solve.
CLARABEL_TOLERANCE = 1e-8
CLARABEL_MAX_ITERATIONS = 200


def _clarabel_settings() -> Any:
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    # Presolve only drops rows with infinite bounds (there are none) but forbids data updates.
    settings.presolve_enable = False
    settings.max_iter = CLARABEL_MAX_ITERATIONS
    settings.tol_gap_abs = CLARABEL_TOLERANCE
    settings.tol_gap_rel = CLARABEL_TOLERANCE
    settings.tol_feas = CLARABEL_TOLERANCE
    settings.tol_infeas_abs = CLARABEL_TOLERANCE
    settings.tol_infeas_rel = CLARABEL_TOLERANCE
    return settings


def _clarabel_status_map() -> dict[Any, SolveStatus]:
    status = clarabel.SolverStatus
    return {
        status.Solved: SolveStatus.OPTIMAL,
        status.AlmostSolved: SolveStatus.INACCURATE,
        status.PrimalInfeasible: SolveStatus.INFEASIBLE,
        status.AlmostPrimalInfeasible: SolveStatus.INFEASIBLE,
        status.MaxIterations: SolveStatus.MAX_ITERATIONS,
        status.NumericalError: SolveStatus.NUMERICAL_ERROR,
        status.InsufficientProgress: SolveStatus.NUMERICAL_ERROR,
    }


def _new_solver(socp: _Socp, rhs: FloatArray) -> Any:
    try:
        p_matrix, a_matrix = socp.csc_matrices()
        return clarabel.DefaultSolver(p_matrix, socp.q, a_matrix, rhs, socp.cones,
                                      _clarabel_settings())
    except Exception as error:  # noqa: B902 - Clarabel raises plain exceptions
        raise SolverError(f'Clarabel rejected the problem: {error}') from error


def _clarabel_solution(layout: _Layout, objective: ForceObjective,
                       statuses: dict[Any, SolveStatus], result: Any, wrench: FloatArray,
                       elapsed: float, scale: float = 1.0,
                       iterations: Optional[int] = None) -> ForceSolution:
    """
    Assemble the solution of a Clarabel result for ``wrench / scale`` (x times scale).

    ``iterations`` defaults to the result's.
    """
    status = statuses.get(result.status, SolveStatus.FAILED)
    padded = None
    if status in (SolveStatus.OPTIMAL, SolveStatus.INACCURATE):
        values = result.x[:layout.num_variables]
        values.append(0.0)
        with np.errstate(over='ignore'):
            padded = np.array(values, dtype=np.float64) * scale
    return _make_solution(layout, objective, status, padded, wrench,
                          result.iterations if iterations is None else iterations, elapsed)


class ClarabelBackend(ForceBackend):
    """
    Clarabel on the exact SOCP: the reference, bit for bit the answer of ``optimize_forces``.

    The solver (its KKT structure) is built once, in the constructor or with ``eager`` False
    on the first solve; each solve overwrites the wrench rows (and the bound and minimum
    normal force rows) of its right-hand side in place (``DefaultSolver.update(b=...)``).
    With an optimum tolerance the problem's secondary SOCP is solved after the min-max
    optimum, its cap row set to ``(1 + tolerance)`` times that optimum.
    """

    name = 'clarabel'

    def __init__(self, problem: ForceProblem, eager: bool = True) -> None:
        super().__init__(problem)
        self._statuses = _clarabel_status_map()
        self._solvers: dict[bool, Any] = {}
        if eager:
            self._clarabel(False)
            if problem.secondary is not None:
                self._clarabel(True)

    def solve(self, target: FloatArray, start: float) -> ForceSolution:
        """
        Solve with Clarabel for ``w / s`` (``solve_scale``, the bound alike); scale, check.

        A bound lowered for the solve (see :data:`BOUND_SCALE_LIMIT`) that the answer comes
        near, or an infeasible answer with it, is solved again with the full bound.
        """
        problem = self.problem
        layout = problem.layout
        least = problem.min_normal_force
        scale = solve_scale(target, least)
        if scale == 0.0:
            return _make_solution(layout, problem.objective, SolveStatus.OPTIMAL,
                                  np.zeros(layout.num_variables + 1), target, 0,
                                  time.perf_counter() - start)
        bound = problem.max_normal_force
        result = self._run(False, target, scale, False)
        iterations = result.iterations
        full = False
        if bound_was_lowered(bound, scale):
            status = self._statuses.get(result.status, SolveStatus.FAILED)
            normal = np.append(result.x[:layout.num_variables], 0.0)[layout.force_index[:, 2]]
            if status not in (SolveStatus.OPTIMAL, SolveStatus.INACCURATE) or (
                    near_lowered_bound(normal, 1.0)):
                full = True
                result = self._run(False, target, scale, True)
                iterations += result.iterations
        if problem.secondary is not None and (
                self._statuses.get(result.status) is SolveStatus.OPTIMAL):
            # The cap: (1 + tolerance) times the optimum J* (the epigraph variable s).
            cap = (1.0 + problem.optimum_tolerance) * float(result.x[layout.num_variables])
            unique = self._run(True, target, scale, full, cap)
            iterations += unique.iterations
            # The secondary problem contains the optimum: a failure there keeps the optimum.
            if self._statuses.get(unique.status) is SolveStatus.OPTIMAL:
                result = unique
        solution = _clarabel_solution(layout, problem.objective, self._statuses, result,
                                      target, time.perf_counter() - start, scale, iterations)
        return _checked(solution, layout, bound, target, least)

    def _run(self, secondary: bool, target: FloatArray, scale: float, full: bool,
             cap: float = 0.0) -> Any:
        """Write the scaled wrench (bound, F, cap) rows of b, solve; return Clarabel's result."""
        problem = self.problem
        socp = problem.secondary if secondary else problem.socp
        assert socp is not None
        rows = [np.arange(socp.wrench_rows, dtype=np.intp)]
        values = [target / scale]
        bound = scaled_bound(problem.max_normal_force, scale, full)
        if bound is not None:
            rows.append(np.asarray(socp.bound_rows, dtype=np.intp))
            values.append(np.full(len(socp.bound_rows), bound))
        if problem.min_normal_force > 0.0:
            rows.append(np.asarray(socp.normal_rows, dtype=np.intp))
            values.append(np.full(len(socp.normal_rows), -problem.min_normal_force / scale))
        if socp.cap_row is not None:
            rows.append(np.array([socp.cap_row], dtype=np.intp))
            values.append(np.array([cap]))
        solver = self._clarabel(secondary)
        try:
            solver.update(b=(np.concatenate(rows), np.concatenate(values)))
            return solver.solve()
        except Exception as error:  # noqa: B902 - Clarabel raises plain exceptions
            raise SolverError(f'Clarabel failed: {error}') from error

    def _clarabel(self, secondary: bool) -> Any:
        """Return the Clarabel solver of the problem (or its secondary), built on first use."""
        if secondary not in self._solvers:
            socp = self.problem.secondary if secondary else self.problem.socp
            assert socp is not None
            solver = _new_solver(socp, socp.b)
            if not solver.is_data_update_allowed():
                raise SolverError('Clarabel does not allow data updates with these settings')
            self._solvers[secondary] = solver
        return self._solvers[secondary]

"""
The compiled interior point backend of the force optimization: the reduced problem and its kernel.

:func:`_reduced_problem` eliminates the equality rows of the SOCP once per grasp and packs the
result into the flat arrays that :mod:`grasp_planner.core._socp_ipm` reads (their order is
that module's header); :class:`_InteriorPointKernel` imports that numba kernel once per
process on a background thread. :class:`InteriorPointBackend` ('interior_point') waits for the
kernel in its constructor, :class:`AutoBackend` ('auto') does not and answers with Clarabel
until it is loaded; both hand what the kernel cannot decide to a :class:`ClarabelBackend`.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Optional

from grasp_planner.core._answer_check import ANSWER_TOLERANCE, BOUND_SCALE_LIMIT
from grasp_planner.core._clarabel_backend import CLARABEL_TOLERANCE, ClarabelBackend
from grasp_planner.core._force_backend import ForceBackend, ForceProblem
from grasp_planner.core._force_problem import (
    _built_solution,
    _dense,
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

#: Stopping tolerance of ForceOptimizer's interior point method: primal and dual residuals
#: (relative to their largest term), as Clarabel's.
INTERIOR_POINT_TOLERANCE = CLARABEL_TOLERANCE
#: Its duality gap s'z at the optimum: at most this (absolute, on the problem scaled to
#: max_i |w_i| = 1) or this times the cost (relative). J of the returned forces is then within
#: about this of the optimum, relative: ten times inside the 1e-6 that ANSWER_TOLERANCE and the
#: agreement with Clarabel ask for, and one iteration fewer than Clarabel's 1e-8 (docs/core.md).
INTERIOR_POINT_GAP_TOLERANCE = 1e-7
#: When the method cannot go on (a singular Newton system, the iteration limit), its last
#: iterate still counts as optimal at this tolerance.
INTERIOR_POINT_REDUCED_TOLERANCE = CLARABEL_TOLERANCE
#: A dual iterate z with ||G'z|| at most this times -h'z certifies infeasibility: every
#: feasible point has forces of more than 1e9 times max_i |w_i| (the kernel solves every wrench
#: at max_i |w_i| = 1; this is the 1e-10 it had with wrenches of 10 N solved unscaled).
INFEASIBILITY_CERTIFICATE_TOLERANCE = 1e-9
#: A wrench whose part outside the range of the wrench equation exceeds this fraction of
#: max(1, ||w||) is infeasible without a solve.
CONSISTENCY_TOLERANCE = 1e-9
#: Interior point iterations before Clarabel takes over (read at each backend's set-up).
INTERIOR_POINT_MAX_ITERATIONS = 60
#: Singular values of the wrench equation below this fraction of the largest count as zero.
RANK_TOLERANCE = 1e-10

_IPM_OBJECTIVES = {
    ForceObjective.MIN_MAX_FORCE: 0,
    ForceObjective.MIN_SUM_SQUARES: 1,
    ForceObjective.FEASIBILITY: 2,
}


def _pack(cone_matrix: Any, cone_offset: Any, wrench_map: Any, hessian: Any, cost: Any,
          cost_map: Any, constant_map: Any, start: Any, start_map: Any, null_basis: Any,
          particular: Any, equality: Any, outputs: Any, nonnegative: int, soc_dims: Any,
          force_index: Any, torsion_index: Any, objective: int, friction: Any = (),
          torsional_friction: Any = (), bound: Optional[float] = None,
          max_iterations: int = 60) -> tuple[Any, Any]:
    """
    Pack one reduced problem into the float and integer arrays that _socp_ipm.solve reads.

    Parameters
    ----------
    cone_matrix : (m, n) float
        G of the reduced problem: rows nonnegative first, then each second-order cone.
    cone_offset : (m,) float
        h0: the normal bound in the bound rows, 0 elsewhere (the kernel scales it by 1 / s).
    wrench_map : (m, nw) float
        Hw: ``h(w) = h0 - Hw w``.
    hessian : (n, n) float
        P (symmetric; zeros for a linear objective).
    cost : (n,) float
        c0.
    cost_map : (n, nw) float
        Cw: ``c(w) = c0 + Cw w``.
    constant_map : (nw, nw) float
        K of the objective's constant part ``w'K w`` (the cost of x_p), for relative gaps.
    start : (2, n + 2m) float
        The starting point ``(y, s, z) = a start[0] + start[1] + start_map w`` for ``h0`` times
        ``a`` (the kernel's bound scale), before s and z are shifted into K (linear in
        (h, c): see :func:`_starting_point`).
    start_map : (n + 2m, nw) float
        Its linear part.
    null_basis : (V, n_null) float
        The null-space basis of the equality rows on the V contact variables; the reduced
        variables are its coefficients followed by the epigraph variable, if any.
    particular : (V, nw) float
        ``x_p(w) = particular @ w``.
    equality : (ne, V) float
        The equality rows E (wrench rows first, then rows fixing variables to zero).
    outputs : (6k + nw, V + 1) float
        Maps the padded contact variables to object-frame forces, torsions and G f.
    nonnegative : int
        l, the number of nonnegative rows.
    soc_dims : sequence of int
        The dimensions of the second-order cones, in row order.
    force_index : (k, 3) int
        Indices into the padded contact variables of each contact's (x, y, z) force.
    torsion_index : (k,) int
        Indices into the padded contact variables of each contact's torsion.
    objective : int
        0 ('min_max_force'), 1 ('min_sum_squares') or 2 ('feasibility').
    friction, torsional_friction : (k,) float
        mu_i and gamma_i (0 unless soft finger), for the check of the answer.
    bound : float or None [N]
        The normal bound, for the check of the answer and the scaling of h0.
    max_iterations : int
        Iterations before the kernel gives up (then Clarabel answers).

    Returns
    -------
    (floats, ints) : (float64 array, int64 array)

    """
    g = np.ascontiguousarray(cone_matrix, dtype=np.float64)
    m, n = g.shape
    dims = np.asarray(soc_dims, dtype=np.int64)
    tolerances = [INTERIOR_POINT_TOLERANCE, INTERIOR_POINT_REDUCED_TOLERANCE,
                  INFEASIBILITY_CERTIFICATE_TOLERANCE, CONSISTENCY_TOLERANCE, ANSWER_TOLERANCE,
                  BOUND_SCALE_LIMIT, INTERIOR_POINT_GAP_TOLERANCE]
    count = np.asarray(force_index).shape[0]
    mu = np.zeros(count) + np.asarray(friction, dtype=np.float64)
    gamma = np.zeros(count) + np.asarray(torsional_friction, dtype=np.float64)
    floats = np.concatenate([
        tolerances, g.ravel(), np.ravel(cone_offset), np.ravel(wrench_map), np.ravel(hessian),
        np.ravel(cost), np.ravel(cost_map), np.ravel(constant_map), np.ravel(start),
        np.ravel(start_map), np.ravel(null_basis),
        np.ravel(particular), np.ravel(equality), np.ravel(outputs), mu, gamma,
        [0.0 if bound is None else bound],
    ]).astype(np.float64)
    # The header in the order of _socp_ipm's _M, _N, _VARS, _NW, _K, _NE, _NL, _NSOC, _OBJ,
    # _ITER, _NULL.
    header = [m, n, np.asarray(null_basis).shape[0], np.asarray(particular).shape[1], count,
              np.asarray(equality).shape[0], nonnegative, dims.shape[0], objective,
              max_iterations, np.asarray(null_basis).shape[1]]
    ints = np.concatenate([np.asarray(header, dtype=np.int64), dims,
                           np.ravel(force_index), np.ravel(torsion_index)]).astype(np.int64)
    return floats, ints


def _starting_point(cone_matrix: Any, hessian: Any, cone_offset: Any, cost: Any,
                    quadratic: bool) -> Any:
    """
    Return CVXOPT's starting point ``(y, s, z)`` before the shift into K; linear in (h, c).

    For a linear objective the least-squares primal point ``y = G^+ h``, ``s = h - G y`` and
    the least-norm dual point of ``G'z = -c``; for a quadratic one the solution of
    ``[P G'; G -I][y; z] = [-c; h]`` with ``s = -z``. Pseudo-inverses, so a rank-deficient G
    still gives a point.

    Parameters
    ----------
    cone_matrix : (m, n) float
        G.
    hessian : (n, n) float
        P.
    cone_offset : (m,) or (m, j) float
        h (columns for several right-hand sides).
    cost : (n,) or (n, j) float
        c.
    quadratic : bool
        Whether P is used.

    Returns
    -------
    (n + 2m,) or (n + 2m, j) float

    """
    g = np.asarray(cone_matrix, dtype=np.float64)
    h = np.asarray(cone_offset, dtype=np.float64)
    c = np.asarray(cost, dtype=np.float64)
    if quadratic:
        y = np.linalg.pinv(hessian + g.T @ g) @ (g.T @ h - c)
        z = g @ y - h
        s = -z
    else:
        inverse = np.linalg.pinv(g)
        y = inverse @ h
        s = h - g @ y
        z = -inverse.T @ c
    return np.concatenate([y, s, z])


def _reduced_problem(socp: _Socp, layout: _Layout, objective: ForceObjective,
                     bound: Optional[float] = None,
                     max_iterations: int = 60) -> Any:
    """
    Eliminate the equality rows of the SOCP; return the packed problem of _socp_ipm.

    The contact variables are ``x = x_p(w) + N y``: N an orthonormal basis of the null space of
    the equality rows E (the wrench equation and the rows fixing variables to 0), ``x_p =
    E^+ [w; 0]`` (pseudo-inverse, SVD). The cone rows ``b - A x`` then become ``h(w) - G y``
    with h linear in w, and so does the linear cost of the sum of squares.
    """
    num_vars = socp.q.shape[0]
    dense = _dense(socp.A, (socp.b.shape[0], num_vars))
    total = layout.num_variables
    zero = socp.zero_rows
    equality = dense[:zero, :total]
    keep = np.ones(dense.shape[0] - zero, dtype=bool)
    keep[list(socp.implied_rows)] = False
    cones = dense[zero:][keep]
    cone_rhs = socp.b[zero:][keep]
    u, singular, vt = np.linalg.svd(equality)
    rank = int(np.count_nonzero(singular > RANK_TOLERANCE * singular[0])) if (
        singular.size and singular[0] > 0.0) else 0
    null = vt[rank:].T.copy()
    inverse = vt[:rank].T @ (u[:, :rank].T / singular[:rank, np.newaxis])
    particular = inverse[:, :socp.wrench_rows].copy()
    # Rows beyond the wrench rows each fix one variable to 0: make those components exact.
    fixed = np.nonzero(np.any(equality[socp.wrench_rows:] != 0.0, axis=0))[0]
    null[fixed] = 0.0
    particular[fixed] = 0.0
    extra = dense.shape[1] - total   # the epigraph variable, if any
    basis = np.zeros((dense.shape[1], null.shape[1] + extra))
    basis[:total, :null.shape[1]] = null
    basis[total:, null.shape[1]:] = np.eye(extra)
    hessian = _dense(socp.P, (num_vars, num_vars))
    hessian = hessian + np.triu(hessian, 1).T
    g = cones @ basis
    h0 = cone_rhs
    hw = cones[:, :total] @ particular
    p = basis.T @ hessian @ basis
    c0 = basis.T @ socp.q
    cw = basis.T @ hessian[:, :total] @ particular
    quadratic = objective is ForceObjective.MIN_SUM_SQUARES
    # One call for the parts of h0 and c0 and the linear part (a column per wrench component):
    # the kernel scales h0 (the bound) with the wrench.
    zeros_h = np.zeros((h0.shape[0], 1))
    zeros_c = np.zeros((c0.shape[0], 1))
    point = _starting_point(g, p, np.column_stack([h0, zeros_h, -hw]),
                            np.column_stack([zeros_c, c0, cw]), quadratic)
    start = point[:, :2].T.copy()
    start_map = point[:, 2:].copy()
    return _pack(
        g, h0, hw, p, c0, cw, 0.5 * particular.T @ hessian[:total, :total] @ particular, start,
        start_map, null, particular, equality, layout.outputs,
        socp.nonnegative_rows - len(socp.implied_rows),
        socp.soc_dims, layout.force_index, layout.torsion_index, _IPM_OBJECTIVES[objective],
        layout.friction, layout.torsional_friction, bound, max_iterations)


class _InteriorPointKernel:
    """
    The compiled interior point kernel, imported once per process on a background thread.

    Importing :mod:`grasp_planner.core._socp_ipm` imports numba and compiles the kernel or
    loads it from numba's on-disk cache (the times are in
    :func:`grasp_planner.core.load_force_kernel`). The thread keeps that away from the
    callers: until it is done, 'auto' optimizers solve with Clarabel.
    Process-wide state, like the core's other caches (the compiled wrench hull and search
    kernels, the SOCP rows of each contact structure in ``_force_problem``): each holds what
    it computed once, never an input or a result.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._solve: Any = None
        self._error: Optional[BaseException] = None

    def state(self) -> str:
        """Return 'loaded', 'loading' or 'unavailable' (and start loading it)."""
        if not self._ready.is_set():
            self._start()
            if not self._ready.is_set():
                return 'loading'
        return 'unavailable' if self._solve is None else 'loaded'

    def get(self) -> Any:
        """Return the kernel if it is loaded, else None (and start loading it)."""
        if self._ready.is_set():
            return self._solve
        self._start()
        return None

    def wait(self, timeout: Optional[float] = None) -> Any:
        """Return the kernel, waiting for it; raise SolverError if it cannot be loaded."""
        self._start()
        if not self._ready.wait(timeout):
            raise SolverError(f'the interior point kernel was not compiled in {timeout} s')
        if self._solve is None:
            raise SolverError(f'the interior point kernel is unavailable: {self._error}') from (
                self._error)
        return self._solve

    def _start(self) -> None:
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._load, daemon=True,
                                                name='grasp_planner_interior_point')
                self._thread.start()

    def _load(self) -> None:
        try:
            from grasp_planner.core import _socp_ipm

            self._solve = _socp_ipm.solve
        except Exception as error:  # noqa: B902 - numba and its compiler raise anything
            self._error = error
        finally:
            self._ready.set()


#: The kernel of every interior point backend of the process.
_KERNEL = _InteriorPointKernel()


class InteriorPointBackend(ForceBackend):
    """
    The compiled interior point method on the reduced problem, Clarabel for what it leaves.

    The constructor reduces the problem (:func:`_reduced_problem`) and waits for the kernel
    (SolverError when it cannot be loaded). A solve the kernel cannot decide (status 2) goes
    to a Clarabel backend built on first use, and counts in :attr:`fallbacks`. The kernel
    solves problem 5.5 with a friction margin (its cones are data); a minimum normal force or
    the unique target is not in the kernel: such a problem is Clarabel's at every solve
    (``ForceSolution.solver`` says so), not a fallback.
    """

    name = 'interior_point'
    #: Whether the constructor waits for the kernel ('auto' does not).
    waits = True

    def __init__(self, problem: ForceProblem) -> None:
        super().__init__(problem)
        self._fallback = ClarabelBackend(problem, eager=False)
        self._delegated = problem.min_normal_force > 0.0 or problem.secondary is not None
        self._kernel: Any = None
        if self._delegated:
            return
        self._data = _reduced_problem(problem.socp, problem.layout, problem.objective,
                                      problem.max_normal_force, INTERIOR_POINT_MAX_ITERATIONS)
        self._floats, self._ints = self._data
        self._count = problem.layout.num_contacts
        self._output_size = 10 * self._count + 2
        self._kernel = _KERNEL.wait() if self.waits else _KERNEL.get()

    def solve(self, target: FloatArray, start: float) -> ForceSolution:
        """Run the kernel (once it is loaded); Clarabel answers what it does not decide."""
        kernel = self._kernel
        if kernel is None:
            # Delegated problems never run the kernel; 'auto' looks for it until it is loaded.
            if not self._delegated:
                kernel = self._kernel = _KERNEL.get()
            if kernel is None:
                return self._fallback.solve(target, start)
        out = np.empty(self._output_size)
        status, iterations = kernel(self._floats, self._ints, np.ascontiguousarray(target),
                                    out)
        if status == 0:
            return self._solution(out, iterations, start)
        if status == 1:
            return _make_solution(self.problem.layout, self.problem.objective,
                                  SolveStatus.INFEASIBLE, None, target, iterations,
                                  time.perf_counter() - start, 'interior_point')
        self.fallbacks += 1
        return self._fallback.solve(target, start)

    def _solution(self, out: FloatArray, iterations: int, start: float) -> ForceSolution:
        """Wrap the kernel's output (forces, world forces and torsion, torsion, J, residual)."""
        count = self._count
        out.setflags(write=False)
        blocks = out[:9 * count].reshape(3, count, 3)
        objective = out.item(10 * count)
        residual = out.item(10 * count + 1)
        return _built_solution(
            SolveStatus.OPTIMAL, blocks[0], out[9 * count:10 * count], blocks[1], blocks[2],
            objective, residual, int(iterations), time.perf_counter() - start,
            'interior_point')


class AutoBackend(InteriorPointBackend):
    """'auto': the interior point backend without the wait; Clarabel until the kernel loads."""

    name = 'auto'
    waits = False

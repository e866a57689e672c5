"""
Grasp force optimization (section 5.3, problem 5.5; Boyd and Wegbreit 2007).

Find contact forces f_1..f_k that apply a requested wrench ``w`` to the object::

    minimize    J(f_1, ..., f_k)
    subject to  ||(f_x, f_y)|| <= mu_i f_z,  f_z >= 0       (exact friction cone, per contact)
                |tau_n| <= gamma_i f_z                       (soft finger torsion)
                f_z <= max_normal_force                      (optional limit C)
                G f = w                                      (wrench equation, exact)

with ``J = max_i ||f_i||`` ('min_max_force', the default), ``sum_i ||f_i||^2``
('min_sum_squares') or ``0`` ('feasibility'). ``||f_i||`` is the norm of the 3 force
components; the soft-finger torsion is limited but never part of ``J``, since newtons and
newton metres do not add up. ``G`` is :func:`grasp_planner.core.wrench.grasp_map` with physical
torques (conventions in :mod:`grasp_planner.core`).

:func:`optimize_forces` solves this second-order cone program exactly with Clarabel, the
reference. :class:`ForceOptimizer` sets it up once per grasp and re-solves it for many wrenches,
by default with a compiled interior point method (:mod:`grasp_planner.core._socp_ipm`, numba)
that hands what it cannot decide to Clarabel; :func:`load_force_kernel` loads that kernel ahead
of the first optimizer. :func:`optimize_forces_linearized` solves the sum-of-squares problem
over the inner pyramidal cone with OSQP: an approximation (see its docstring). Each solver
choice is a backend behind one problem type (:mod:`grasp_planner.core._force_backends`).
The keywords ``friction_margin``, ``min_normal_force`` and ``optimum_tolerance`` make targets
that survive execution (a margin inside the cones, a least normal force, the unique target):
see :class:`ForceOptimizer`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Optional, Union

from grasp_planner.core import _fast_hull, _interior_point
from grasp_planner.core._clarabel_backend import (  # noqa: F401 - re-exported
    _clarabel_settings,
    _clarabel_solution,
    _clarabel_status_map,
    _new_solver,
    clarabel,
    CLARABEL_MAX_ITERATIONS,
    CLARABEL_TOLERANCE,
)
from grasp_planner.core._force_backend import force_problem, ForceProblem  # noqa: F401
from grasp_planner.core._force_backends import (  # noqa: F401 - re-exported
    BACKENDS,
    check_solver as _check_solver,
    ForceSolver,
    new_backend,
    resolve_solver,
)
from grasp_planner.core._force_problem import (  # noqa: F401 - re-exported
    _build_socp,
    _check_grasp,
    _check_max_normal_force,
    _check_objective,
    _check_wrench,
    _checked,
    _csc,
    _Layout,
    _layout,
    _make_solution,
    ForceObjective,
    ForceSolution,
    IMPLIED_NORMAL_FRICTION,
    SolveStatus,
)
from grasp_planner.core._interior_point import (  # noqa: F401 - re-exported
    _InteriorPointKernel,
    _KERNEL,
    _reduced_problem,
    CONSISTENCY_TOLERANCE,
    INFEASIBILITY_CERTIFICATE_TOLERANCE,
    INTERIOR_POINT_GAP_TOLERANCE,
    INTERIOR_POINT_MAX_ITERATIONS,
    INTERIOR_POINT_REDUCED_TOLERANCE,
    INTERIOR_POINT_TOLERANCE,
    RANK_TOLERANCE,
)
from grasp_planner.core._linearized import (  # noqa: F401 - re-exported
    OSQP_MAX_ITERATIONS,
    OSQP_TOLERANCE,
)
from grasp_planner.core._typing import ArrayLike
from grasp_planner.core.contact import Grasp
from grasp_planner.core.errors import InvalidInputError
import numpy as np


def load_force_kernel(timeout: Optional[float] = None) -> float:
    """
    Load the compiled interior point kernel of :class:`ForceOptimizer` now; return the wait.

    The default ``ForceOptimizer(grasp)`` waits for this kernel in its constructor: about
    0.6 s once per process from numba's on-disk cache, about 20 s when the cache is cold (once
    per installation, and again after a change of :mod:`grasp_planner.core._socp_ipm`). Call
    this at start-up (the node does) so that the first plan does not pay it. Later calls, and
    the optimizers built after it, return at once. Importing :mod:`grasp_planner.core` does
    not import numba: only this function, an optimizer with ``solver='interior_point'`` or
    ``'auto'`` starts loading it (on a background thread, once per process). This function
    also starts loading the compiled wrench hull of :func:`evaluate_grasp` on a thread of its
    own, without waiting for it (until it is loaded, evaluate_grasp uses qhull).

    Parameters
    ----------
    timeout : float or None [s]
        The longest wait, >= 0; None waits until the kernel is loaded. When it runs out the
        loading goes on in the background and a later call can succeed.

    Returns
    -------
    float [s]
        The time this call waited (0 or nearly so once the kernel is loaded).

    Raises
    ------
    InvalidInputError
        naming 'timeout' for a negative or non-finite value.
    SolverError
        when the timeout runs out first, or the kernel cannot be loaded (numba missing, or
        its compiler failed); the cause is chained.

    """
    if timeout is not None:
        if (isinstance(timeout, bool) or not isinstance(timeout, (int, float))
                or not math.isfinite(timeout) or timeout < 0.0):
            raise InvalidInputError(
                f'timeout must be None or a finite number >= 0 [s], got {timeout!r}')
        timeout = float(timeout)
    start = time.perf_counter()
    # The compiled wrench hull of evaluate_grasp loads on a thread of its own (not waited for).
    _fast_hull.KERNELS.start()
    _interior_point._KERNEL.wait(timeout)
    return time.perf_counter() - start


def force_kernel_state() -> str:
    """
    Say whether the compiled interior point kernel is usable, without waiting for it.

    Starts loading it on its background thread (as :func:`load_force_kernel` does) when that
    has not begun.

    Returns
    -------
    str
        'loaded' (``solver='interior_point'`` optimizers build at once), 'loading' (compiling
        or reading numba's cache) or 'unavailable' (numba missing or its compiler failed).

    """
    return _interior_point._KERNEL.state()


class ForceOptimizer:
    """
    Problem 5.5 for one grasp, set up once and re-solved for many wrenches.

    With ``solver='interior_point'`` (the default) or 'auto' the constructor eliminates the
    wrench equation once: the contact variables are ``x = x_p(w) + N y`` with N an orthonormal
    basis of the null space of the equality rows (SVD) and ``x_p`` the pseudo-inverse solution,
    linear in w. That leaves a cone program in y of half the size, with data linear in w and
    the same exact cones as
    :func:`optimize_forces` (second-order friction cones, torsion limits, the normal bound; the
    row f_z >= 0 that a friction cone with mu >= :data:`IMPLIED_NORMAL_FRICTION` implies is
    left out). :meth:`solve` runs a compiled primal-dual interior point method on it
    (:mod:`grasp_planner.core._socp_ipm`, the algorithm of CVXOPT's ``coneqp``) to
    :data:`INTERIOR_POINT_TOLERANCE`, Clarabel's tolerance, on the residuals and to
    :data:`INTERIOR_POINT_GAP_TOLERANCE` (1e-7) on the duality gap, so its optimum J equals that
    of :func:`optimize_forces` to about 1e-7 relative, and ``G f = w`` holds to rounding. It
    answers 'optimal', or 'infeasible' on a Farkas certificate (or for a wrench outside the
    range of the grasp map). When it cannot decide (iteration limit, a singular Newton system),
    the same problem goes to Clarabel: :attr:`fallback_count` counts those solves. Each solve
    starts cold (interior point methods gain little from warm starts), so an answer never
    depends on earlier calls. ``ForceSolution.solver`` says who answered.

    ``solver`` chooses: 'interior_point' (the default) as above. Its constructor waits for the
    compiled kernel (the wait is in :func:`load_force_kernel`, which takes it at a time of the
    caller's choosing). 'auto' the same once the kernel is loaded, and Clarabel until then
    (the first such optimizer of a process starts loading it on a background thread, so which
    solver answers depends on timing). 'clarabel' builds the Clarabel solver once and
    overwrites the wrench rows of its right-hand side in place (``DefaultSolver.update(b=...)``)
    on every solve, bit for bit the answer of :func:`optimize_forces`, the reference. The
    interior point method's optimum equals Clarabel's to 1e-6 and better, but where the
    optimal forces are not unique (the contacts other than the most loaded one for
    'min_max_force', and to about sqrt(1e-7 J) for 'min_sum_squares') the two solvers return
    different optimal points: forces that are both optimal, not bit for bit those of
    :func:`optimize_forces`.

    Parameters
    ----------
    grasp : Grasp
        Its contact models, friction and torsional friction define the cones.
    objective : str or ForceObjective
        'min_max_force' (default), 'min_sum_squares' or 'feasibility', as in
        :func:`optimize_forces`.
    max_normal_force : float or None [N]
        Per-contact bound on f_z, > 0; None for unbounded (the node maps its parameter value 0
        to None).
    solver : str or ForceSolver
        'interior_point' (default), 'auto', 'clarabel' or 'linearized' (objective
        'min_sum_squares' only: each solve is :func:`optimize_forces_linearized`).
    cone_edges : int
        m >= 3, the edges per linearized cone of 'linearized' (unused otherwise).
    friction_margin : float
        In [0, 1): plan inside the cones of ``(1 - friction_margin) mu`` (and torsion limits
        of ``(1 - friction_margin) gamma``); 0, the default, is the exact cone.
    min_normal_force : float [N]
        F >= 0: every contact's normal force ``f_z >= F`` (0 by default). Above
        ``max_normal_force`` the solves are 'infeasible'. With F > 0 the answer for ``a w``
        is no longer ``a`` times that for w.
    optimum_tolerance : float
        tau >= 0. With 'min_max_force' and tau > 0 each solve answers the unique target: the
        forces of least ``sum_i ||f_i||^2 + (lambda tau_i)^2`` (lambda the grasp's torque
        scale) among those with ``max_i ||f_i|| <= (1 + tau) J*``, J* the min-max optimum
        (two solves; continuous in the wrench, independent of the contacts' order). 0, the
        default, answers the exact optimum; other objectives ignore it ('min_sum_squares' is
        unique already). docs/core.md, "Targets that survive execution".

    The 'interior_point' and 'auto' kernels solve the friction margin themselves; with a
    minimum normal force or the unique target every solve is Clarabel's. 'linearized'
    takes the margin and the minimum normal force.

    Raises
    ------
    InvalidInputError
        (a ValueError) naming 'grasp', 'objective', 'max_normal_force', 'solver',
        'cone_edges', 'friction_margin', 'min_normal_force' or 'optimum_tolerance'.
    SolverError
        when Clarabel rejects the problem data, or for 'interior_point' when the kernel cannot
        be loaded (see :func:`load_force_kernel`).

    Notes
    -----
    The optimizer holds mutable state (the Clarabel solver it builds for a fallback, the
    fallback count): use one instance per thread. The compiled kernel releases the GIL. numba
    caches it in ``NUMBA_CACHE_DIR`` when that is set, else in ``__pycache__`` beside its
    module, or in numba's user-wide cache directory (``~/.cache/numba``) when that is
    read-only (a system-wide install).

    """

    def __init__(self, grasp: Grasp, objective: Union[ForceObjective, str] = 'min_max_force',
                 max_normal_force: Optional[float] = None, *,
                 solver: Union[ForceSolver, str] = 'interior_point',
                 cone_edges: int = 8, friction_margin: float = 0.0,
                 min_normal_force: float = 0.0, optimum_tolerance: float = 0.0) -> None:
        grasp = _check_grasp(grasp)
        objective = _check_objective(objective)
        max_normal_force = _check_max_normal_force(max_normal_force)
        self._solver_choice = _check_solver(solver)
        self._problem = force_problem(grasp, objective, max_normal_force, cone_edges,
                                      friction_margin, min_normal_force, optimum_tolerance)
        self._backend = BACKENDS[self._solver_choice](self._problem)
        # Read once: solve is the repeated call.
        self._wrench_dim = self._problem.wrench_dim
        self._backend_solve = self._backend.solve

    @property
    def grasp(self) -> Grasp:
        """The grasp the optimizer was built for."""
        return self._problem.grasp

    @property
    def objective(self) -> ForceObjective:
        """The objective J."""
        return self._problem.objective

    @property
    def max_normal_force(self) -> Optional[float]:
        """Per-contact normal force bound [N], None when unbounded."""
        return self._problem.max_normal_force

    @property
    def problem(self) -> ForceProblem:
        """The problem the backend solves (options checked, friction margin applied)."""
        return self._problem

    @property
    def solver(self) -> ForceSolver:
        """The solver choice made in the constructor."""
        return self._solver_choice

    @property
    def fallback_count(self) -> int:
        """How many solves the interior point method could not decide and left to Clarabel."""
        return self._backend.fallbacks

    def solve(self, wrench: ArrayLike) -> ForceSolution:
        """
        Solve for the contact forces that apply ``wrench`` to the object.

        Parameters
        ----------
        wrench : (n,) float [N, N m]
            The wrench the contacts must apply about the centre of mass, in the object frame,
            force first; n = 6, or 3 in the plane. To hold the object against an external
            wrench w_ext, pass -w_ext.

        Returns
        -------
        ForceSolution
            ``solver`` says which solver answered.

        Raises
        ------
        InvalidInputError
            naming 'wrench' for a wrong shape or non-finite values.
        SolverError
            when Clarabel raises.

        """
        target = _check_wrench(wrench, self._wrench_dim)
        return self._backend_solve(target, time.perf_counter())


def optimize_forces(grasp: Grasp, wrench: ArrayLike,
                    objective: Union[ForceObjective, str] = 'min_max_force',
                    max_normal_force: Optional[float] = None, *, friction_margin: float = 0.0,
                    min_normal_force: float = 0.0,
                    optimum_tolerance: float = 0.0) -> ForceSolution:
    """
    Solve grasp force optimization (problem 5.5) exactly, as a second-order cone program.

    Variables are the stacked contact-frame force variables of the grasp map (``[f_z]``,
    ``[f_x, f_y, f_z]``, planar ``[f_t, f_n]``, soft ``[f_x, f_y, f_z, tau_n]``) plus, for
    'min_max_force', an epigraph variable s. Constraints: ``G f = w`` (zero cone); per contact
    the friction cone ``(mu f_z, f_x, f_y)`` in a 3-dimensional second-order cone (planar: the
    exact two inequalities ``|f_t| <= mu f_n``; mu = 0: tangential forces fixed to 0),
    ``f_z >= 0``, the torsion limit ``|tau_n| <= gamma f_z`` as two inequalities,
    ``f_z <= max_normal_force`` when given, and for 'min_max_force' ``||f_i|| <= s``
    (a second-order cone; ``f_z <= s`` for a frictionless contact). Clarabel's settings:
    tolerances :data:`CLARABEL_TOLERANCE` (gap, feasibility, infeasibility),
    :data:`CLARABEL_MAX_ITERATIONS` iterations, no presolve.

    Parameters
    ----------
    grasp : Grasp
        The grasp; contact models, friction and torsional friction define the cones.
    wrench : (n,) float [N, N m]
        The wrench the contacts must apply about the centre of mass, in the object frame,
        force first; n = 6, or 3 in the plane. To hold against an external wrench w_ext, pass
        -w_ext.
    objective : str or ForceObjective
        'min_max_force' (J = max_i ||f_i||, the default), 'min_sum_squares'
        (J = sum_i ||f_i||^2, torsion excluded) or 'feasibility' (J = 0).
    max_normal_force : float or None [N]
        Per-contact bound on f_z, > 0; None for unbounded.
    friction_margin, min_normal_force, optimum_tolerance : float
        The targets' options, as for :class:`ForceOptimizer` (defaults: problem 5.5 as it
        stands).

    Returns
    -------
    ForceSolution
        Status 'optimal', 'infeasible' (zero forces) or a failure word (zero forces, except
        'inaccurate').

    Raises
    ------
    InvalidInputError
        naming 'grasp', 'wrench', 'objective' or 'max_normal_force'.
    SolverError
        when Clarabel raises.

    """
    grasp = _check_grasp(grasp)
    _check_wrench(wrench, grasp.wrench_dim)
    start = time.perf_counter()
    # The same path as a ForceOptimizer (build with zero wrench rows, update, solve), so both
    # give bit-identical answers.
    solution = ForceOptimizer(grasp, objective, max_normal_force, solver='clarabel',
                              friction_margin=friction_margin, min_normal_force=min_normal_force,
                              optimum_tolerance=optimum_tolerance).solve(wrench)
    return dataclasses.replace(solution, solve_time=time.perf_counter() - start)


# ---------------------------------------------------------------------------------------------
# Linearized cone QP with OSQP


def optimize_forces_linearized(grasp: Grasp, wrench: ArrayLike, cone_edges: int = 8,
                               max_normal_force: Optional[float] = None, *,
                               warm_start: Optional[ForceSolution] = None,
                               friction_margin: float = 0.0,
                               min_normal_force: float = 0.0) -> ForceSolution:
    """
    Approximate 'min_sum_squares' force optimization over linearized friction cones.

    Each 3D friction cone is replaced by its inscribed pyramid, the conic hull of its m edges
    (core conventions: unit normal component), written as its m facets (so the optimal forces
    are unique); the other rows are those of :func:`optimize_forces`: the exact torsion limit
    of a soft finger, the planar cones, ``f_z >= 0``, ``f_z <= max_normal_force`` when given
    and ``G f = w``. The QP minimizes ``sum_i ||f_i||^2`` (torsion excluded, as in
    :func:`optimize_forces`). A wrench with ``max_i |w_i| < 1`` is scaled up to 1 (the bound
    alike), so the answer for ``a w`` is ``a`` times that for ``w``; it is solved by OSQP
    through qpsolvers (tolerances :data:`OSQP_TOLERANCE`, :data:`OSQP_MAX_ITERATIONS`,
    polishing on). OSQP's answer is taken when it is polished and passes the check of the
    answer, or when its infeasibility certificate proves infeasibility; otherwise Clarabel
    solves the same QP (then ``solver`` is 'clarabel'). Every 'optimal' answer passes the
    check of :data:`ANSWER_TOLERANCE`, else it is 'inaccurate'.

    This is an APPROXIMATION of the exact problem. The pyramid is inscribed in the friction
    cone, so the QP can be infeasible when the exact cone problem is feasible, and its optimum
    is never below the exact 'min_sum_squares' optimum. The pyramid contains the exact cone of
    friction ``mu cos(pi / m)``, so the optimum is at most that cone's exact optimum. Planar
    cones have two exact edges and are not approximated.

    Parameters
    ----------
    grasp : Grasp
        The grasp.
    wrench : (n,) float [N, N m]
        The wrench the contacts must apply, as for :func:`optimize_forces`.
    cone_edges : int
        m >= 3, edges per 3D friction cone.
    max_normal_force : float or None [N]
        Per-contact bound on f_z, > 0; None for unbounded.
    warm_start : ForceSolution or None
        A previous solution for the same grasp: its forces and torsions are OSQP's initial
        guess.
    friction_margin, min_normal_force : float
        As for :class:`ForceOptimizer`: the pyramids of the cones of ``(1 - margin) mu``, and
        ``f_z >= min_normal_force`` [N].

    Returns
    -------
    ForceSolution

    Raises
    ------
    InvalidInputError
        naming 'grasp', 'wrench', 'cone_edges', 'max_normal_force' or 'warm_start'.
    SolverError
        when OSQP, qpsolvers or Clarabel raises.

    """
    from grasp_planner.core import _linearized

    problem = force_problem(grasp, ForceObjective.MIN_SUM_SQUARES, max_normal_force, cone_edges,
                            friction_margin, min_normal_force)
    target = _check_wrench(wrench, problem.wrench_dim)
    start = time.perf_counter()
    layout = problem.layout
    initial = None
    if warm_start is not None:
        if not isinstance(warm_start, ForceSolution) or warm_start.forces.shape != (
                problem.grasp.num_contacts, 3):
            raise InvalidInputError('warm_start must be a ForceSolution of the same grasp')
        previous = np.zeros(layout.num_variables + 1)
        previous[layout.force_index] = warm_start.forces
        previous[layout.torsion_index] = warm_start.torsion
        initial = previous[:-1]
    qp = _linearized.build(problem.cone_grasp, layout, problem.cone_edges,
                           problem.max_normal_force)
    return _linearized.solution(problem, qp, target, initial, start)

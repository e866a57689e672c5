"""
Benchmark of the numerical core against plain baselines run in the same process.

Three tables, each a median per call over several repeats, as the ratio baseline / ours:

- ``evaluate_grasp`` against scipy ``ConvexHull`` plus a closure LP (``linprog``) on the
  primitive wrenches of every grasp, for k = 3, 4, 5 contacts and m = 8, 16 cone edges;
- ``optimize_forces`` (one shot: set-up and solve, Clarabel) and ``ForceOptimizer.solve``
  (re-solve, by default the compiled interior point method) against the same min-max-force
  SOCP written in cvxpy, built and solved on every call, and
  as one cvxpy problem with the wrench as a Parameter, re-solved;
- ``optimize_forces_linearized`` (the inner-pyramid QP on OSQP) and its gap to the exact
  sum-of-squares optimum.

Run it through ``make bench`` (bench/run.py) or alone: ``python -m bench.bench_core``.
"""

from __future__ import annotations

import statistics
import time
from typing import Any, Callable, Sequence

import cvxpy as cp
from grasp_planner.core import (
    Contact,
    ForceOptimizer,
    Grasp,
    optimize_forces,
    optimize_forces_linearized,
    primitive_wrenches,
)
import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

CONTACT_COUNTS = (3, 4, 5)
CONE_EDGES = (8, 16)
FRICTION = 0.5
RADIUS = 0.05


def sphere_grasp(count: int) -> Grasp:
    """
    Return k hard-finger contacts spread on a 5 cm sphere (Fibonacci lattice), normals inward.

    Parameters
    ----------
    count : int
        Number of contacts k.

    Returns
    -------
    Grasp
        A force-closure grasp for k >= 3 with mu = 0.5.

    """
    golden = np.pi * (3.0 - np.sqrt(5.0))
    contacts = []
    for index in range(count):
        z = 1.0 - 2.0 * (index + 0.5) / count
        ring = np.sqrt(1.0 - z * z)
        angle = golden * index
        outward = np.array([ring * np.cos(angle), ring * np.sin(angle), z])
        contacts.append(Contact(RADIUS * outward, -outward, FRICTION))
    return Grasp(contacts)


def sample_wrenches(count: int, seed: int = 0) -> np.ndarray:
    """
    Return random wrenches of a hand-held object: forces ~ 5 N, torques ~ 0.1 N m.

    Parameters
    ----------
    count : int
        Number of wrenches.
    seed : int
        Seed of the generator.

    Returns
    -------
    (count, 6) float [N, N m]

    """
    rng = np.random.default_rng(seed)
    return rng.normal(size=(count, 6)) * np.array([5.0, 5.0, 5.0, 0.1, 0.1, 0.1])


def median_call_times(functions: Sequence[Callable[[Any], Any]], arguments: Sequence[Any],
                      repeats: int) -> list[float]:
    """
    Return the median wall time of one call [s] of each function, timed interleaved.

    The functions take turns on every argument, so a change of machine load during the run
    affects all of them alike and their ratios stay meaningful.

    Parameters
    ----------
    functions : sequence of callables
        Each is called once per argument and pass.
    arguments : sequence
        The arguments of one pass.
    repeats : int
        Number of passes; one untimed warm-up call per function precedes them.

    Returns
    -------
    list of float [s], one median per function

    """
    for function in functions:
        function(arguments[0])
    times: list[list[float]] = [[] for _ in functions]
    for _ in range(repeats):
        for argument in arguments:
            for function, record in zip(functions, times):
                start = time.perf_counter()
                function(argument)
                record.append(time.perf_counter() - start)
    return [statistics.median(record) for record in times]


# ---------------------------------------------------------------------------------------------
# Baselines


def baseline_quality(grasp: Grasp, cone_edges: int) -> tuple[bool, float, float]:
    """
    Evaluate a grasp the plain way: closure LP, then qhull on the primitive wrenches.

    Parameters
    ----------
    grasp : Grasp
        The grasp.
    cone_edges : int
        Edges per linearized cone.

    Returns
    -------
    (force_closure, epsilon, volume)

    """
    wrenches, _ = primitive_wrenches(grasp, cone_edges)
    count, dim = wrenches.shape
    # max t  s.t.  W' beta = 0, sum beta = 1, beta >= t: variables (beta, t).
    equality = np.zeros((dim + 1, count + 1))
    equality[:dim, :count] = wrenches.T
    equality[dim, :count] = 1.0
    rhs = np.zeros(dim + 1)
    rhs[dim] = 1.0
    upper = np.hstack([-np.eye(count), np.ones((count, 1))])
    cost = np.zeros(count + 1)
    cost[-1] = -1.0
    result = linprog(cost, A_ub=upper, b_ub=np.zeros(count), A_eq=equality, b_eq=rhs,
                     bounds=[(0.0, None)] * count + [(None, None)], method='highs')
    closure = bool(result.status == 0 and -result.fun > 1e-9)
    hull = ConvexHull(wrenches)
    epsilon = float(max(0.0, np.min(-hull.equations[:, -1]))) if closure else 0.0
    return closure, epsilon, float(hull.volume)


class CvxpyForces:
    """
    The min-max-force SOCP of problem 5.5 written in cvxpy (the baseline).

    Parameters
    ----------
    grasp : Grasp
        Hard-finger contacts.

    """

    def __init__(self, grasp: Grasp) -> None:
        self.grasp = grasp
        self.wrench = cp.Parameter(6)
        self.problem = self.build(self.wrench)

    def build(self, wrench: Any) -> cp.Problem:
        """
        Build the problem for a wrench (a Parameter or an array).

        Parameters
        ----------
        wrench : cvxpy Parameter or (6,) float
            The wrench the contacts must apply.

        Returns
        -------
        cvxpy.Problem

        """
        forces = cp.Variable((self.grasp.num_contacts, 3))
        total: Any = 0
        constraints = []
        for index, contact in enumerate(self.grasp.contacts):
            lever = contact.position - self.grasp.center_of_mass
            x, y, z = lever
            skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
            basis = np.vstack([contact.rotation, skew @ contact.rotation])
            total = total + basis @ forces[index]
            constraints.append(cp.norm(forces[index, :2]) <= contact.friction * forces[index, 2])
        constraints.append(total == wrench)
        largest = cp.max(cp.norm(forces, axis=1))
        return cp.Problem(cp.Minimize(largest), constraints)

    def solve_built(self, wrench: np.ndarray) -> float:
        """Build and solve the problem for one wrench; return the optimum [N]."""
        problem = self.build(wrench)
        problem.solve(solver=cp.CLARABEL)
        return float(problem.value)

    def solve_parameter(self, wrench: np.ndarray) -> float:
        """Re-solve the parameterized problem for one wrench; return the optimum [N]."""
        self.wrench.value = wrench
        self.problem.solve(solver=cp.CLARABEL)
        return float(self.problem.value)


# ---------------------------------------------------------------------------------------------
# Tables


def quality_table(repeats: int) -> str:
    """Time evaluate_grasp against ConvexHull + linprog; return a markdown table."""
    from grasp_planner.core import _fast_hull, evaluate_grasp

    # The compiled hull loads in the background; until then evaluate_grasp is qhull's.
    assert _fast_hull.KERNELS.wait(), _fast_hull.KERNELS.error

    lines = ['| k | m | wrenches | evaluate_grasp [ms] | ConvexHull + LP [ms] | ratio | '
             '|epsilon - baseline| | volume rel. difference | facets (ours / qhull) |',
             '|---|---|---|---|---|---|---|---|---|']
    for count in CONTACT_COUNTS:
        grasp = sphere_grasp(count)
        for edges in CONE_EDGES:
            ours, plain = median_call_times(
                [lambda g: evaluate_grasp(g, edges), lambda g: baseline_quality(g, edges)],
                [grasp] * 3, repeats)
            quality = evaluate_grasp(grasp, edges)
            closure, epsilon, volume = baseline_quality(grasp, edges)
            assert quality.force_closure == closure
            wrenches, _ = primitive_wrenches(grasp, edges)
            facets = ConvexHull(wrenches).simplices.shape[0]
            lines.append(f'| {count} | {edges} | {count * edges} | {ours * 1e3:.2f} | '
                         f'{plain * 1e3:.2f} | {plain / ours:.2f} | '
                         f'{abs(quality.epsilon - epsilon):.1e} | '
                         f'{abs(quality.volume / volume - 1.0):.1e} | '
                         f'{quality.num_facets} / {facets} |')
    return '\n'.join(lines)


def force_table(repeats: int, wrench_count: int) -> str:
    """Time optimize_forces and ForceOptimizer against cvxpy; return a markdown table."""
    lines = ['| k | optimize_forces [us] | cvxpy build + solve [us] | ratio | '
             'ForceOptimizer.solve [us] | cvxpy Parameter re-solve [us] | ratio | '
             'vs build + solve | max rel. difference of optimum |',
             '|---|---|---|---|---|---|---|---|---|']
    for count in CONTACT_COUNTS:
        grasp = sphere_grasp(count)
        wrenches = list(sample_wrenches(wrench_count, seed=count))
        optimizer = ForceOptimizer(grasp)   # the default: the compiled interior point method
        baseline = CvxpyForces(grasp)
        # cvxpy's build + solve is slow: time it on fewer wrenches, each against ours.
        one_shot, built = median_call_times(
            [lambda w: optimize_forces(grasp, w), baseline.solve_built],
            wrenches[:max(3, wrench_count // 4)], max(1, repeats // 2))
        resolve, parameter = median_call_times(
            [optimizer.solve, baseline.solve_parameter], wrenches, repeats)
        difference = 0.0
        for wrench in wrenches:
            solution = optimizer.solve(wrench)
            assert solution.ok, solution.status
            expected = baseline.solve_parameter(wrench)
            difference = max(difference, abs(solution.objective - expected) / expected)
        lines.append(f'| {count} | {one_shot * 1e6:.0f} | {built * 1e6:.0f} | '
                     f'{built / one_shot:.1f} | {resolve * 1e6:.0f} | {parameter * 1e6:.0f} | '
                     f'{parameter / resolve:.1f} | {built / resolve:.1f} | {difference:.1e} |')
    return '\n'.join(lines)


def linearized_table(repeats: int, wrench_count: int) -> str:
    """Time the linearized QP and its gap to the exact optimum; return a markdown table."""
    lines = ['| k | m | optimize_forces_linearized [us] | exact optimize_forces [us] | '
             'median relative excess of the optimum |',
             '|---|---|---|---|---|']
    for count in CONTACT_COUNTS:
        grasp = sphere_grasp(count)
        wrenches = list(sample_wrenches(wrench_count, seed=10 + count))
        exact = [optimize_forces(grasp, w, 'min_sum_squares').objective for w in wrenches]
        for edges in CONE_EDGES:
            linear, exact_time = median_call_times(
                [lambda w: optimize_forces_linearized(grasp, w, cone_edges=edges),
                 lambda w: optimize_forces(grasp, w, 'min_sum_squares')], wrenches, repeats)
            excess = [optimize_forces_linearized(grasp, w, cone_edges=edges).objective / e - 1.0
                      for w, e in zip(wrenches, exact)]
            lines.append(f'| {count} | {edges} | {linear * 1e6:.0f} | {exact_time * 1e6:.0f} | '
                         f'{statistics.median(excess):.2e} |')
    return '\n'.join(lines)


def run(quick: bool = False) -> str:
    """
    Run the core benchmark; return its markdown section, as bench/run.py expects.

    ``quick``: fewer repeats and wrenches (a smoke test of the script, not a measurement).
    """
    repeats = 2 if quick else 5
    wrench_count = 8 if quick else 30
    grasps = ', '.join(f'k = {k}' for k in CONTACT_COUNTS)
    parts = [
        '## Core: grasp quality and force optimization',
        '',
        f'Grasps: hard-finger contacts (mu = {FRICTION}) on a {RADIUS * 100:.0f} cm sphere '
        f'(Fibonacci lattice, {grasps}); every grasp is in force closure. Wrenches: random, '
        f'forces of about 5 N and torques of about 0.1 N m, all feasible. Times are medians '
        f'of single calls over {repeats} passes, ours and the baseline taking turns; a ratio '
        f'is baseline time / our time, so above 1 means we are faster. The baselines run in '
        f'the same process.',
        '',
        '### Force closure and quality: `evaluate_grasp`',
        '',
        'Baseline: `scipy.optimize.linprog` (HiGHS) closure LP plus `scipy.spatial.ConvexHull` '
        'on the primitive wrenches, on every call. `evaluate_grasp` runs the compiled closure '
        'simplex and the compiled hull of a joggled copy, its metrics on the original wrenches '
        '(docs/core.md); its facets are those of the joggled hull, which triangulates the '
        'coplanar facets qhull merges. Issue 18 target 1: ratio at least 5, same decisions, '
        'epsilon and volume within 1e-9 relative. The compiled kernels load on a background '
        'thread (until then evaluate_grasp is the qhull path); the table waits for them first.',
        '',
        quality_table(repeats),
        '',
        '### Exact force optimization: `optimize_forces` and `ForceOptimizer.solve`',
        '',
        'Objective min max_i ||f_i||; `optimize_forces` is the one-shot SOCP on Clarabel, and '
        '`ForceOptimizer.solve` the re-solve with the default solver, the compiled interior '
        "point method (details, and Clarabel in place, `solver='clarabel'`, as a baseline, in "
        'the section on repeated force optimization). Baselines here: the same '
        'SOCP in cvxpy (Clarabel backend), '
        'built and solved on every call; and one cvxpy problem with the wrench as a '
        "`cp.Parameter`, re-solved. The last column compares our optimum with cvxpy's.",
        '',
        force_table(repeats, wrench_count),
        '',
        '### Linearized cones: `optimize_forces_linearized` (OSQP)',
        '',
        'Objective sum_i ||f_i||^2 over the m-edge inner pyramids; the excess is relative to '
        'the exact (second-order cone) optimum and is bounded by the cone of friction '
        'mu cos(pi / m).',
        '',
        linearized_table(repeats, wrench_count),
        '',
    ]
    return '\n'.join(parts)


if __name__ == '__main__':
    print(run())

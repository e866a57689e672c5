"""
Benchmark of repeated force optimization: ``ForceOptimizer.solve`` (issue 6, target 2).

Two tables:

- per grasp (k = 3, 4, 5 hard fingers on a sphere, random wrenches): the median time of one
  ``ForceOptimizer.solve`` with the compiled interior point method (the default), against the
  baselines: the same optimizer on Clarabel with in-place data updates
  (``solver='clarabel'``), Clarabel with equilibration and iterative refinement
  off (its fastest settings here), and a cvxpy problem with the wrench as a ``cp.Parameter``,
  re-solved; with the largest relative deviation of the optimum from the one-shot exact SOCP
  (``optimize_forces``) and the number of solves that fell back to Clarabel;
- over random instances of every kind (contact models, friction, planar grasps, bounds,
  objectives, about half of them infeasible): agreement of the status with the one-shot SOCP,
  the largest deviation of the optimum, and the fallback rate.

Timing: the functions take turns in blocks (each solves all wrenches of a pass in a row), so
that a change of machine load affects all of them alike while cvxpy's large working set does
not evict the others' caches on every call; medians over all calls of all passes.

The kernel's load time is measured in a new interpreter (in this one an earlier benchmark may
have loaded it already).

Run it through ``make bench`` (bench/run.py) or alone: ``python -m bench.bench_forces``.
"""

from __future__ import annotations

import math
import statistics
import subprocess
import sys
import time
from typing import Any, Callable, Optional, Sequence

from bench.bench_core import CvxpyForces, sample_wrenches, sphere_grasp
from grasp_planner.core import (
    Contact,
    ForceOptimizer,
    ForceSolution,
    Grasp,
    load_force_kernel,
    optimize_forces,
)
from grasp_planner.core import forces
import numpy as np

CONTACT_COUNTS = (3, 4, 5)
#: Target 2: median per call for k = 4 and the speed-up over the cvxpy Parameter re-solve.
TARGET_MICROSECONDS = 100.0
TARGET_RATIO = 25.0
#: Issue 18, target 5: median per call for k = 4 [us] (optimum within 1e-6 as well).
ROUND_2_MICROSECONDS = 40.0


def block_median_times(functions: Sequence[Callable[[Any], Any]], arguments: Sequence[Any],
                       repeats: int) -> list[float]:
    """
    Return the median wall time of one call [s] of each function, timed in turns of blocks.

    Parameters
    ----------
    functions : sequence of callables
        Each is called once per argument and pass.
    arguments : sequence
        The arguments of one pass (one block per function).
    repeats : int
        Number of passes; an untimed warm-up pass precedes them.

    Returns
    -------
    list of float [s], one median per function

    """
    for function in functions:
        for argument in arguments:
            function(argument)
    times: list[list[float]] = [[] for _ in functions]
    for _ in range(repeats):
        for function, record in zip(functions, times):
            for argument in arguments:
                start = time.perf_counter()
                function(argument)
                record.append(time.perf_counter() - start)
    return [statistics.median(record) for record in times]


def tuned_clarabel(grasp: Grasp) -> Callable[[np.ndarray], float]:
    """
    Return a re-solve on Clarabel with equilibration and iterative refinement off.

    Parameters
    ----------
    grasp : Grasp
        The grasp (objective min max force, no bound).

    Returns
    -------
    callable
        Wrench (6,) -> optimum [N].

    """
    optimizer = ForceOptimizer(grasp, solver='clarabel')
    settings = forces._clarabel_settings()
    settings.equilibrate_enable = False
    settings.iterative_refinement_enable = False
    socp = optimizer.problem.socp
    size = socp.q.shape[0]
    solver = forces.clarabel.DefaultSolver(
        forces._csc(*socp.P, (size, size)), socp.q,
        forces._csc(*socp.A, (socp.b.shape[0], size)), socp.b, socp.cones, settings)
    rows = np.arange(socp.wrench_rows)

    def solve(wrench: np.ndarray) -> float:
        solver.update(b=(rows, wrench))
        return float(solver.solve().obj_val)

    return solve


def grasp_table(repeats: int, wrench_count: int) -> tuple[str, dict[str, float]]:
    """Time the re-solves per grasp; return a markdown table and the k = 4 figures."""
    lines = ['| k | interior point [us] | iterations | Clarabel in place [us] | '
             'Clarabel tuned [us] | cvxpy Parameter [us] | cvxpy / interior point | '
             'Clarabel / interior point | max rel. deviation of optimum | fallbacks |',
             '|---|---|---|---|---|---|---|---|---|---|']
    figures: dict[str, float] = {}
    for count in CONTACT_COUNTS:
        grasp = sphere_grasp(count)
        wrenches = list(sample_wrenches(wrench_count, seed=count))
        fast = ForceOptimizer(grasp, solver='interior_point')
        clarabel = ForceOptimizer(grasp, solver='clarabel')
        tuned = tuned_clarabel(grasp)
        baseline = CvxpyForces(grasp)
        ours, exact, quick, parameter = block_median_times(
            [fast.solve, clarabel.solve, tuned, baseline.solve_parameter], wrenches, repeats)
        deviation = 0.0
        iterations = []
        for wrench in wrenches:
            solution = fast.solve(wrench)
            expected = optimize_forces(grasp, wrench)
            assert solution.ok and expected.ok, (solution.status, expected.status)
            iterations.append(solution.iterations)
            deviation = max(deviation, abs(solution.objective - expected.objective)
                            / expected.objective)
        solves = (repeats + 2) * len(wrenches)
        lines.append(f'| {count} | {ours * 1e6:.0f} | {statistics.median(iterations):.0f} | '
                     f'{exact * 1e6:.0f} | {quick * 1e6:.0f} | {parameter * 1e6:.0f} | '
                     f'{parameter / ours:.1f} | {exact / ours:.1f} | {deviation:.1e} | '
                     f'{fast.fallback_count} of {solves} |')
        if count == 4:
            figures = {'median': ours * 1e6, 'ratio': parameter / ours, 'deviation': deviation}
    return '\n'.join(lines), figures


def random_instance(
        rng: np.random.Generator) -> tuple[Grasp, np.ndarray, str, Optional[float]]:
    """
    Return a random (grasp, wrench, objective, max_normal_force), as the tests draw them.

    Parameters
    ----------
    rng : numpy Generator
        The source of randomness.

    Returns
    -------
    tuple
        2 to 5 contacts on a 5 cm sphere or circle (a fifth planar), any model, friction
        mostly 0.1 to 1.5 but also 0 and below 0.1; forces to about 15 N; bounds of 2 to
        40 N or none; any objective.

    """
    planar = rng.random() < 0.2
    contacts = []
    for _ in range(int(rng.integers(2, 6))):
        if planar:
            angle = rng.uniform(0.0, 2.0 * math.pi)
            outward = np.array([math.cos(angle), math.sin(angle)])
            contacts.append(Contact(0.05 * outward, -outward + 0.3 * rng.normal(size=2),
                                    float(rng.uniform(0.0, 1.2)),
                                    str(rng.choice(['frictionless', 'hard_finger']))))
            continue
        outward = rng.normal(size=3)
        outward /= np.linalg.norm(outward)
        model = str(rng.choice(['frictionless', 'hard_finger', 'soft_finger'],
                               p=[0.15, 0.55, 0.3]))
        friction = float(rng.choice([0.0, rng.uniform(0.01, 0.1), rng.uniform(0.1, 1.5)],
                                    p=[0.05, 0.1, 0.85]))
        contacts.append(Contact(0.05 * outward, -outward + 0.3 * rng.normal(size=3), friction,
                                model, float(rng.uniform(0.0, 0.02))))
    grasp = Grasp(contacts, center_of_mass=rng.normal(size=2 if planar else 3) * 0.01)
    size = 5.0 * float(rng.choice([0.0, 0.1, 1.0, 3.0], p=[0.05, 0.2, 0.5, 0.25]))
    scale = [size, size, 0.05 * size] if planar else [size] * 3 + [0.05 * size] * 3
    wrench = rng.normal(size=len(scale)) * scale
    objective = str(rng.choice(['min_max_force', 'min_sum_squares', 'feasibility']))
    bound = None if rng.random() < 0.5 else float(rng.uniform(2.0, 40.0))
    return grasp, wrench, objective, bound


def random_table(count: int, seed: int = 2026) -> str:
    """Compare the interior point method with the one-shot SOCP; return a markdown table."""
    rng = np.random.default_rng(seed)
    tally = {'optimal': 0, 'infeasible': 0, 'agree': 0, 'clarabel_failed': 0, 'fallbacks': 0}
    relative = 0.0
    absolute = 0.0
    for _ in range(count):
        grasp, wrench, objective, bound = random_instance(rng)
        optimizer = ForceOptimizer(grasp, objective, bound, solver='interior_point')
        fast: ForceSolution = optimizer.solve(wrench)
        exact = optimize_forces(grasp, wrench, objective, bound)
        tally['fallbacks'] += optimizer.fallback_count
        tally[fast.status.value] = tally.get(fast.status.value, 0) + 1
        if exact.status not in ('optimal', 'infeasible'):
            tally['clarabel_failed'] += 1
            continue
        tally['agree'] += fast.status == exact.status
        if fast.ok and exact.ok:
            difference = abs(fast.objective - exact.objective)
            if abs(exact.objective) >= 1e-6:
                relative = max(relative, difference / abs(exact.objective))
            else:
                absolute = max(absolute, difference)
    compared = count - tally['clarabel_failed']
    return '\n'.join([
        '| instances | optimal | infeasible | status as the one-shot SOCP | '
        'Clarabel failed | max rel. deviation (J >= 1e-6) | max abs. deviation (J < 1e-6) | '
        'fallbacks to Clarabel |',
        '|---|---|---|---|---|---|---|---|',
        f'| {count} | {tally["optimal"]} | {tally["infeasible"]} | '
        f'{tally["agree"]} of {compared} | {tally["clarabel_failed"]} | {relative:.1e} | '
        f'{absolute:.1e} | {tally["fallbacks"]} ({100.0 * tally["fallbacks"] / count:.1f} %) |',
    ])


def kernel_load_time() -> float:
    """Return the seconds ``load_force_kernel()`` waits in a new interpreter [s]."""
    script = 'from grasp_planner.core import load_force_kernel; print(load_force_kernel())'
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            check=True, timeout=600)
    return float(result.stdout.split()[-1])


def run(quick: bool = False) -> str:
    """
    Run the force optimization benchmark; return its markdown section, as bench/run.py expects.

    ``quick``: fewer repeats, wrenches and instances (a smoke test, not a measurement).
    """
    repeats = 2 if quick else 7
    wrench_count = 10 if quick else 50
    instances = 100 if quick else 1000
    load_force_kernel()   # compile the kernel here if numba's cache is cold, not below
    load_time = kernel_load_time()
    table, figures = grasp_table(repeats, wrench_count)
    verdict = ('met' if figures['median'] <= TARGET_MICROSECONDS
               and figures['ratio'] >= TARGET_RATIO and figures['deviation'] <= 1e-6
               else 'NOT met')
    round_2 = ('met' if figures['median'] <= ROUND_2_MICROSECONDS
               and figures['deviation'] <= 1e-6 else 'NOT met')
    parts = [
        '## Repeated force optimization: `ForceOptimizer.solve`',
        '',
        'Objective min max_i ||f_i||, exact second-order friction cones. '
        "`ForceOptimizer(grasp, solver='interior_point')` eliminates G f = w once per grasp (a "
        'null-space basis) and solves the reduced cone program with a compiled primal-dual '
        'interior point method (numba), falling back to Clarabel when it cannot decide; it is '
        'the default, `ForceOptimizer(grasp)`. Baselines in the same process: the same '
        "optimizer on Clarabel with in-place updates of the wrench rows (`solver='clarabel'`, "
        'bit for bit `optimize_forces`), Clarabel '
        'with equilibration and iterative refinement off, and cvxpy with the wrench as a '
        '`cp.Parameter` (Clarabel backend). Grasps: hard fingers, mu = 0.5, on a 5 cm sphere; '
        f'{wrench_count} random feasible wrenches (forces of about 5 N, torques of about '
        f'0.1 N m), {repeats} passes, the functions taking turns in blocks of all wrenches. '
        'The deviation is relative to the one-shot exact SOCP (`optimize_forces`, Clarabel). '
        'An optimizer waits for the compiled kernel once per process (or `load_force_kernel()` '
        f"does): {load_time:.1f} s in a new interpreter, from numba's on-disk cache (a cold "
        'cache compiles it once, about 20 s).',
        '',
        table,
        '',
        f'Target 2 (k = 4: median at most {TARGET_MICROSECONDS:.0f} us, at least '
        f'{TARGET_RATIO:.0f} times faster than the cvxpy Parameter re-solve, optimum within '
        f'1e-6): {figures["median"]:.0f} us, {figures["ratio"]:.1f} times, '
        f'{figures["deviation"]:.1e}: **{verdict}**.',
        '',
        f'Issue 18, target 5 (k = 4: median at most {ROUND_2_MICROSECONDS:.0f} us, optimum '
        f'within 1e-6): {figures["median"]:.1f} us, {figures["deviation"]:.1e}: '
        f'**{round_2}**. The median moves by a few microseconds with the load of the machine; '
        'the ratios to Clarabel in the same run move less.',
        '',
        '### Random instances of every kind',
        '',
        'Grasps of 2 to 5 contacts of every model (a fifth planar), friction from 0 to 1.5, '
        'soft-finger torsion, normal bounds or none, all three objectives, wrenches from zero '
        'to about 15 N: the interior point method against the one-shot SOCP. "Clarabel '
        'failed" counts instances where Clarabel itself ended with a numerical error (not '
        'compared).',
        '',
        random_table(instances),
        '',
    ]
    return '\n'.join(parts)


if __name__ == '__main__':
    print(run())

"""
Benchmark of robust grasp evaluation: samples per second of ``robust_quality``.

For a few grasps and noise levels (from nearly always in closure to about half), the table
gives the samples evaluated per second by ``robust_quality`` and by the plain loop it must
equal (``evaluate_grasp`` on every perturbed grasp of ``perturbed_grasps``), and the time of
drawing the perturbed grasps alone. Medians over repeats, one process, one thread.

Run it through ``make bench`` (bench/run.py) or alone: ``python -m bench.bench_robust``.
"""

from __future__ import annotations

import statistics
import time
from typing import Callable

from bench.baselines import closure_lp, robust_quality_per_sample
from grasp_planner.core import Contact, evaluate_grasp, Grasp, primitive_wrenches
from grasp_planner.core._fast_hull import KERNELS, oracle_path
from grasp_planner.core.robust import perturbed_grasps, robust_quality, Uncertainty
import numpy as np


def tripod(friction: float) -> Grasp:
    """
    Return three hard fingers 120 degrees apart on a 5 cm circle, torque scale 1 / 5 cm.

    Parameters
    ----------
    friction : float
        Coulomb coefficient of every contact.

    Returns
    -------
    Grasp
        The tripod.

    """
    contacts = []
    for angle in 2.0 * np.pi * np.arange(3) / 3.0:
        outward = np.array([np.cos(angle), np.sin(angle), 0.0])
        contacts.append(Contact(0.05 * outward, -outward, friction, tangent=[0.0, 0.0, 1.0]))
    return Grasp(contacts, torque_scale=20.0)


def planar_pair(friction: float) -> Grasp:
    """
    Return two planar hard fingers 6 cm apart facing each other.

    Parameters
    ----------
    friction : float
        Coulomb coefficient of both contacts.

    Returns
    -------
    Grasp
        The planar pair.

    """
    return Grasp([Contact([0.03, 0.0], [-1.0, 0.0], friction),
                  Contact([-0.03, 0.0], [1.0, 0.0], friction)], torque_scale=1.0 / 0.03)


CASES = (
    ('tripod, mu 0.8, mild noise', tripod(0.8), Uncertainty(0.002, 0.1, 0.05, 0.002, 0.05)),
    ('tripod, mu 0.5, strong noise', tripod(0.5), Uncertainty(0.005, 0.35, 0.3, 0.005, 0.1)),
    ('planar pair, mu 0.5, strong noise', planar_pair(0.5),
     Uncertainty(0.002, 0.3, 0.3, 0.002, 0.1)),
)


def median_seconds(function: Callable[[], object], repeats: int) -> float:
    """
    Return the median wall time of a call.

    Parameters
    ----------
    function : callable
        The call to time.
    repeats : int
        Number of timed calls.

    Returns
    -------
    float
        Median time [s].

    """
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def run(quick: bool = False) -> str:
    """
    Run the benchmark; return its markdown section, as bench/run.py expects.

    ``quick``: few samples and repeats: checks that the script runs, not a measurement.
    """
    samples, repeats = (20, 1) if quick else (200, 3)
    # The compiled hull loads in the background; until then evaluate_grasp is qhull's.
    assert KERNELS.wait(), KERNELS.error
    lines = [
        '## Robust evaluation (P(force closure) by sampling)',
        '',
        f'`robust_quality(grasp, uncertainty, samples={samples}, cone_edges=8)`; '
        f'median of {repeats}. The loop is `evaluate_grasp` on each grasp of '
        '`perturbed_grasps` (the same answers); "draw" is `perturbed_grasps` alone. '
        'Command: `.venv/bin/python -m bench.bench_robust` (or `make bench`).',
        '',
        'The "qhull path" is the same `robust_quality` with the compiled hull and closure LP '
        'switched off (`grasp_planner.core._fast_hull.oracle_path`: qhull and HiGHS). "Before '
        'issue 18" is `robust_quality` as it was then, run here on the qhull path: a `Grasp` '
        'per sample, its primitive wrenches, the same shortcuts '
        '(`bench.baselines.robust_quality_per_sample`); the batched wrenches and checks of '
        'today speed '
        'the qhull path up too, so only this column is the state issue 18 started from, and '
        'its target 3b asks for a ratio of at least 4 against it. "Same" compares the three: '
        'identical closure per sample, epsilons within 1e-9 relative.',
        '',
        '| grasp and noise | P(force closure) | robust_quality [samples/s] | '
        'plain loop [samples/s] | draw [samples/s] | qhull path [samples/s] | ratio | '
        'before issue 18 [samples/s] | ratio | same |',
        '|---|---|---|---|---|---|---|---|---|---|',
    ]
    ratios = []
    for name, grasp, uncertainty in CASES:
        result = robust_quality(grasp, uncertainty, samples, seed=0)
        fast = median_seconds(lambda: robust_quality(grasp, uncertainty, samples, 0), repeats)
        loop = median_seconds(lambda: [evaluate_grasp(g) for g in
                                       perturbed_grasps(grasp, uncertainty, samples, 0)],
                              repeats)
        draw = median_seconds(lambda: perturbed_grasps(grasp, uncertainty, samples, 0),
                              repeats)
        with oracle_path():
            before = robust_quality(grasp, uncertainty, samples, seed=0)
            old = median_seconds(lambda: robust_quality(grasp, uncertainty, samples, 0),
                                 repeats)
            closure, epsilons = robust_quality_per_sample(grasp, uncertainty, samples, 0)
            start = median_seconds(
                lambda: robust_quality_per_sample(grasp, uncertainty, samples, 0), repeats)
        same = (np.array_equal(before.force_closure, result.force_closure)
                and np.array_equal(closure, result.force_closure)
                and np.allclose(result.epsilons, before.epsilons, rtol=1e-9, atol=0.0)
                and np.allclose(result.epsilons, epsilons, rtol=1e-9, atol=0.0))
        ratios.append((name, start / fast))
        lines.append(f'| {name} | {result.p_force_closure:.2f} | {samples / fast:.0f} | '
                     f'{samples / loop:.0f} | {samples / draw:.0f} | {samples / old:.0f} | '
                     f'{old / fast:.1f} | {samples / start:.0f} | {start / fast:.1f} | '
                     f'{"yes" if same else "**no**"} |')
    short = [f'{name} {ratio:.1f}' for name, ratio in ratios if ratio < 4.0]
    lines += ['', 'Issue 18, target 3b (default robust_quality at least 4x before issue 18): '
              + (f"**not met** ({', '.join(short)})" if short else '**met**') + '.']
    lines.append('')
    lines += closure_only_section(quick)
    return '\n'.join(lines)


def closure_only_section(quick: bool) -> list[str]:
    """
    Return the lines of the P(force closure)-only table (``with_epsilon=False``).

    Baseline: on the very grasps of ``perturbed_grasps`` (drawn beforehand, not timed), the
    primitive wrenches and ``scipy.optimize.linprog``'s closure LP per sample; ours is the
    whole call, draws included.
    """
    samples, repeats = (50, 1) if quick else (1000, 3)
    lines = [
        '### P(force closure) alone: `robust_quality(..., with_epsilon=False)`',
        '',
        f'{samples} samples, seed 0, m = 8; median of {repeats}. Baseline: a per-sample loop '
        'of `primitive_wrenches` and `scipy.optimize.linprog` (HiGHS, '
        '`bench.baselines.closure_lp`) on the grasps of `perturbed_grasps` (drawn before the '
        'clock starts); `robust_quality(with_epsilon=False)` is timed whole, draws included. '
        '"Same P" compares its P(force closure) with the loop\'s and with the default '
        '`robust_quality` (with epsilon, hulls), same seed. The machine may be shared: the '
        'ratio is measured in one process and stays meaningful under load, absolute times '
        'less so.',
        '',
        '| grasp and noise | P(force closure) | with_epsilon=False [ms] | linprog loop [ms] | '
        'ratio | default robust_quality [ms] | default / with_epsilon=False | same P |',
        '|---|---|---|---|---|---|---|---|',
    ]
    for name, grasp, uncertainty in CASES:
        fast = robust_quality(grasp, uncertainty, samples, 0, with_epsilon=False)
        draws = perturbed_grasps(grasp, uncertainty, samples, 0)
        loop_closure = [closure_lp(primitive_wrenches(g, 8)[0]) for g in draws]
        fast_time = median_seconds(
            lambda: robust_quality(grasp, uncertainty, samples, 0, with_epsilon=False),
            repeats)
        loop_time = median_seconds(
            lambda: [closure_lp(primitive_wrenches(g, 8)[0]) for g in draws], repeats)
        full = robust_quality(grasp, uncertainty, samples, 0)
        full_time = median_seconds(lambda: robust_quality(grasp, uncertainty, samples, 0), 1)
        same = fast.p_force_closure == full.p_force_closure == float(np.mean(loop_closure))
        lines.append(
            f'| {name} | {fast.p_force_closure:.3f} | {1e3 * fast_time:.1f} | '
            f'{1e3 * loop_time:.0f} | {loop_time / fast_time:.0f} | {1e3 * full_time:.0f} | '
            f'{full_time / fast_time:.0f} | {"yes" if same else "**no**"} |')
    lines.append('')
    return lines


if __name__ == '__main__':
    print(run())

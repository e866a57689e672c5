"""
Benchmark of the pruned grasp search ``rank_grasps`` against the plain exhaustive baseline.

Candidates are area-uniform contacts on the demo bottle (hard fingers, mu = 0.5, seed 1),
with the bottle's centre of mass and torque scale 1 / radius. Three parts:

- the headline (issue 6): N = 40 candidates, 3 fingers, m = 8: the baseline
  (:func:`bench.baselines.exhaustive_epsilon_ranking`: HiGHS closure LP and qhull on every
  combination) and ``rank_grasps`` in the same process, their ratio, and whether the top 10
  agree;
- scaling of ``rank_grasps`` with N (3 fingers), with the number of fingers (N = 20) and with
  the cone edges (N = 40), with the combinations, exact evaluations and refined bounds of
  each run; the volume metric and the sampled mode once each;
- a figure of the scaling, docs/figures/search_scaling.png.

Times are wall-clock medians (and process CPU time for the headline, which other processes on
the machine disturb less). Run it through ``make bench`` (bench/run.py) or alone:
``python -m bench.bench_search``.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
import statistics
import time
from typing import Any, Callable, Optional, Sequence, TypeVar

from bench.baselines import exhaustive_epsilon_ranking
from grasp_planner.core import Contact, load_demo_object, sample_surface_contacts
from grasp_planner.core._fast_hull import KERNELS
from grasp_planner.core.search import search_with_stats, SearchResult
from matplotlib.figure import Figure
import numpy as np

REPO = Path(__file__).resolve().parent.parent
FIGURE = REPO / 'docs' / 'figures' / 'search_scaling.png'
SEED = 1
HEADLINE = (40, 3, 8)
SIZES = (10, 20, 40, 80, 120, 200)
FINGERS = (2, 3, 4, 5)
FINGERS_COUNT = 20
CONE_EDGES = (4, 8, 16, 32)
CONE_EDGES_COUNT = 40
SAMPLED = (200, 4, 20000)
MAX_GRASPS = 10

Result = TypeVar('Result')


def bottle_candidates(count: int) -> tuple[list[Contact], np.ndarray, float]:
    """
    Return ``count`` hard-finger candidates on the demo bottle, its centre of mass and lambda.

    Parameters
    ----------
    count : int
        Number of candidates N.

    Returns
    -------
    candidates : list of Contact
        Area-uniform contacts (seed :data:`SEED`), mu = 0.5.
    center_of_mass : (3,) float
        The full bottle's centre of mass [m].
    torque_scale : float
        1 / bounding radius [1/m].

    """
    bottle = load_demo_object()
    candidates = sample_surface_contacts(bottle, count, seed=SEED)
    return candidates, np.asarray(bottle.center_of_mass), bottle.auto_torque_scale


def timed(function: Callable[[], Result], repeats: int) -> tuple[float, float, Result]:
    """
    Run ``function`` ``repeats`` times; return median wall and CPU seconds and the last result.

    Parameters
    ----------
    function : callable
        The work.
    repeats : int
        Number of runs, >= 1.

    Returns
    -------
    wall : float
        Median wall-clock time [s].
    cpu : float
        Median process CPU time [s].
    result : object
        What the last run returned.

    """
    walls, cpus = [], []
    result: Optional[Result] = None
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        result = function()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    assert result is not None
    return statistics.median(walls), statistics.median(cpus), result


def search(count: int, fingers: int, cone_edges: int, metric: str = 'epsilon',
           samples: Optional[int] = None, repeats: int = 1) -> tuple[float, SearchResult]:
    """
    Time ``rank_grasps`` (through ``search_with_stats``) on the bottle candidates.

    Parameters
    ----------
    count, fingers, cone_edges : int
        N, k and m.
    metric : str
        'epsilon' or 'volume'.
    samples : int or None
        Sampled mode with this many combinations (seed 0), or the full search.
    repeats : int
        Runs; the median time is returned.

    Returns
    -------
    seconds : float
        Median wall-clock time.
    result : SearchResult
        The ranking and the counts.

    """
    candidates, center, scale = bottle_candidates(count)
    wall, _, result = timed(lambda: search_with_stats(
        candidates, fingers, center, scale, cone_edges, metric, MAX_GRASPS, samples=samples),
        repeats)
    return wall, result


def headline(count: int, fingers: int, cone_edges: int,
             repeats: int) -> tuple[list[str], float]:
    """
    Compare ``rank_grasps`` with the baseline; return markdown lines and baseline s/combination.

    Parameters
    ----------
    count, fingers, cone_edges : int
        N, k and m.
    repeats : int
        Runs of ``rank_grasps`` (the baseline runs once).

    Returns
    -------
    lines : list of str
        The headline table and the agreement of the top lists.
    per_combination : float
        Baseline wall seconds per combination, for the scaling estimate.

    """
    candidates, center, scale = bottle_candidates(count)
    base_wall, base_cpu, baseline = timed(lambda: exhaustive_epsilon_ranking(
        candidates, fingers, center, scale, cone_edges, MAX_GRASPS), 1)
    fast_wall, fast_cpu, result = timed(lambda: search_with_stats(
        candidates, fingers, center, scale, cone_edges, 'epsilon', MAX_GRASPS), repeats)
    # contact_indices are in the canonical contact order; the baseline's are increasing.
    ours = [(g.score, tuple(sorted(g.contact_indices))) for g in result.ranked_grasps]
    same = [item[1] for item in ours] == [item[1] for item in baseline]
    gap = max((abs(a[0] - b[0]) for a, b in zip(ours, baseline)), default=0.0)
    stats = result.outcome.stats
    combinations = math.comb(count, fingers)
    lines = [
        f'N = {count} candidates, {fingers} hard fingers, m = {cone_edges}, top '
        f'{MAX_GRASPS} by epsilon ({combinations} combinations). Baseline: '
        '`bench.baselines.exhaustive_epsilon_ranking` (HiGHS closure LP on every combination, '
        'scipy ConvexHull on those in closure), run once; `rank_grasps` median of '
        f'{repeats}, same process.',
        '',
        '| | wall [s] | CPU [s] | exact evaluations |',
        '|---|---|---|---|',
        f'| baseline (exhaustive) | {base_wall:.2f} | {base_cpu:.2f} | {combinations} |',
        f'| rank_grasps (pruned) | {fast_wall:.3f} | {fast_cpu:.3f} | {stats.evaluated} |',
        f'| **speedup** | **{base_wall / fast_wall:.0f}x** | **{base_cpu / fast_cpu:.0f}x** '
        '| |',
        '',
        f'Top {MAX_GRASPS} identical to that of the baseline: **{"yes" if same else "NO"}** '
        f'(same contact indices in the same order; largest score difference {gap:.1e}). '
        f'rank_grasps rejected {stats.rejected_initial} combinations by the direction bounds '
        f'as they streamed in, refined {stats.refined} bounds and evaluated {stats.evaluated} '
        f'exactly ({stats.closure} in closure).',
        '',
    ]
    return lines, base_wall / combinations


def scaling_row(label: str, count: int, fingers: int, cone_edges: int, seconds: float,
                result: SearchResult, estimate: Optional[float]) -> str:
    """Return one markdown row of a scaling table."""
    stats = result.outcome.stats
    best = result.ranked_grasps[0].score if result.ranked_grasps else 0.0
    guess = f'{estimate:.0f}' if estimate is not None else '-'
    return (f'| {label} | {count} | {fingers} | {cone_edges} | {stats.combinations} | '
            f'{seconds:.2f} | {stats.evaluated} | {stats.refined} | {best:.4f} | {guess} |')


def _label_timings(axis: Any, xlabel: str, title: str, ticks: Optional[Sequence[int]] = None,
                   grid: str = 'major') -> None:
    """Label a panel of times [s] against ``xlabel``, with its legend and grid."""
    axis.set_xlabel(xlabel)
    axis.set_ylabel('time [s]')
    if ticks is not None:
        axis.set_xticks(ticks)
    axis.set_title(title)
    axis.legend(fontsize=7)
    axis.grid(True, which=grid, alpha=0.3)


def figure(sizes: list[tuple[int, float, float]], fingers: list[tuple[int, float]],
           edges: list[tuple[int, float]], target: io.BytesIO | Path) -> None:
    """
    Draw the scaling figure: time against N, fingers and cone edges.

    Parameters
    ----------
    sizes : list of (N, seconds, estimated baseline seconds)
        The N sweep (3 fingers, m = 8).
    fingers : list of (k, seconds)
        The finger sweep (N = :data:`FINGERS_COUNT`).
    edges : list of (m, seconds)
        The cone-edge sweep (N = :data:`CONE_EDGES_COUNT`).
    target : Path or BytesIO
        Where the PNG goes.

    """
    fig = Figure(figsize=(12.0, 3.8), layout='constrained')
    left, middle, right = fig.subplots(1, 3)
    counts = [row[0] for row in sizes]
    left.loglog(counts, [row[1] for row in sizes], 'o-', label='rank_grasps (pruned, measured)')
    left.loglog(counts, [row[2] for row in sizes], 's--',
                label='exhaustive baseline (estimated: combinations x measured cost)')
    _label_timings(left, 'candidates N', '3 fingers, m = 8', grid='both')
    middle.semilogy([row[0] for row in fingers], [row[1] for row in fingers], 'o-',
                    label=f'rank_grasps, N = {FINGERS_COUNT}')
    _label_timings(middle, 'fingers k', 'm = 8', [row[0] for row in fingers], grid='both')
    right.plot([row[0] for row in edges], [row[1] for row in edges], 'o-',
               label=f'rank_grasps, N = {CONE_EDGES_COUNT}')
    _label_timings(right, 'cone edges m', '3 fingers', [row[0] for row in edges])
    fig.suptitle('Pruned exact grasp search on the demo bottle (hard fingers, mu = 0.5)')
    fig.savefig(target, dpi=120, format='png')


def run(quick: bool = False) -> str:
    """
    Run the benchmark; return its markdown section, as bench/run.py expects.

    ``quick``: small sizes and one repeat, to check that the script runs, not a measurement (the
    figure is drawn but not written).
    """
    head = (16, 3, 8) if quick else HEADLINE
    sizes = SIZES[:3] if quick else SIZES
    repeats = 1 if quick else 3
    # The compiled wrench hull and search bounds (the numpy paths until they load).
    KERNELS.wait()
    KERNELS.wait_search()
    lines = [
        '## Grasp search (rank_grasps, pruned and exact)',
        '',
        'Candidates: area-uniform contacts on the demo bottle (hard fingers, mu = 0.5, seed '
        f'{SEED}), torque scale 1 / radius. Command: `.venv/bin/python -m bench.bench_search` (or '
        '`make bench`). Algorithm and proofs: docs/search.md.',
        '',
        '### Against the exhaustive baseline',
        '',
    ]
    head_lines, per_combination = headline(*head, repeats)
    lines += head_lines
    lines += [
        '### Scaling',
        '',
        f'Median of {repeats} runs for N <= 40 in the N and finger sweeps, one run otherwise. '
        '"exact" is the number of `evaluate_grasp` calls, "refined" the number of bounds '
        'refined by Newton iterations; "baseline (est.)" is the number of combinations times '
        'the cost per combination of the baseline measured above (same k and m only).',
        '',
        '| sweep | N | fingers | m | combinations | time [s] | exact | refined | best epsilon '
        '| baseline (est.) [s] |',
        '|---|---|---|---|---|---|---|---|---|---|',
    ]
    size_points = []
    for count in sizes:
        seconds, result = search(count, 3, 8, repeats=repeats if count <= 40 else 1)
        estimate = math.comb(count, 3) * per_combination
        size_points.append((count, seconds, estimate))
        lines.append(scaling_row('N', count, 3, 8, seconds, result, estimate))
    finger_points = []
    for fingers in FINGERS[:3] if quick else FINGERS:
        count = 12 if quick else FINGERS_COUNT
        seconds, result = search(count, fingers, 8, repeats=repeats)
        finger_points.append((fingers, seconds))
        lines.append(scaling_row('fingers', count, fingers, 8, seconds, result, None))
    edge_points = []
    for edges in CONE_EDGES[:2] if quick else CONE_EDGES:
        count = 16 if quick else CONE_EDGES_COUNT
        seconds, result = search(count, 3, edges, repeats=1)
        edge_points.append((edges, seconds))
        lines.append(scaling_row('cone edges', count, 3, edges, seconds, result, None))
    largest, largest_seconds, _ = size_points[-1]
    count = 16 if quick else HEADLINE[0]
    seconds, result = search(count, 3, 8, 'volume')
    stats = result.outcome.stats
    lines += [
        '',
        f'Issue 18, target 4 at N = 200 (the node plans within 1 s; its core search alone, '
        f'here at N = {largest}, takes {largest_seconds:.2f} s): '
        f'**{"NOT met" if largest != 200 or largest_seconds > 1.0 else "met by the search"}**'
        ' (the node section has the N = 40 part, end to end).',
        '',
        f'Volume metric (N = {count}, 3 fingers, m = 8): {seconds:.2f} s, {stats.evaluated} '
        f'exact evaluations of {stats.combinations} combinations ({stats.closure} in closure): '
        'its bounding-box bound prunes little, the gain is the closure prefilter.',
    ]
    count, fingers, samples = (40, 4, 500) if quick else SAMPLED
    seconds, result = search(count, fingers, 8, samples=samples)
    best = result.ranked_grasps[0].score if result.ranked_grasps else 0.0
    lines += [
        '',
        f'Sampled mode (approximate; N = {count}, {fingers} fingers, m = 8, '
        f'{math.comb(count, fingers):.3g} combinations): {samples} sampled (seed 0) in '
        f'{seconds:.2f} s, {result.outcome.stats.evaluated} exact evaluations, best epsilon '
        f'{best:.4f}.',
        '',
    ]
    if quick:
        figure(size_points, finger_points, edge_points, io.BytesIO())
    else:
        FIGURE.parent.mkdir(parents=True, exist_ok=True)
        figure(size_points, finger_points, edge_points, FIGURE)
        lines += [f'![rank_grasps scaling](figures/{FIGURE.name})', '']
    return '\n'.join(lines)


if __name__ == '__main__':
    print(run())

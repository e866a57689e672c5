#!/usr/bin/env python3
"""
How well grasp quality predicts what the simulation does.

For a handful of trimesh primitives: candidates sampled on the surface, the best grasps by
epsilon, the min-max targets against the weight (by default exact: what the node publishes),
and per grasp

- the quality metrics: epsilon, hull volume, P(force closure) and the robust epsilon (10%
  quantile) of the candidates-only noise model (``robust_quality``) and of the object-model
  noise model (``robust_quality_with_model``), the same Uncertainty and seed for both;
- the simulation's labels (grasp_planner.sim): held (the plain run under gravity) and the
  disturbance margin (the smallest wrench magnitude, over twelve directions, a slow ramp
  reaches before the grasp fails; 0 for a grasp that does not hold).

It prints a markdown table of the Spearman rank correlation of each metric with both labels,
and of the ROC AUC (Mann-Whitney form: the probability that a grasp with the label scores
higher than one without, ties counting one half) for held and for "survives at least the
median disturbance" (margin >= the median margin of the grasps). The per-grasp rows go to
``--csv`` when given. ``--friction-margin``, ``--min-normal-force`` and ``--sim-friction-scale``
change the targets and the simulated friction as in scripts/sim_study.py.

``--objects set`` takes the 22 objects of grasp_planner.sim.object_set instead of the six
primitives (non-convex ones collide as their convex pieces there; a grasp with a contact more
than ``--max-depth`` inside the simulated solid, in a cavity the fingertip cannot reach, is left
out and counted).

Usage (from the repository root)::

    .venv/bin/python scripts/quality_vs_sim.py [--grasps 5] [--samples 50] [--csv out.csv]
    .venv/bin/python scripts/quality_vs_sim.py --friction-margin 0.2 --min-normal-force 1 \
        --sim-friction-scale 0.8
    .venv/bin/python scripts/quality_vs_sim.py --objects set --grasps 10 \
        --friction-margin 0.3 --min-normal-force 1 --optimum-tolerance 0.05 \
        --figure docs/figures/simulation/quality_vs_sim.png
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from typing import Optional, Sequence

from grasp_planner.core import (
    evaluate_grasp,
    robust_quality,
    robust_quality_with_model,
    Uncertainty,
)
from grasp_planner.sim import disturbance_test, SceneRunner, SimulationSettings
from grasp_planner.sim.object_set import collision_parts, hull_depth, object_set
from grasp_planner.sim.plan import plan_targets, primitive_model
from grasp_planner.sim.scene import build_scene
import numpy as np
from scipy import stats

OBJECTS = ('sphere:0.04', 'box:0.05,0.07,0.1', 'box:0.04,0.04,0.12', 'cylinder:0.03,0.12',
           'cylinder:0.05,0.06', 'capsule:0.025,0.08')
FRICTION = 0.5
#: The noise model of both robust metrics.
UNCERTAINTY = Uncertainty(position_std=0.002, normal_std=0.05, friction_std=0.1,
                          pose_translation_std=0.003, pose_rotation_std=0.05)
METRICS = (('epsilon', 'epsilon'), ('volume', 'volume'),
           ('p_fc', 'P(force closure), candidates only'),
           ('p_fc_model', 'P(force closure), object model'),
           ('robust_eps', 'robust epsilon, candidates only'),
           ('robust_eps_model', 'robust epsilon, object model'))


def roc_auc(scores: Sequence[float], labels: Sequence[bool]) -> float:
    """
    Return the ROC AUC of scores for binary labels (Mann-Whitney U / (n+ n-)), NaN if one class.

    The probability that a positive scores above a negative, ties counting one half.
    """
    values = np.asarray(scores, dtype=np.float64)
    positive = np.asarray(labels, dtype=bool)
    high, low = values[positive], values[~positive]
    if high.size == 0 or low.size == 0:
        return math.nan
    above = np.count_nonzero(high[:, None] > low[None, :])
    tied = np.count_nonzero(high[:, None] == low[None, :])
    return float((above + 0.5 * tied) / (high.size * low.size))


def spearman(scores: Sequence[float], values: Sequence[float]) -> float:
    """Return Spearman's rank correlation, NaN when either side is constant."""
    if np.ptp(np.asarray(scores, dtype=float)) == 0.0 or \
            np.ptp(np.asarray(values, dtype=float)) == 0.0:
        return math.nan
    return float(stats.spearmanr(scores, values).statistic)


def roc_points(scores: Sequence[float], labels: Sequence[bool]) -> tuple[np.ndarray, np.ndarray]:
    """Return the ROC curve (false and true positive rates) over every score threshold."""
    values = np.asarray(scores, dtype=np.float64)
    positive = np.asarray(labels, dtype=bool)
    thresholds = np.concatenate([[np.inf], np.unique(values)[::-1]])
    true = [np.count_nonzero(positive & (values >= t)) / max(1, positive.sum())
            for t in thresholds]
    false = [np.count_nonzero(~positive & (values >= t)) / max(1, (~positive).sum())
             for t in thresholds]
    return np.array(false), np.array(true)


def write_figure(rows: list[dict], path: str, title: str) -> None:
    """Draw the ROC curves against held and epsilon against the disturbance margin."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(11, 4.6), constrained_layout=True)
    curves, scatter = figure.subplots(1, 2)
    held = [r['held'] for r in rows]
    for key, label in METRICS:
        scores = [r[key] for r in rows]
        false, true = roc_points(scores, held)
        curves.plot(false, true, label=f'{label} ({cell(roc_auc(scores, held))})')
    curves.plot([0, 1], [0, 1], color='0.6', linestyle=':')
    curves.set_xlabel('false positive rate (grasps that fail, scored above the threshold)')
    curves.set_ylabel('true positive rate (grasps that hold)')
    curves.set_title('ROC against held (AUC)')
    curves.legend(fontsize=7, loc='lower right')
    epsilon = np.array([r['epsilon'] for r in rows])
    margin = np.array([r['margin'] for r in rows])
    mask = np.array(held, dtype=bool)
    scatter.scatter(epsilon[mask], margin[mask], s=12, label='held')
    scatter.scatter(epsilon[~mask], margin[~mask], s=12, marker='x', label='not held')
    scatter.set_xlabel('epsilon (torque-scaled wrench hull, unit forces)')
    scatter.set_ylabel('disturbance margin [N] (0: not held)')
    scatter.set_title('epsilon against the disturbance a grasp survives')
    scatter.legend(fontsize=8)
    figure.suptitle(title, fontsize=9)
    figure.savefig(path, dpi=110)


def cell(value: float) -> str:
    """Format a statistic for the table."""
    return 'n/a' if math.isnan(value) else f'{value:+.2f}' if value < 0 else f'{value:.2f}'


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the study and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--grasps', type=int, default=5, help='best grasps per object')
    parser.add_argument('--candidates', type=int, default=24)
    parser.add_argument('--samples', type=int, default=50, help='noise samples per grasp')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--duration', type=float, default=1.0, help='simulated seconds')
    parser.add_argument('--rate', type=float, default=5.0, help='disturbance ramp [N/s]')
    parser.add_argument('--max-magnitude', type=float, default=5.0,
                        help='a ramp stops here [N]')
    parser.add_argument('--friction-margin', type=float, default=0.0,
                        help='plan the targets with (1 - M) mu')
    parser.add_argument('--min-normal-force', type=float, default=0.0,
                        help='every normal force at least this [N]')
    parser.add_argument('--optimum-tolerance', type=float, default=0.0,
                        help='the unique target within (1 + T) of the min-max optimum')
    parser.add_argument('--sim-friction-scale', type=float, default=1.0,
                        help='simulated mu / planned mu')
    parser.add_argument('--objects', choices=('primitives', 'set'), default='primitives',
                        help='the six primitives or the 22 objects of the object set')
    parser.add_argument('--max-depth', type=float, default=0.001,
                        help='leave out grasps with a contact deeper inside the simulated '
                        'solid [m]')
    parser.add_argument('--csv', help='write the per-grasp rows here')
    parser.add_argument('--figure', help='write the ROC curves and a scatter plot here (PNG)')
    args = parser.parse_args(argv)
    start = time.perf_counter()
    rows = []
    unreachable = 0
    builders = ({spec: (lambda s=spec: primitive_model(s)) for spec in OBJECTS}
                if args.objects == 'primitives' else object_set())
    for spec, build in builders.items():
        model = build()
        parts = collision_parts(spec) if args.objects == 'set' else None
        for target in plan_targets(model, 3, args.candidates, args.seed, FRICTION,
                                   args.grasps, args.friction_margin, args.min_normal_force,
                                   optimum_tolerance=args.optimum_tolerance):
            if hull_depth(model, target.grasp.positions, parts) > args.max_depth:
                unreachable += 1
                continue
            quality = evaluate_grasp(target.grasp)
            plain = robust_quality(target.grasp, UNCERTAINTY, args.samples, args.seed)
            landed = robust_quality_with_model(model, target.grasp, UNCERTAINTY, args.samples,
                                               args.seed)
            settings = SimulationSettings(duration=args.duration,
                                          friction_scale=args.sim_friction_scale)
            held, margin = False, 0.0
            if target.feasible:
                runner = SceneRunner(build_scene(model, target.grasp, target.forces,
                                                 settings=settings, collision_parts=parts))
                held = runner.run().held
                if held:
                    margin = disturbance_test(runner, args.rate, args.max_magnitude).margin
            rows.append({
                'object': spec, 'rank': target.rank, 'epsilon': quality.epsilon,
                'volume': quality.volume, 'p_fc': plain.p_force_closure,
                'p_fc_model': landed.p_force_closure, 'p_lost': landed.p_lost,
                'robust_eps': plain.epsilon_quantile,
                'robust_eps_model': landed.epsilon_quantile, 'held': held,
                'margin': margin})
            print(f'{spec} #{target.rank}: eps {quality.epsilon:.3f} P {plain.p_force_closure:.2f}'
                  f' / {landed.p_force_closure:.2f} held {held} margin {margin:.2f} N '
                  f'({time.perf_counter() - start:.0f} s)', file=sys.stderr)
    if args.csv:
        with open(args.csv, 'w', newline='') as stream:
            writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    if args.figure:
        write_figure(rows, args.figure,
                     f'{len(rows)} grasps ({args.objects}, best {args.grasps} each); targets: '
                     f'friction margin {args.friction_margin:g}, min normal force '
                     f'{args.min_normal_force:g} N, tolerance {args.optimum_tolerance:g}; '
                     f'simulated mu x {args.sim_friction_scale:g}')
    held = [r['held'] for r in rows]
    margins = [r['margin'] for r in rows]
    median = float(np.median(margins))
    survives = [m >= median for m in margins]
    print(f'{len(builders)} objects x best {args.grasps} grasps of {args.candidates} '
          f'candidates (seed {args.seed}) = {len(rows)} grasps ({unreachable} left out: a '
          f'contact deeper than {args.max_depth:g} m inside the simulated solid), mu '
          f'{FRICTION}; targets: min-max with friction margin {args.friction_margin:g}, min '
          f'normal force {args.min_normal_force:g} N, optimum tolerance '
          f'{args.optimum_tolerance:g}; simulated mu x {args.sim_friction_scale:g}, '
          f'{args.duration:g} s; held {sum(held)}/{len(rows)}, margin >= median '
          f'({median:.2f} N) {sum(survives)}/{len(rows)}; {args.samples} noise samples per '
          'grasp.\n')
    print('| metric | Spearman vs held | AUC held | Spearman vs margin | '
          'AUC margin >= median |')
    print('|---|---|---|---|---|')
    for key, label in METRICS:
        scores = [r[key] for r in rows]
        print(f'| {label} | {cell(spearman(scores, held))} | {cell(roc_auc(scores, held))} | '
              f'{cell(spearman(scores, margins))} | {cell(roc_auc(scores, survives))} |')
    lost = np.mean([r['p_lost'] for r in rows])
    print(f'\nMean fraction of object-model samples with a lost contact: {lost:.3f}.')
    print(f'\n({time.perf_counter() - start:.0f} s)', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())

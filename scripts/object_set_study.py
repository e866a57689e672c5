#!/usr/bin/env python3
"""
Simulate the node's default targets on objects no one tuned for (docs/simulation.md, 9).

The 22 objects of :mod:`grasp_planner.sim.object_set` (or, with ``--set held_out``, the 22 of
its held-out set), each planned by the ROS-free planner with the node's default parameters,
the best grasp's published targets simulated for 2 s with the simulated friction equal to the
planned one and 0.8 x it; the same with the best grasp by quality alone (fingertip_stiffness
0) and for the plain exact optimum (friction margin, minimum normal force, optimum tolerance
and fingertip_stiffness all 0). Prints the markdown tables of docs/simulation.md and writes
the figure.

Usage (from the repository root)::

    .venv/bin/python scripts/object_set_study.py [--figure docs/figures/simulation/object_set.png]
    .venv/bin/python scripts/object_set_study.py --set held_out
    .venv/bin/python scripts/object_set_study.py --variant margin0.4=friction_margin:0.4
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any, Optional, Sequence

from grasp_planner.planning.parameters import GraspPlannerParameters, SPECS
from grasp_planner.sim.object_set import (
    diagnose,
    EXACT_OPTIMUM,
    held_out_set,
    HULL_TOLERANCE,
    object_set,
    ObjectRun,
    plan_object,
    PlannedObject,
    RANKED_ONLY,
    run_object,
)
import numpy as np

SCALES = (1.0, 0.8)


def _variant(text: str) -> tuple[str, dict[str, Any]]:
    """Parse ``LABEL=name:value,...``, each value as its parameter's type (int, float, str)."""
    label, _, spec = text.partition('=')
    values: dict[str, Any] = {}
    for item in spec.split(','):
        name, _, value = item.partition(':')
        kind = SPECS[name].value_type if name in SPECS else float
        values[name] = kind(value) if kind in (int, float) else value
    return label, values


def _cell(run: ObjectRun) -> str:
    if run.outcome == 'no targets':
        return 'no targets'
    return (f'{"H" if run.held else "."} {1000.0 * run.drift:.2g} mm '
            f'{math.degrees(run.tilt):.2g}°')


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Plan, simulate and print the tables; write the figure."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--duration', type=float, default=2.0, help='simulated seconds')
    parser.add_argument('--figure', default='', help='PNG path of the figure (none if empty)')
    parser.add_argument('--variant', action='append', default=[], type=_variant,
                        help='LABEL=name:value,... extra parameter overrides to measure')
    parser.add_argument('--objects', default='', help='comma-separated subset of the names')
    parser.add_argument('--diagnose', action='store_true',
                        help='for each run not held: its targets and two diagnostic runs')
    parser.add_argument('--set', choices=('objects', 'held_out'), default='objects',
                        help='the object set, or the held-out set of other objects')
    args = parser.parse_args(argv)
    start = time.perf_counter()
    defaults = GraspPlannerParameters()
    default_label = (f'node defaults (margin {defaults.friction_margin:g}, min normal '
                     f'{defaults.min_normal_force:g} N, tolerance '
                     f'{defaults.force_optimum_tolerance:g})')
    variants: list[tuple[str, dict[str, Any]]] = [
        (default_label, {}), ('plain exact optimum', dict(EXACT_OPTIMUM)),
        ('node defaults, best grasp by quality only', dict(RANKED_ONLY))] + args.variant
    builders = object_set() if args.set == 'objects' else held_out_set()
    names = [n for n in builders if not args.objects or n in args.objects.split(',')]
    models = {name: builders[name]() for name in names}
    results: dict[str, dict[str, tuple[PlannedObject, list[ObjectRun]]]] = {}
    for label, overrides in variants:
        results[label] = {}
        for name in names:
            planned = plan_object(name, models[name], overrides)
            runs = [run_object(planned, scale, args.duration) for scale in SCALES]
            results[label][name] = (planned, runs)
    reference = results['plain exact optimum']
    print(f'{len(names)} objects, the best grasp of each as the planner ranks it with the '
          f"node's parameters, simulated {args.duration:g} s; held = drift < 2 mm and tilt < "
          '2 deg throughout.\n')
    print('| targets | objects with a grasp | held, sim mu = planned | held, 0.8 x planned | '
          'held where the contacts are on the simulated surface (planned / 0.8 x) | '
          'max force / exact optimum |')
    print('|---|---|---|---|---|---|')
    for label, _ in variants:
        rows = results[label]
        closure = [n for n in names if rows[n][0].grasps > 0]
        convex = [n for n in closure if rows[n][0].off_hull <= HULL_TOLERANCE]
        held = [sum(rows[n][1][i].held for n in closure) for i in range(len(SCALES))]
        held_convex = [sum(rows[n][1][i].held for n in convex) for i in range(len(SCALES))]
        ratios = [rows[n][0].max_force / reference[n][0].max_force for n in closure
                  if rows[n][0].forces is not None and reference[n][0].max_force > 0.0]
        cost = f'{np.mean(ratios):.2f} (max {np.max(ratios):.2f})' if ratios else '-'
        count = len(closure)
        print(f'| {label} | {count}/{len(names)} | {held[0]}/{count} '
              f'({100.0 * held[0] / max(count, 1):.0f} %) | {held[1]}/{count} '
              f'({100.0 * held[1] / max(count, 1):.0f} %) | {held_convex[0]}/{len(convex)} / '
              f'{held_convex[1]}/{len(convex)} | {cost} |')
    print('\nPer object (H = held, . = not; largest drift and tilt), mass, the largest target '
          'force, the place of the published grasp in the quality ranking (0 = best) and the '
          'critical stiffness K* of its targets:\n')
    header = '| object | mass [kg] | contact depth in the hull [mm] |'
    for label, _ in variants:
        short = label.split(' (')[0]
        header += f' {short}: max force [N], rank, K* [N/m] | sim mu = planned | 0.8 x |'
    print(header)
    print('|---' * (3 + 3 * len(variants)) + '|')
    for name in names:
        depth = max(0.0, 1000.0 * results[variants[0][0]][name][0].off_hull)
        line = f'| {name} | {models[name].mass:.3f} | {depth:.1f} |'
        for label, _ in variants:
            planned, runs = results[label][name]
            line += (f' {planned.max_force:.2f}, {planned.rank}, {planned.stiffness:.0f} | '
                     f'{_cell(runs[0])} | {_cell(runs[1])} |')
        print(line)
    if args.diagnose:
        _diagnoses(names, results, [label for label, _ in variants if label !=
                                    'plain exact optimum'], args.duration)
    if args.figure:
        _figure(args.figure, names, results, [label for label, _ in variants[:2]])
        print(f'\nfigure: {args.figure}', file=sys.stderr)
    print(f'({time.perf_counter() - start:.0f} s)', file=sys.stderr)
    return 0


def _diagnoses(names: Sequence[str], results: Any, labels: Sequence[str],
               duration: float) -> None:
    print('\nThe runs not held, and why (diagnostic runs: no friction creep = the noslip '
          'solver of MuJoCo; 2 x K = twice the controller stiffness, same damping ratio):\n')
    print('| targets | object | sim mu / planned | max force / weight | K* [N/m] | largest '
          'tangential target [N] | largest cone use | run | no friction creep | 2 x K |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    for label in labels:
        for name in names:
            planned, runs = results[label][name]
            for scale, run in zip(SCALES, runs):
                found = None if run.held else diagnose(planned, scale, duration)
                if found is None:
                    continue
                print(f'| {label.split(" (")[0]} | {name} | {scale:g} | '
                      f'{found.weight_ratio:.2f} | {found.stiffness:.0f} | '
                      f'{found.tangential:.2f} | {found.cone_use:.2f} | {_cell(run)} | '
                      f'{_cell(found.no_creep)} | {_cell(found.stiffer)} |')


def _figure(path: str, names: Sequence[str], results: Any, labels: Sequence[str]) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True)
    x = np.arange(len(names))
    for axis, index, title in zip(axes, range(len(SCALES)),
                                  ('sim mu = planned', 'sim mu = 0.8 x planned')):
        for offset, label, marker in zip((-0.15, 0.15), labels, ('o', 's')):
            drift = [max(results[label][n][1][index].drift, 1e-5) for n in names]
            tilt = [results[label][n][1][index].tilt for n in names]
            # One number per run: how far past the held thresholds (1 = on the threshold).
            worst = [min(max(d / 0.002, math.degrees(t) / 2.0), 100.0)
                     for d, t in zip(drift, tilt)]
            axis.scatter(x + offset, worst, marker=marker, label=label.split(' (')[0])
        axis.axhline(1.0, color='k', linewidth=0.8)
        axis.set_yscale('log')
        axis.set_xticks(x)
        axis.set_xticklabels(names, rotation=70, fontsize=7)
        axis.set_title(title)
    axes[0].set_ylabel('max(drift / 2 mm, tilt / 2°), capped at 100')
    axes[0].legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=90)


if __name__ == '__main__':
    sys.exit(main())

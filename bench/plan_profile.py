"""
Where a node-sized plan spends its time: the ROS-free planner, part by part.

Not a benchmark of ``make bench`` (no target, no section of docs/benchmarks.md): a tool for
whoever works on the node's end-to-end time (issue 18, target 4). It plans the node
benchmark's candidates (``bench.bench_node``: N on a 5 cm sphere, three fingers, the node's
parameters) with :class:`grasp_planner.planning.planner.GraspPlanner` several times, timing
the whole plan and, by wrapping them, its parts: the contact parameters, the search
(``rank_grasps``), the force optimizers' construction, their solves and the stable-first
order; then the outputs the node builds from the plan (``msg_adapters``), which it builds
before it publishes any. Medians over the repeats::

    .venv/bin/python -m bench.plan_profile              # N = 40
    .venv/bin/python -m bench.plan_profile --count 80 --repeats 5

The parts are wall-clock times in this process; the node adds DDS and its executor.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time
from typing import Any, Callable, Optional, Sequence

from bench.bench_node import NODE_PARAMETERS, sphere_candidates
from grasp_planner.core import load_force_kernel
from grasp_planner.core._fast_hull import KERNELS
from grasp_planner.planning import pipeline, planner as planner_module, ranking_cache
from grasp_planner.planning.parameters import from_values
from grasp_planner.planning.planner import GraspPlanner
import msg_adapters
from msg_adapters import Transform
import numpy as np
from std_msgs.msg import Header

#: The planner's parts that are timed, by the module attribute the planner calls.
PARTS = (('contacts_with_parameters', (pipeline, ranking_cache, planner_module)),
         ('rank_grasps', (pipeline, ranking_cache, planner_module)),
         ('force_optimizers', (pipeline, ranking_cache, planner_module)),
         ('solve_forces', (pipeline, ranking_cache, planner_module)),
         ('stable_first', (pipeline, ranking_cache, planner_module)))


def _timed(function: Callable[..., Any], name: str,
           spent: dict[str, float]) -> Callable[..., Any]:
    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            spent[name] = spent.get(name, 0.0) + time.perf_counter() - start
    return wrapper


def _outputs(result: Any) -> dict[str, float]:
    """Time building the node's plan outputs (as GraspPlannerNode._messages does) [s]."""
    pose = Transform(result.object_pose.rotation, result.object_pose.translation)
    header = Header(frame_id='world')
    grasps = [g.ranked for g in result.grasps]
    frames = [(g.frame_rotation, g.frame_origin) for g in result.grasps]
    times: dict[str, float] = {}

    def clock(name: str, build: Callable[[], Any]) -> Any:
        start = time.perf_counter()
        value = build()
        times[name] = time.perf_counter() - start
        return value

    wrenches = clock('contact_wrenches', lambda: msg_adapters.force_solution_to_wrenches(
        result.grasps[0].force, grasps[0], pose))
    clock('markers', lambda: msg_adapters.grasp_markers(
        grasps, header, object_transform=pose, contact_forces=wrenches[:, :3]))
    clock('ranked_grasps', lambda: msg_adapters.ranked_grasps_to_pose_array(
        grasps, frames, header, pose))
    clock('grasp_contacts', lambda: msg_adapters.grasp_contacts_to_pose_array(
        grasps, header, pose))
    clock('grasp_scores', lambda: msg_adapters.scores_to_multiarray(
        grasps, result.max_contact_forces(), result.score_extra_columns()))
    return times


def profile(count: int, repeats: int) -> list[tuple[str, float]]:
    """Return (part, median seconds) of planning ``count`` sphere candidates ``repeats`` times."""
    load_force_kernel(None)
    KERNELS.wait()
    KERNELS.wait_search()
    planner = GraspPlanner(from_values(dict(NODE_PARAMETERS)))
    contacts = sphere_candidates(count)
    runs: list[dict[str, float]] = []
    saved = []
    for name, modules in PARTS:
        for module in modules:
            if hasattr(module, name):
                saved.append((module, name, getattr(module, name)))
    try:
        for index in range(repeats + 1):
            spent: dict[str, float] = {}
            for module, name, original in saved:
                setattr(module, name, _timed(original, name, spent))
            stamp = 10 ** 9 + index
            planner.set_object_pose(np.eye(3), np.zeros(3), stamp)
            planner.set_candidates(contacts, stamp, in_world_frame=False)
            start = time.perf_counter()
            result = planner.plan(stamp)
            spent['plan (all of the above and the rest)'] = time.perf_counter() - start
            if not result.grasps:
                raise RuntimeError(f'the plan has no grasps: {result.status} {result.message}')
            for name, seconds in _outputs(result).items():
                spent[f'output {name}'] = seconds
            if index:   # the first plan warms the caches
                runs.append(spent)
    finally:
        for module, name, original in saved:
            setattr(module, name, original)
    names = list(runs[0])
    return [(name, statistics.median(run.get(name, 0.0) for run in runs)) for name in names]


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Print the profile as a table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--count', type=int, default=40, help='candidates on the sphere')
    parser.add_argument('--repeats', type=int, default=7, help='timed plans (median)')
    arguments = parser.parse_args(argv)
    print(f'N = {arguments.count}, {arguments.repeats} plans, medians [ms]:')
    for name, seconds in profile(arguments.count, arguments.repeats):
        print(f'  {name:<40} {1e3 * seconds:8.1f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

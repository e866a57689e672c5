"""
The node's force target parameters, as the core's options, and the choice of grasp they imply.

docs/core.md, "Targets that survive execution", says what they mean. The parameter table
(:mod:`grasp_planner.planning.parameters`) declares them, tagged as invalidating the force
optimizers; the pipeline passes :func:`target_options` to every
:class:`grasp_planner.core.ForceOptimizer` it builds for the planner.

:func:`stable_first` orders the ranked grasps by whether their targets are a stable hold for
the executing controller (``fingertip_stiffness``): the targets are fixed feed-forward forces,
and a squeeze at a short lever turns the object in compliant fingertips
(:func:`grasp_planner.core.force_stiffness.critical_stiffness`; docs/simulation.md, section 9).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from grasp_planner.core._typing import ArrayLike
from grasp_planner.core.force_stiffness import critical_stiffness
from grasp_planner.core.forces import ForceSolution
import numpy as np

#: A grasp is stable enough when its critical stiffness is at most this share of the
#: controller's stiffness (a safety factor of 2, as the friction margin is one for friction).
STIFFNESS_SHARE = 0.5


def target_options(params: Any) -> dict[str, float]:
    """Return the ForceOptimizer keywords of a parameter snapshot's target parameters."""
    return {'friction_margin': float(params.friction_margin),
            'min_normal_force': float(params.min_normal_force),
            'optimum_tolerance': float(params.force_optimum_tolerance)}


def grasp_critical_stiffness(grasp: Any, solution: ForceSolution,
                             center_of_mass: ArrayLike) -> float:
    """Return the critical stiffness [N/m] of a grasp's targets (inf without usable ones)."""
    forces = np.asarray(solution.world_forces)
    if not solution.ok or grasp.dim != 3 or not np.all(np.isfinite(forces)):
        return math.inf   # a non-finite solution is refused before publishing, not here
    return critical_stiffness(grasp.positions, solution.world_forces, center_of_mass)


def stable_first(grasps: Sequence[Any], solutions: Sequence[ForceSolution],
                 center_of_mass: ArrayLike, stiffness: float) -> list[int]:
    """
    Return the publishing order of ranked grasps (indices, best first).

    With ``stiffness`` > 0 [N/m]: first, in their ranked order, the grasps whose targets
    need at most :data:`STIFFNESS_SHARE` of it (critical stiffness); then the others, least
    critical stiffness first (ties and grasps without feasible targets in ranked order).
    With 0, the ranked order; also when the best-ranked grasp has no feasible targets (the
    plan is force_infeasible, as without the check) or the grasps are planar.
    """
    order = list(range(len(grasps)))
    if stiffness <= 0.0 or not grasps or grasps[0].grasp.dim != 3 or not solutions[0].ok:
        return order
    needed = [grasp_critical_stiffness(g.grasp, s, center_of_mass)
              for g, s in zip(grasps, solutions)]
    limit = STIFFNESS_SHARE * stiffness
    return sorted(order, key=lambda i: (needed[i] > limit,
                                        needed[i] if needed[i] > limit else 0.0, i))

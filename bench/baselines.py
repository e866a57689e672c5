"""
Plain baselines the benchmarks compare against, written as a careful user would write them.

:func:`exhaustive_epsilon_ranking` ranks grasps the textbook way: for every combination of
``fingers`` candidates, the closure linear program of Theorem 5.2.3 (scipy ``linprog``,
HiGHS) and, for the grasps in closure, scipy ``ConvexHull`` of the primitive wrenches, epsilon
being the smallest facet distance from the origin. Nothing in it is slowed down on purpose:
the primitive wrenches of each candidate are computed once, the hull is only built for grasps
the LP finds in closure (the cheaper order), and the LP is the small feasibility problem.
"""

from __future__ import annotations

import itertools
from typing import Optional, Sequence

from grasp_planner.core import Contact, contact_primitive_wrenches, Grasp
from grasp_planner.core.robust import perturbed_grasps, Uncertainty
import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError


def closure_lp(wrenches: np.ndarray) -> bool:
    """
    Decide force closure by Theorem 5.2.3.

    The wrenches positively span R^n when they have rank n and some combination with every
    weight >= 1 (a strictly positive one, rescaled) sums to zero: the LP
    ``min sum beta  s.t.  W^T beta = 0, beta >= 1`` is feasible.

    Parameters
    ----------
    wrenches : (N, n) float
        Primitive wrenches as rows.

    Returns
    -------
    bool
        True in force closure.

    """
    count, dim = wrenches.shape
    if count < dim + 1 or np.linalg.matrix_rank(wrenches) < dim:
        return False
    result = linprog(np.ones(count), A_eq=wrenches.T, b_eq=np.zeros(dim),
                     bounds=(1.0, None), method='highs')
    return bool(result.status == 0)


def hull_epsilon(wrenches: np.ndarray) -> float:
    """
    Return the smallest distance from the origin to a facet plane of the wrench hull.

    Parameters
    ----------
    wrenches : (N, n) float
        Primitive wrenches as rows, spanning R^n affinely.

    Returns
    -------
    float
        epsilon (negative when the origin is outside the hull); 0.0 for a flat hull.

    """
    try:
        hull = ConvexHull(wrenches)
    except QhullError:
        return 0.0
    return float(np.min(-hull.equations[:, -1]))


def exhaustive_epsilon_ranking(candidates: Sequence[Contact], fingers: int,
                               center_of_mass: Optional[np.ndarray], torque_scale: float,
                               cone_edges: int, max_grasps: int
                               ) -> list[tuple[float, tuple[int, ...]]]:
    """
    Rank every combination of candidates by epsilon, the plain way.

    Parameters
    ----------
    candidates : sequence of Contact
        Candidate contacts in the object frame.
    fingers : int
        Contacts per grasp.
    center_of_mass : (dim,) float or None
        Centre of mass [m] (the origin when None).
    torque_scale : float
        lambda [1/m].
    cone_edges : int
        m, edges per linearized cone.
    max_grasps : int
        Length of the returned list.

    Returns
    -------
    list of (epsilon, contact_indices)
        The closure grasps, best first (ties by indices).

    """
    dim = candidates[0].dim if candidates else 3
    center = np.zeros(dim) if center_of_mass is None else np.asarray(center_of_mass, float)
    blocks = [contact_primitive_wrenches(c, center, cone_edges, torque_scale)
              for c in candidates]
    ranked = []
    for indices in itertools.combinations(range(len(candidates)), fingers):
        wrenches = np.vstack([blocks[i] for i in indices])
        if not closure_lp(wrenches):
            continue
        epsilon = hull_epsilon(wrenches)
        if epsilon > 0.0:
            ranked.append((epsilon, indices))
    ranked.sort(key=lambda item: (-item[0], item[1]))
    return ranked[:max_grasps]


def robust_quality_per_sample(grasp: Grasp, uncertainty: Uncertainty, samples: int, seed: int = 0,
                              cone_edges: int = 8) -> tuple[list[bool], list[float]]:
    """
    Return each sample's closure and epsilon as ``robust_quality`` computed them before issue 18.

    One :class:`Grasp` per sample (``perturbed_grasps``), its primitive wrenches, the
    shortcuts of ``sample_quality`` and qhull with HiGHS near the boundary: run it inside
    ``grasp_planner.core._fast_hull.oracle_path()`` to switch the compiled hull and closure LP
    off, as they did not exist then.

    Parameters
    ----------
    grasp, uncertainty, samples, seed, cone_edges
        As for ``robust_quality``.

    Returns
    -------
    (list of bool, list of float)
        Force closure and epsilon per sample, in draw order.

    """
    from grasp_planner.core._robust_sample import candidate_directions, sample_quality

    directions = candidate_directions(grasp, cone_edges)
    answers = [sample_quality(sample, cone_edges, directions)
               for sample in perturbed_grasps(grasp, uncertainty, samples, seed)]
    return [closure for closure, _ in answers], [epsilon for _, epsilon in answers]

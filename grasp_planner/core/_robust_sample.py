"""
How robust_quality decides one perturbed grasp: exact shortcuts, evaluate_grasp near the boundary.

:func:`sample_quality` gives the force closure and epsilon that
:func:`grasp_planner.core.quality.evaluate_grasp` gives, skipping its closure LP where a
separating direction or the hull's nearest facet makes the answer certain (docs/robust.md,
"Evaluation"). :func:`grasp_planner.core.robust.robust_quality` and
:func:`grasp_planner.core.robust_model.robust_quality_with_model` call it for every sample.
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Optional

from grasp_planner.core import _fast_hull
from grasp_planner.core._typing import BoolArray, FloatArray
from grasp_planner.core.contact import Grasp
from grasp_planner.core.quality import DEFAULT_TOLERANCES, evaluate_grasp, GraspQuality
from grasp_planner.core.wrench import primitive_wrenches
import numpy as np
from scipy.spatial import ConvexHull, QhullError


#: Relative margin (of the wrench scale R) beyond which the shortcuts of robust_quality decide
#: a sample without the closure LP: 100 times the LP's closure tolerance (1e-6).
DECISIVE_MARGIN = 1e-4


def candidate_directions(grasp: Grasp, cone_edges: int) -> FloatArray:
    """
    Return unit wrench directions likely to separate a perturbed grasp's wrenches from the origin.

    The outward facet normals of the nominal wrench hull (a sample that leaves closure
    usually does so across a facet near a nominal one) and the coordinate axes.

    Returns
    -------
    (n, C) float, unit columns

    """
    dim = grasp.wrench_dim
    axes = np.hstack([np.eye(dim), -np.eye(dim)])
    wrenches, _ = primitive_wrenches(grasp, cone_edges)
    scale = float(np.max(np.linalg.norm(wrenches, axis=1)))
    if wrenches.shape[0] <= dim or scale == 0.0:
        return axes
    try:
        hull = ConvexHull(wrenches / scale)
    except QhullError:
        return axes
    normals = hull.equations[:, :-1]
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    return np.asarray(np.hstack([normals.T, axes]), dtype=np.float64)


def sample_quality(sample: Grasp, cone_edges: int,
                   directions: FloatArray) -> tuple[bool, float]:
    """
    Force closure and epsilon of one grasp, equal to :func:`evaluate_grasp`'s.

    Mirrors ``evaluate_wrenches`` on the same normalized wrenches ``W / R`` and its
    tolerances, and skips its closure LP where the answer is certain:

    - a direction u with ``max_j u . w_j / R < -DECISIVE_MARGIN`` separates the wrenches from
      the origin, so no positive combination sums to zero (the LP is infeasible): not in
      closure;
    - rank or count short of the wrench dimension: not in closure (evaluate_grasp's LP is not
      run then either);
    - the hull evaluate_grasp builds from the same array (the compiled one of
      :mod:`grasp_planner.core._fast_hull`, or qhull where that falls back, as in
      evaluate_grasp) has its nearest facet at distance ``e``; for ``e > DECISIVE_MARGIN``
      the LP margin is at least ``e / (1 + e)``, far above its tolerance, so closure holds
      with epsilon ``e R``, the very number evaluate_grasp returns; for
      ``e < -DECISIVE_MARGIN`` that facet separates: not in closure;
    - near the boundary, a set the compiled closure simplex proves out of closure (a Farkas
      plane, or a dual bound t* <= 1e-8 far below the LP tolerance) is not in closure, as
      evaluate_grasp decides it, without the HiGHS solve evaluate_grasp would still run for
      the margin's value (the common case near the boundary: the origin on a facet, t* = 0).

    Anything else is evaluated by :func:`evaluate_grasp` itself.
    """
    wrenches, _ = primitive_wrenches(sample, cone_edges)
    return wrench_quality(wrenches, directions, lambda: evaluate_grasp(sample, cone_edges))


def wrench_quality(wrenches: FloatArray, directions: FloatArray,
                   exact: Callable[[], GraspQuality]) -> tuple[bool, float]:
    """
    Force closure and epsilon of a grasp from its primitive wrenches, as :func:`sample_quality`.

    Parameters
    ----------
    wrenches : (N, n) float
        ``primitive_wrenches`` of the grasp.
    directions : (n, C) float
        :func:`candidate_directions` of the nominal grasp.
    exact : callable
        ``evaluate_grasp`` of the grasp, called only near the boundary.

    Returns
    -------
    (bool, float)
        Force closure and epsilon.

    """
    count, dim = wrenches.shape
    scale = float(np.max(np.linalg.norm(wrenches, axis=1)))
    if scale == 0.0 or count < dim + 1:
        return False, 0.0
    unit = wrenches / scale
    if float(np.min(np.max(unit @ directions, axis=0))) < -DECISIVE_MARGIN:
        return False, 0.0
    tolerances = DEFAULT_TOLERANCES
    singular = np.linalg.svd(unit, compute_uv=False)
    cutoff = tolerances.rank * float(singular[0])
    if int(np.count_nonzero(singular > cutoff)) < dim:
        return False, 0.0
    centred = unit - unit.mean(axis=0)
    if int(np.count_nonzero(np.linalg.svd(centred, compute_uv=False) > cutoff)) < dim:
        return False, 0.0
    return hull_quality(unit, scale, exact)


def hull_quality(unit: FloatArray, scale: float,
                 exact: Callable[[], GraspQuality]) -> tuple[bool, float]:
    """
    Finish :func:`wrench_quality` for wrenches that passed its separation and rank checks.

    ``unit`` is the (N, n) wrench array divided by its largest norm ``scale``; the nearest
    facet decides, then the compiled closure simplex, then ``exact``.
    """
    fast = _fast_hull.nearest_facet(unit)
    if fast is not None:
        nearest = fast.epsilon
    else:
        try:
            hull = ConvexHull(unit)
        except QhullError:
            hull = None
        nearest = 0.0
        if hull is not None:
            distances = -hull.equations[:, -1]
            nearest = float(distances[int(np.argmin(distances))])
    if nearest > DECISIVE_MARGIN:
        return True, nearest * scale
    if nearest < -DECISIVE_MARGIN:
        return False, 0.0
    if _fast_hull.closure_certified(unit) is False:
        # Proved out of closure: evaluate_grasp's decision, without its LP solve for the
        # margin's value (epsilon is 0 out of closure).
        return False, 0.0
    quality = exact()
    return bool(quality.force_closure), float(quality.epsilon)


#: Samples whose checks :func:`prescreen` stacks at once (its products with the candidate
#: directions are (S, N, C) arrays: about 35 MB at 256 samples, 24 wrenches and 700 directions).
PRESCREEN_CHUNK = 256
#: Half-width of the band around a prescreen threshold inside which :func:`prescreen` leaves
#: the sample to :func:`wrench_quality`, relative to the wrench scale (the support check) or
#: to the largest singular value (the rank checks). The batched products, means and
#: decompositions may round differently from the per-sample ones, by a few units of 1e-16
#: relative; outside the band both give the same decision.
PRESCREEN_BAND = 1e-12


class Screen(NamedTuple):
    """:func:`prescreen`'s answer for one sample: out of closure, or its normalized wrenches."""

    #: A check put the sample out of closure (:func:`wrench_quality` gives ``(False, 0.0)``).
    out: bool
    #: The wrenches divided by ``scale`` (None when ``out``).
    unit: Optional[FloatArray]
    #: The largest wrench norm, as :func:`wrench_quality` computes it.
    scale: float


def prescreen(rows: list[Optional[FloatArray]],
              directions: FloatArray) -> list[Optional[Screen]]:
    """
    Run the separation and rank checks of :func:`wrench_quality` on many samples at once.

    Samples whose wrench arrays share a shape are stacked, and each check runs once on the
    stack. Entry ``s`` is a :class:`Screen` with ``out`` where a check puts sample ``s`` out
    of closure (the answer of :func:`wrench_quality`: ``(False, 0.0)``), one with ``unit`` and
    ``scale`` where every check passes (then :func:`hull_quality` ``(unit, scale, exact)`` is
    its answer), and None where
    a value falls within :data:`PRESCREEN_BAND` of its threshold or the sample is not batched
    (then :func:`wrench_quality` decides it alone). ``scale`` is the largest wrench norm as
    :func:`wrench_quality` computes it, bit for bit (a sum of at most 8 squares along the last
    axis, in the same order whatever the batch), and ``unit`` is the array divided by it.

    Parameters
    ----------
    rows : list of (N_s, n) float or None
        The samples' primitive wrenches; None entries are left as None.
    directions : (n, C) float
        :func:`candidate_directions` of the nominal grasp.

    """
    screens: list[Optional[Screen]] = [None] * len(rows)
    groups: dict[tuple[int, ...], list[int]] = {}
    for index, row in enumerate(rows):
        if row is not None:
            groups.setdefault(row.shape, []).append(index)
    for (count, dim), indices in groups.items():
        if count < dim + 1 or dim > 8:
            continue
        # In chunks: the products with the directions are (S, N, C) arrays.
        for begin in range(0, len(indices), PRESCREEN_CHUNK):
            members = indices[begin:begin + PRESCREEN_CHUNK]
            _prescreen_stack(rows, members, directions, screens)
    return screens


def _prescreen_stack(rows: list[Optional[FloatArray]], members: list[int],
                     directions: FloatArray, screens: list[Optional[Screen]]) -> None:
    """Run :func:`prescreen`'s checks on the same-shape samples ``members``, filling screens."""
    stack = np.stack([rows[index] for index in members])                   # (S, N, n)
    scales = np.max(np.linalg.norm(stack, axis=2), axis=1)
    usable = scales > 0.0
    units = stack / np.where(usable, scales, 1.0)[:, np.newaxis, np.newaxis]
    support = np.min(np.max(units @ directions, axis=1), axis=1) + DECISIVE_MARGIN
    support_out = support < -PRESCREEN_BAND
    support_in = support > PRESCREEN_BAND
    singular = np.linalg.svd(units, compute_uv=False)                      # (S, n)
    top = singular[:, :1]
    rank_out, rank_in = _rank_checks(singular, top)
    centred_out, centred_in = _rank_checks(
        np.linalg.svd(units - units.mean(axis=1, keepdims=True), compute_uv=False), top)
    out = usable & (support_out | rank_out | centred_out)
    passed = usable & ~out & support_in & rank_in & centred_in
    for position, index in enumerate(members):
        if out[position]:
            screens[index] = Screen(True, None, float(scales[position]))
        elif passed[position]:
            screens[index] = Screen(False, units[position], float(scales[position]))


def _rank_checks(singular: FloatArray, top: FloatArray) -> tuple[BoolArray, BoolArray]:
    """
    Rank below n for certain, and rank n for certain, from each matrix's singular values.

    ``singular`` (S, n); a value counts when it exceeds ``DEFAULT_TOLERANCES.rank`` times
    ``top`` (S, 1), the largest singular value of the normalized wrenches, as in
    :func:`wrench_quality`; one within :data:`PRESCREEN_BAND` times ``top`` of that cutoff
    makes the matrix neither.
    """
    cutoff = DEFAULT_TOLERANCES.rank * top
    near = np.any(np.abs(singular - cutoff) <= PRESCREEN_BAND * top, axis=1)
    full = np.all(singular > cutoff, axis=1)
    return ~near & ~full, ~near & full

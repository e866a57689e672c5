"""
Grasp quality under uncertainty: probability of force closure by sampling (Dex-Net).

A grasp is perturbed ``samples`` times under an :class:`Uncertainty` model, every perturbed
grasp is evaluated exactly with :func:`grasp_planner.core.quality.evaluate_grasp`, and the
fraction in force closure estimates P(force closure) (Mahler et al., ICRA 2016; section 5.4.2 of
the reference). Conventions are in :mod:`grasp_planner.core`.

Draw order (stable: a plain loop reproduces it, docs/robust.md). With
``rng = numpy.random.default_rng(seed)``, ``S`` samples, ``k`` contacts and dimension ``d``, the
standard normal arrays are drawn in this order, always, whatever the standard deviations (a zero
standard deviation multiplies its draws by 0, so changing one standard deviation never changes
the draws of another: common random numbers across noise levels):

1. ``position``  ``(S, k, d)`` times ``position_std``
2. ``normal``    ``(S, k, d - 1)`` times ``normal_std`` (components along t1, t2; planar: t)
3. ``friction``  ``(S, k)`` times ``friction_std``
4. ``rotation``  ``(S, 3)`` rotation vector (planar ``(S, 1)`` angle) times ``pose_rotation_std``
5. ``translation`` ``(S, d)`` times ``pose_translation_std``

Sample ``s`` then builds, per contact ``i`` with nominal p, n, t1 (t2 = n x t1), mu:

- ``n' = normalize(n + normal[s, i, 0] t1 + normal[s, i, 1] t2)`` (planar ``n + normal t``);
- ``t1' = normalize(t1 - (t1 . n') n')`` (the tangent carried onto the new tangent plane; never
  degenerate, since ``|t1 . n'| < 1``);
- ``p' = p + position[s, i]``; ``mu' = max(0, mu + friction[s, i])``;
- then one rigid motion about the centre of mass c, the same for all contacts of the sample:
  ``R = exp(rotation[s])`` (Rodrigues), ``p'' = R (p' - c) + c + translation[s]``,
  ``n'' = R n'``, ``t1'' = R t1'``; c itself stays.

Model, torsional friction, centre of mass and torque scale are kept, except that a hard finger
whose friction is clipped to 0 becomes a frictionless contact (the same cone, its single edge n
instead of m copies of it).

Note on the pose terms: rotating every contact about the centre of mass is a symmetry of the
wrench hull (an orthogonal map of wrench space), and translating every contact relative to the
centre of mass is an invertible shear of it, so neither changes force closure: the pose terms
change epsilon (translation only) but never P(force closure). docs/robust.md discusses this.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
import functools
import math
from typing import Callable, Iterator, Literal, Optional, Sequence, TYPE_CHECKING

from grasp_planner.core._checks import check_number
from grasp_planner.core._perturb import (hard_finger_sample_wrenches, perturbed_arrays,
                                         PerturbedArrays, sample_grasp)
from grasp_planner.core._robust_sample import (candidate_directions, hull_quality, prescreen,
                                               wrench_quality)
from grasp_planner.core._typing import BoolArray, FloatArray
from grasp_planner.core.contact import Grasp
from grasp_planner.core.contact_models import ContactModel
from grasp_planner.core.errors import InvalidInputError, SearchCancelled, SolverError
from grasp_planner.core.ordering import grasp_keys, ranked_order
from grasp_planner.core.quality import evaluate_grasp, GraspQuality
from grasp_planner.core.wrench import check_cone_edges, primitive_wrenches
import numpy as np

if TYPE_CHECKING:
    from grasp_planner.core.search import RankedGrasp

#: Two-sided 95% standard normal quantile, Phi^-1(0.975).
WILSON_Z_95 = 1.959963984540054

#: The quantile level of epsilon reported as ``epsilon_quantile`` (robust epsilon).
EPSILON_QUANTILE_LEVEL = 0.1

RobustMetric = Literal['p_force_closure', 'robust_epsilon']
ROBUST_METRICS: tuple[str, ...] = ('p_force_closure', 'robust_epsilon')


@dataclass(frozen=True)
class Uncertainty:
    """
    Gaussian noise model of a grasp's contacts and of the object pose (docs/robust.md).

    Parameters
    ----------
    position_std : [m] each contact position + N(0, s^2 I), independently per contact
    normal_std : [rad] each normal + N(0, s^2) along each of its tangent axes, renormalized
    friction_std : each contact's mu + N(0, s^2), clipped at 0
    pose_translation_std : [m] one translation ~ N(0, s^2 I) per sample, all contacts
    pose_rotation_std : [rad] one rotation vector ~ N(0, s^2 I) per sample about the centre
        of mass, all contacts

    Raises
    ------
    InvalidInputError
        naming the field, for a value that is not a finite number >= 0.

    """

    position_std: float = 0.0
    normal_std: float = 0.0
    friction_std: float = 0.0
    pose_translation_std: float = 0.0
    pose_rotation_std: float = 0.0

    def __post_init__(self) -> None:
        for item in fields(self):
            number = check_number(getattr(self, item.name), item.name, reject_bool=True)
            object.__setattr__(self, item.name, number)

    @property
    def is_zero(self) -> bool:
        """True when every standard deviation is 0 (each sample is the nominal grasp)."""
        return all(getattr(self, item.name) == 0.0 for item in fields(self))


@dataclass(frozen=True, eq=False)
class RobustQuality:
    """
    Quality of a grasp under an :class:`Uncertainty`, estimated from samples.

    Attributes
    ----------
    p_force_closure : fraction of the samples in force closure, in [0, 1]
    p_interval : (low, high), the 95% Wilson score interval of p_force_closure
    epsilon_mean : mean epsilon over all samples (0 for samples not in closure); None when
        computed with ``with_epsilon=False``
    epsilon_quantile : the 10% quantile of the per-sample epsilon, samples not in closure
        counting as 0 (numpy's default linear interpolation); the ``robust_epsilon`` metric;
        None with ``with_epsilon=False``
    samples : number of samples S
    epsilons : (S,) float, per-sample epsilon, in draw order (read-only); None with
        ``with_epsilon=False``
    force_closure : (S,) bool, per-sample force closure, in draw order (read-only)
    solver_failures : samples on which qhull or HiGHS failed, counted as not in closure

    """

    p_force_closure: float
    p_interval: tuple[float, float]
    epsilon_mean: Optional[float]
    epsilon_quantile: Optional[float]
    samples: int
    epsilons: Optional[FloatArray] = field(repr=False)
    force_closure: BoolArray = field(repr=False)
    solver_failures: int = 0


@dataclass(frozen=True, eq=False)
class RobustRankedGrasp:
    """
    A nominal :class:`RankedGrasp` re-ranked under uncertainty.

    It has every attribute of a RankedGrasp (``contact_indices``, ``grasp``, ``quality``,
    ``score``), so code written for ranked grasps reads it unchanged; ``score`` is the robust
    score (P(force closure) or the robust epsilon, per the metric), ``nominal_score`` the
    score the nominal ranking gave, and ``robust`` the full :class:`RobustQuality`.
    """

    contact_indices: tuple[int, ...]
    grasp: Grasp
    quality: GraspQuality
    score: float
    robust: RobustQuality
    nominal_score: float


def wilson_interval(successes: int, trials: int,
                    z: float = WILSON_Z_95) -> tuple[float, float]:
    """
    Wilson score interval of a binomial proportion (Wilson 1927; no continuity correction).

    Parameters
    ----------
    successes : int
        Number of successes x, 0 <= x <= trials.
    trials : int
        Number of trials n >= 1.
    z : float
        Standard normal quantile; the default gives the two-sided 95% interval.

    Returns
    -------
    tuple[float, float]
        (low, high) with 0 <= low <= x / n <= high <= 1.

    Raises
    ------
    InvalidInputError
        for counts out of range.

    """
    if trials < 1 or not 0 <= successes <= trials:
        raise InvalidInputError(
            f'successes must be in [0, trials] with trials >= 1, got {successes}/{trials}')
    n = float(trials)
    p = successes / n
    z2 = z * z
    denominator = 1.0 + z2 / n
    center = (p + z2 / (2.0 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n))
    low = 0.0 if successes == 0 else max(0.0, center - half)
    high = 1.0 if successes == trials else min(1.0, center + half)
    return (low, high)


def _check_samples(samples: int) -> int:
    if isinstance(samples, bool) or int(samples) != samples or samples < 1:
        raise InvalidInputError(f'samples must be an integer >= 1, got {samples!r}')
    return int(samples)


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise InvalidInputError(f'seed must be an integer >= 0, got {seed!r}')
    return int(seed)


def perturbed_grasps(grasp: Grasp, uncertainty: Uncertainty, samples: int = 100,
                     seed: int = 0) -> list[Grasp]:
    """
    Draw ``samples`` perturbed copies of a grasp (draw order in the module docstring).

    Parameters
    ----------
    grasp : Grasp
        The nominal grasp (3D or planar), in the object frame.
    uncertainty : Uncertainty
        The noise model.
    samples : int
        S >= 1.
    seed : int
        Seed >= 0 of ``numpy.random.default_rng``.

    Returns
    -------
    list[Grasp]
        S perturbed grasps, in draw order.

    Raises
    ------
    InvalidInputError
        for a bad ``samples`` or ``seed``.

    """
    return list(_iter_perturbed_grasps(grasp, uncertainty, samples, seed))


def _iter_perturbed_grasps(grasp: Grasp, uncertainty: Uncertainty, samples: int,
                           seed: int) -> Iterator[Grasp]:
    """Yield the grasps of :func:`perturbed_grasps` one by one (all noise drawn first)."""
    count = _check_samples(samples)
    draws = perturbed_arrays(grasp, uncertainty, count, _check_seed(seed))
    for s in range(count):
        yield sample_grasp(grasp, draws, s)


def robust_quality(grasp: Grasp, uncertainty: Uncertainty, samples: int = 100, seed: int = 0,
                   cone_edges: int = 8, *,
                   should_stop: Optional[Callable[[], bool]] = None,
                   with_epsilon: bool = True) -> RobustQuality:
    """
    Estimate P(force closure) and robust epsilon of a grasp by sampling (Dex-Net).

    Each perturbed grasp of :func:`perturbed_grasps` is decided as
    ``evaluate_grasp(perturbed, cone_edges)`` decides it, with the same epsilon; the same seed
    gives the same answer. Most samples skip evaluate_grasp's closure LP by exact shortcuts
    (docs/robust.md, "Evaluation"): a separating direction proves non-closure, and a hull
    radius far above the LP tolerance proves closure; samples near the boundary get the full
    evaluate_grasp. A sample on which the solvers fail (:class:`SolverError`, not expected in
    practice) counts as not in closure and is counted in ``solver_failures``.

    With ``with_epsilon=False`` only force closure is decided, without any hull: the samples
    are drawn as arrays (the same draws), decided in one batch by the certificates of
    :mod:`grasp_planner.core.closure_fast`, and the few near the boundary by evaluate_grasp;
    ``p_force_closure`` and ``p_interval`` are those of the default, and ``epsilon_mean``,
    ``epsilon_quantile`` and ``epsilons`` are None.

    Parameters
    ----------
    grasp, uncertainty, samples, seed
        The nominal grasp and its draws, as for :func:`perturbed_grasps`.
    cone_edges : int
        m >= 3, edges per linearized friction cone.
    should_stop : callable or None
        Called before each sample; when it returns True the evaluation raises
        SearchCancelled (a deadline). It never changes the answer of an evaluation that
        runs to the end.
    with_epsilon : bool
        False: P(force closure) and its interval only (docs/robust.md, "Evaluation").

    Returns
    -------
    RobustQuality
        The estimates, with the per-sample results.

    Raises
    ------
    InvalidInputError
        for a bad ``grasp``, ``uncertainty``, ``samples``, ``seed`` or ``cone_edges``.
    SearchCancelled
        when ``should_stop`` asked the evaluation to stop.

    """
    if not isinstance(grasp, Grasp):
        raise InvalidInputError(f'grasp must be a Grasp, got {type(grasp).__name__}')
    if not isinstance(uncertainty, Uncertainty):
        raise InvalidInputError(
            f'uncertainty must be an Uncertainty, got {type(uncertainty).__name__}')
    edges = check_cone_edges(cone_edges)
    _check_stop(should_stop)
    count = _check_samples(samples)
    if not with_epsilon:
        # Imported here: it loads numba, which importing the core must not.
        from grasp_planner.core._robust_fast import closure_samples

        arrays = perturbed_arrays(grasp, uncertainty, count, _check_seed(seed))
        closure, failures, _ = closure_samples(grasp, arrays, edges)
        return summarize(closure, np.zeros(closure.shape[0]), failures, with_epsilon=False)
    arrays = perturbed_arrays(grasp, uncertainty, count, _check_seed(seed))
    directions = candidate_directions(grasp, edges)
    # A grasp of hard fingers (3D or planar) has every sample's wrenches computed at once,
    # bit for bit those of the sample's grasp, which is then built only for evaluate_grasp
    # near the boundary; other grasps, and samples the batch leaves out, are built one by one.
    batched = all(c.model is ContactModel.HARD_FINGER for c in grasp.contacts)
    rows = (hard_finger_sample_wrenches(grasp, arrays, edges) if batched
            else [None] * count)
    # The separation and rank checks run on all batched samples at once; the loop then takes
    # each sample's hull and, near the boundary, evaluate_grasp, in order.
    screens = prescreen(rows, directions)
    closure = np.zeros(count, dtype=bool)
    epsilons = np.zeros(count)
    failures = 0
    for index in range(count):
        _check_stop(should_stop)
        screen = screens[index]
        if screen is not None and screen.out:
            continue
        sample_wrenches = rows[index]
        if sample_wrenches is not None:
            exact = functools.partial(_evaluate_sample, grasp, arrays, index, edges)
        else:
            sample = sample_grasp(grasp, arrays, index)
            exact = functools.partial(evaluate_grasp, sample, edges)
            sample_wrenches = primitive_wrenches(sample, edges)[0]
        try:
            if screen is None or screen.unit is None:
                closure[index], epsilons[index] = wrench_quality(sample_wrenches, directions,
                                                                 exact)
            else:
                closure[index], epsilons[index] = hull_quality(screen.unit, screen.scale, exact)
        except SolverError:
            failures += 1
    return summarize(closure, epsilons, failures)


def _evaluate_sample(grasp: Grasp, arrays: PerturbedArrays, index: int,
                     cone_edges: int) -> GraspQuality:
    return evaluate_grasp(sample_grasp(grasp, arrays, index), cone_edges)


def _check_stop(should_stop: Optional[Callable[[], bool]]) -> None:
    if should_stop is not None and should_stop():
        raise SearchCancelled('the robust evaluation was cancelled (should_stop returned True)')


def summarize(force_closure: BoolArray, epsilons: FloatArray,
              solver_failures: int = 0, *, with_epsilon: bool = True) -> RobustQuality:
    """
    Build a :class:`RobustQuality` from per-sample results.

    Parameters
    ----------
    force_closure : (S,) bool
        Per-sample force closure, S >= 1.
    epsilons : (S,) float
        Per-sample epsilon >= 0; entries where not in closure are taken as 0.
    solver_failures : int
        Samples counted as not in closure because the solvers failed.
    with_epsilon : bool
        False: the epsilon fields are None (``epsilons`` is ignored).

    """
    closure = np.array(force_closure, dtype=bool)
    values = np.where(closure, np.asarray(epsilons, dtype=np.float64), 0.0)
    closure.setflags(write=False)
    values.setflags(write=False)
    count = int(closure.shape[0])
    hits = int(np.count_nonzero(closure))
    if not with_epsilon:
        return RobustQuality(hits / count, wilson_interval(hits, count), None, None, count,
                             None, closure, int(solver_failures))
    return RobustQuality(
        p_force_closure=hits / count,
        p_interval=wilson_interval(hits, count),
        epsilon_mean=float(np.mean(values)),
        epsilon_quantile=float(np.quantile(values, EPSILON_QUANTILE_LEVEL)),
        samples=count,
        epsilons=values,
        force_closure=closure,
        solver_failures=int(solver_failures))


def grasp_seed(seed: int, contact_indices: Sequence[int]) -> int:
    """
    Derive a grasp's sampling seed from a base seed and its candidate indices.

    ``numpy.random.SeedSequence([seed, len(indices), *indices])``, first 63-bit word: a grasp
    keeps its samples whatever else is in the pool.
    """
    entropy = [_check_seed(seed), len(contact_indices)] + [int(i) for i in contact_indices]
    state = np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint64)
    return int(state[0] >> np.uint64(1))


def robust_rerank(ranked: Sequence['RankedGrasp'], uncertainty: Uncertainty,
                  samples: int = 100, seed: int = 0,
                  metric: RobustMetric = 'p_force_closure',
                  cone_edges: int = 8, *,
                  should_stop: Optional[Callable[[], bool]] = None) -> list[RobustRankedGrasp]:
    """
    Re-rank a pool of nominal grasps by a robust metric, best first.

    Parameters
    ----------
    ranked : sequence of RankedGrasp
        Nominal grasps, e.g. from ``rank_grasps`` (their order is only a tie-break of last
        resort, between grasps of the same contacts).
    uncertainty : Uncertainty
        The noise model.
    samples : int
        S >= 1 per grasp.
    seed : int
        Base seed; grasp g is sampled with ``grasp_seed(seed, g.contact_indices)``.
    metric : str
        ``'p_force_closure'``: P(force closure), ties broken by nominal epsilon;
        ``'robust_epsilon'``: the 10% quantile of epsilon (``epsilon_quantile``), ties broken
        by P(force closure), then nominal epsilon. Each criterion ties within the tolerance of
        :mod:`grasp_planner.core.ordering`; full ties are ordered by the contacts' positions.
    cone_edges : int
        m >= 3.
    should_stop : callable or None
        Passed to :func:`robust_quality` (checked before every sample of every grasp).

    Returns
    -------
    list[RobustRankedGrasp]
        As many as ``ranked``, best first, with ``score`` the robust score.

    Raises
    ------
    InvalidInputError
        for an unknown metric or bad sampling arguments.
    SearchCancelled
        when ``should_stop`` asked the evaluation to stop.

    """
    if metric not in ROBUST_METRICS:
        raise InvalidInputError(
            f'metric must be one of {", ".join(ROBUST_METRICS)}, got {metric!r}')
    result = []
    for item in ranked:
        robust = robust_quality(item.grasp, uncertainty, samples,
                                grasp_seed(seed, item.contact_indices), cone_edges,
                                should_stop=should_stop)
        score = robust.p_force_closure if metric == 'p_force_closure' \
            else robust.epsilon_quantile
        result.append(RobustRankedGrasp(tuple(item.contact_indices), item.grasp, item.quality,
                                        float(score), robust, float(item.score)))
    if metric == 'p_force_closure':
        scores = [(g.robust.p_force_closure, g.quality.epsilon) for g in result]
    else:
        scores = [(g.robust.epsilon_quantile, g.robust.p_force_closure, g.quality.epsilon)
                  for g in result]
    # Ties under the tie rule of core.ordering, broken by the contacts' positions; the pool's
    # order decides only between grasps with the same contacts.
    keys = [(key, index) for index, key in enumerate(grasp_keys([g.grasp for g in result]))]
    return [result[i] for i in ranked_order(scores, keys)]

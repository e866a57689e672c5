"""
The pruned grasp search behind :func:`grasp_planner.core.search.rank_grasps`.

Conventions are stated once in :mod:`grasp_planner.core`; docs/search.md explains the algorithm
and why each rule is safe. The bounds it prunes on, and why they hold, are in
:mod:`grasp_planner.core.search_bounds`; here are the combinations (streamed in chunks or
sampled), the pool of undecided combinations, and the search that refines bounds, certifies
non-closure and evaluates exactly only what could still reach the top.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import itertools
import math
from typing import Any, Callable, Generic, Iterable, Iterator, Optional, TypeVar, Union

from grasp_planner.core._typing import FloatArray, IntArray
from grasp_planner.core.metrics import get_metric, NO_BOUND, QualityMetric
from grasp_planner.core.metrics.epsilon import EpsilonMetric
from grasp_planner.core.ordering import ranked_order, tie_threshold
from grasp_planner.core.quality import DEFAULT_TOLERANCES
from grasp_planner.core.search_bounds import (
    CHUNK_ROWS,
    combination_scales,
    DirectionMasks,
    initial_bounds,
    refine_bounds,
    total_counts,
    WrenchBlocks,
)
import numpy as np

#: Combinations refined together (vectorized Newton iterations).
REFINE_BATCH = 1024
#: Refined combinations refined further together while no cut exists (the seeding of the cut).
SEED_BATCH = 16
#: Unrefined combinations refined together while no cut exists (without a cut to stop at).
SEED_FIRST_BATCH = 256
#: The pool of undecided combinations is shrunk once it grows beyond this many rows.
POOL_LIMIT = 1 << 17
#: Starting directions of the first refinement, and of the second (more local minima).
FIRST_STARTS = 1
SECOND_STARTS = 3
#: Relative slack on bounds before they prune: far above the roundoff of the support values
#: (1e-16 R) and of qhull's facet distances (1e-15 R), far below any score difference that
#: matters.
BOUND_SLACK = 1e-9
#: A support value at most this times R certifies non-closure: the exact evaluation accepts
#: closure only for a hull radius above ``QualityTolerances.hull`` R (1e-12 R), and a support
#: value caps the radius; the factor 10 covers qhull's roundoff (about 1e-15 R).
CERTIFICATE_LEVEL = 0.1 * DEFAULT_TOLERANCES.hull

#: Stages of a combination in the pool.
INITIAL, REFINED, REFINED_MORE, EVALUATED = 0, 1, 2, 3

Payload = TypeVar('Payload')


def combination_chunks(count: int, fingers: int, rows: int = CHUNK_ROWS) -> Iterator[IntArray]:
    """
    Yield every ``fingers``-combination of ``range(count)`` in lexicographic order, in chunks.

    Memory stays ``O(rows k)`` whatever ``C(count, fingers)`` is: the last two indices come
    from a precomputed list of pairs, the others from ``itertools.combinations``.

    Parameters
    ----------
    count : int
        N, number of candidates.
    fingers : int
        k >= 1.
    rows : int
        Approximate rows per chunk (a chunk may be up to ``count^2 / 2`` rows longer).

    Yields
    ------
    (r, k) int
        Strictly increasing rows.

    """
    if fingers > count or fingers < 1:
        return
    if fingers == 1:
        indices = np.arange(count, dtype=np.intp)[:, np.newaxis]
        for start in range(0, count, rows):
            yield indices[start:start + rows]
        return
    first, second = np.triu_indices(count, k=1)
    pairs = np.column_stack([first, second]).astype(np.intp)
    # offsets[p]: first pair whose smaller index is >= p.
    offsets = np.searchsorted(first, np.arange(count + 1))
    pending: list[IntArray] = []
    pending_rows = 0
    for prefix in itertools.combinations(range(count), fingers - 2):
        begin = offsets[prefix[-1] + 1] if prefix else 0
        tail = pairs[begin:]
        if tail.shape[0] == 0:
            continue
        head = np.broadcast_to(np.array(prefix, dtype=np.intp), (tail.shape[0], len(prefix)))
        pending.append(np.hstack([head, tail]))
        pending_rows += tail.shape[0]
        if pending_rows >= rows:
            yield np.vstack(pending)
            pending = []
            pending_rows = 0
    if pending:
        yield np.vstack(pending)


def sample_combinations(count: int, fingers: int, samples: int, seed: int) -> IntArray:
    """
    Draw ``samples`` distinct combinations uniformly at random, reproducibly.

    All combinations are returned (in lexicographic order) when there are at most
    ``samples``. Otherwise the result depends only on ``(count, fingers, samples, seed)``.

    Parameters
    ----------
    count, fingers : int
        As for :func:`combination_chunks`.
    samples : int
        Number of combinations wanted, >= 1.
    seed : int
        Seed of a ``numpy.random.Generator``.

    Returns
    -------
    (s, k) int
        Distinct strictly increasing rows, ``s = min(samples, C(count, fingers))``.

    """
    total = math.comb(count, fingers) if 1 <= fingers <= count else 0
    if total == 0:
        return np.empty((0, max(fingers, 0)), dtype=np.intp)
    if samples >= total:
        return np.vstack(list(combination_chunks(count, fingers)))
    rng = np.random.default_rng(seed)
    if total <= 4 * samples:
        everything = np.vstack(list(combination_chunks(count, fingers)))
        picked = np.sort(rng.choice(total, size=samples, replace=False))
        return np.asarray(everything[picked], dtype=np.intp)
    chosen: dict[tuple[int, ...], None] = {}
    while len(chosen) < samples:
        need = samples - len(chosen)
        draws = np.sort(rng.integers(0, count, size=(2 * need + 16, fingers)), axis=1)
        distinct = np.all(np.diff(draws, axis=1) > 0, axis=1)
        for row in draws[distinct]:
            chosen.setdefault(tuple(int(i) for i in row), None)
            if len(chosen) == samples:
                break
    return np.array(list(chosen), dtype=np.intp).reshape(samples, fingers)


@dataclass(frozen=True)
class SearchStats:
    """
    Counts of what a pruned search did.

    Attributes
    ----------
    combinations : int
        Combinations considered (all, or the sample).
    rejected_count : int
        Rejected for having fewer than n + 1 primitive wrenches.
    rejected_initial : int
        Rejected or pruned by the fixed- and specific-direction bounds as they streamed in.
    refined : int
        Combinations whose bound was refined at least once.
    evaluated : int
        Exact evaluations (:func:`evaluate_grasp`).
    closure : int
        Exact evaluations that found force closure.

    """

    combinations: int = 0
    rejected_count: int = 0
    rejected_initial: int = 0
    refined: int = 0
    evaluated: int = 0
    closure: int = 0


@dataclass(frozen=True)
class SearchOutcome(Generic[Payload]):
    """
    Result of :func:`pruned_search`.

    Attributes
    ----------
    ranked : list of (score, contact_indices, payload)
        Best first under the tie rule of :mod:`grasp_planner.core.ordering`: decreasing
        score, scores within the tie tolerance ordered by the search's tie key.
    stats : SearchStats
        What the search did.

    """

    ranked: list[tuple[float, tuple[int, ...], Payload]]
    stats: SearchStats


@dataclass
class _Pool:
    """Undecided combinations: indices, keys (inflated metric bounds), eps bounds, R, stages."""

    combos: IntArray
    keys: FloatArray
    bounds: FloatArray
    scales: FloatArray
    stages: IntArray

    @property
    def size(self) -> int:
        """Number of rows, live or not."""
        return int(self.keys.shape[0])

    def append(self, combos: IntArray, keys: FloatArray, bounds: FloatArray,
               scales: FloatArray) -> None:
        """Add fresh (stage INITIAL) rows."""
        self.combos = np.vstack([self.combos, combos])
        self.keys = np.concatenate([self.keys, keys])
        self.bounds = np.concatenate([self.bounds, bounds])
        self.scales = np.concatenate([self.scales, scales])
        self.stages = np.concatenate([self.stages, np.zeros(combos.shape[0], dtype=np.intp)])

    def live(self, threshold: float) -> IntArray:
        """Return the rows that may still enter the ranking, compacting when most are dead."""
        alive = ((self.keys >= threshold) & (self.bounds > CERTIFICATE_LEVEL * self.scales)
                 & (self.stages < EVALUATED))
        if 2 * int(np.count_nonzero(alive)) < self.size:
            self.combos = self.combos[alive]
            self.keys = self.keys[alive]
            self.bounds = self.bounds[alive]
            self.scales = self.scales[alive]
            self.stages = self.stages[alive]
            return np.arange(self.size)
        return np.flatnonzero(alive)


@dataclass
class _Ranking(Generic[Payload]):
    """
    The exact results so far and the cut they imply.

    The cut is the lowest score that ties with the max_grasps-th best score so far
    (:func:`grasp_planner.core.ordering.tie_threshold`): a combination tying with the last
    grasp of the final list may displace it on the tie-break key, so it must be evaluated.
    """

    max_grasps: int
    results: list[tuple[float, tuple[int, ...], Payload]] = field(default_factory=list)
    threshold: float = -math.inf

    def add(self, score: float, indices: tuple[int, ...], payload: Payload) -> None:
        """Record a closure result and raise the cut below the max_grasps-th best score."""
        self.results.append((score, indices, payload))
        if len(self.results) >= self.max_grasps:
            scores = sorted((item[0] for item in self.results), reverse=True)
            self.threshold = max(self.threshold, tie_threshold(scores[self.max_grasps - 1]))


def pruned_search(context: WrenchBlocks, chunks: Iterable[IntArray],
                  metric: Union[str, QualityMetric],
                  max_grasps: int,
                  evaluate: Callable[[tuple[int, ...]], tuple[bool, float, Payload]],
                  tie_key: Optional[Callable[[tuple[int, ...]], Any]] = None
                  ) -> SearchOutcome[Payload]:
    """
    Return the best ``max_grasps`` closure combinations, evaluating as few as possible exactly.

    Combinations stream in by chunks; each gets the cheap bounds of :func:`initial_bounds`
    and the metric's bound (:meth:`QualityMetric.pruning_keys
    <grasp_planner.core.metrics.QualityMetric.pruning_keys>`; a metric without one is never
    pruned on it). Those certified non-closure, or whose bound is below the current
    ``max_grasps``-th best exact score (the cut), are dropped; the
    others wait in a pool. The pool is worked on best bound first: the best row is refined
    (:func:`refine_bounds`, twice, with more starts the second time, in batches of rows at the
    same stage) until it is fully refined, and then evaluated exactly. The search ends when no
    pooled bound reaches the cut. The cut lies the tie tolerance below the ``max_grasps``-th
    best score, and a bound prunes only when it is below the cut by more than
    :data:`BOUND_SLACK`, so combinations tying with the last grasp are always evaluated. The
    pool is worked on early, as soon as it holds :data:`CHUNK_ROWS` rows, until a first cut
    exists, and again whenever it exceeds :data:`POOL_LIMIT` rows, which bounds its memory.

    Parameters
    ----------
    context : WrenchBlocks
        The candidates' blocks.
    chunks : iterable of (r, k) int
        The combinations to consider, each once.
    metric : str or QualityMetric
        The metric (or its name in :data:`grasp_planner.core.metrics.METRICS`).
    max_grasps : int
        K >= 1.
    evaluate : callable
        ``evaluate(contact_indices) -> (force_closure, score, payload)``, the exact evaluation;
        ``score`` is the metric's ranking value (larger is better).
    tie_key : callable or None
        ``tie_key(contact_indices)``, the order of tying scores (smaller first); then the
        indices. None: the indices alone.

    Returns
    -------
    SearchOutcome
        The ranked closure combinations and the counts.

    """
    metric = get_metric(metric)
    dim = context.wrench_dim
    masks = DirectionMasks(context)
    pool: Optional[_Pool] = None
    ranking: _Ranking[Payload] = _Ranking(max_grasps)
    counters = {'combinations': 0, 'rejected_count': 0, 'rejected_initial': 0,
                'refined': 0, 'evaluated': 0, 'closure': 0}
    for chunk in chunks:
        if chunk.shape[0] == 0:
            continue
        if pool is None:
            pool = _Pool(np.empty((0, chunk.shape[1]), dtype=np.intp), np.empty(0),
                         np.empty(0), np.empty(0), np.empty(0, dtype=np.intp))
        counters['combinations'] += chunk.shape[0]
        enough = total_counts(context, chunk) >= dim + 1
        counters['rejected_count'] += int(np.count_nonzero(~enough))
        chunk = chunk[enough]
        if chunk.shape[0] == 0:
            continue
        # The fixed directions first, on bit masks: what they prune needs no other bound.
        passed = masks.passing(chunk, *_mask_level(masks, metric, ranking.threshold))
        counters['rejected_initial'] += int(np.count_nonzero(~passed))
        chunk = chunk[passed]
        if chunk.shape[0] == 0:
            continue
        bounds, _ = initial_bounds(context, chunk)
        scales = combination_scales(context, chunk)
        # A metric whose keys depend on the epsilon bounds alone needs no wrenches here.
        stacked = (np.empty((chunk.shape[0], 0, dim)) if metric.refines_with_epsilon
                   else context.gather(chunk))
        keys = _keys(metric, bounds, stacked, scales)
        alive = (bounds > CERTIFICATE_LEVEL * scales) & (keys >= ranking.threshold)
        counters['rejected_initial'] += int(np.count_nonzero(~alive))
        pool.append(chunk[alive], keys[alive], bounds[alive], scales[alive])
        if ranking.threshold == -math.inf and pool.size >= CHUNK_ROWS:
            _process(context, pool, metric, evaluate, ranking, counters, POOL_LIMIT, True)
        elif pool.size > POOL_LIMIT:
            _process(context, pool, metric, evaluate, ranking, counters, POOL_LIMIT // 2,
                     False)
    if pool is not None:
        _process(context, pool, metric, evaluate, ranking, counters, 0, False)
    results = ranking.results
    keys = [(item[1],) if tie_key is None else (tie_key(item[1]), item[1]) for item in results]
    order = ranked_order([(item[0],) for item in results], keys)
    ranked = [results[i] for i in order[:max_grasps]]
    return SearchOutcome(ranked, SearchStats(**counters))


def _mask_level(masks: DirectionMasks, metric: QualityMetric,
                threshold: float) -> tuple[float, bool]:
    """
    Return the level under which a fixed-direction support value drops a combination.

    A combination whose fixed-direction bound B satisfies ``B <= CERTIFICATE_LEVEL R_S`` is
    certified non-closure, and for epsilon one with ``B + BOUND_SLACK R_S < threshold`` is
    under the cut: with R_S between the single candidates' smallest and largest R, the level
    ``CERTIFICATE_LEVEL R_min`` (inclusive) and ``threshold - BOUND_SLACK R_max`` (strict)
    imply them, whatever the combination (a relative 1e-12 covers the roundoff of R).
    """
    certificate = CERTIFICATE_LEVEL * masks.smallest_scale * (1.0 - 1e-12)
    # Only the epsilon metric itself: its keys are the bounds plus the slack (a subclass
    # could override them).
    if type(metric) is EpsilonMetric and threshold > -math.inf:
        cut = threshold - BOUND_SLACK * masks.largest_scale * (1.0 + 1e-12)
        if cut > certificate:
            return cut, False
    return certificate, True


def _keys(metric: QualityMetric, bounds: FloatArray, stacked: FloatArray,
          scales: FloatArray) -> FloatArray:
    """Return the pruning keys: bounds on the metric inflated by the slack (inf: no bound)."""
    keys = metric.pruning_keys(bounds, stacked, scales, BOUND_SLACK)
    if keys is NO_BOUND:
        return np.full(bounds.shape[0], math.inf)
    return np.asarray(keys, dtype=np.float64)


def _process(context: WrenchBlocks, pool: _Pool, metric: QualityMetric,
             evaluate: Callable[[tuple[int, ...]], tuple[bool, float, Payload]],
             ranking: _Ranking[Payload], counters: dict[str, int], target: int,
             until_cut: bool) -> None:
    """
    Work on the pool best first.

    Stops when at most ``target`` live rows remain, or (``until_cut``) once a cut exists.
    """
    while True:
        live = pool.live(ranking.threshold)
        if live.shape[0] == 0 or live.shape[0] <= target and not until_cut:
            return
        if until_cut and ranking.threshold > -math.inf:
            return
        seeding = ranking.threshold == -math.inf
        if seeding:
            # No cut yet: the best refined rows go on to their exact evaluation before the
            # unrefined ones are refined, so that a cut exists early and prunes the
            # refinement of the others (any exact results give a valid cut).
            refined = live[pool.stages[live] >= REFINED]
            if refined.shape[0]:
                live = refined
        top = int(live[np.argmax(pool.keys[live])])
        stage = int(pool.stages[top])
        if stage < REFINED_MORE:
            batch = REFINE_BATCH if not seeding else SEED_BATCH if stage == REFINED else (
                SEED_FIRST_BATCH)
            same = live[pool.stages[live] == stage]
            if same.shape[0] > batch:
                best = np.argpartition(-pool.keys[same], batch - 1)[:batch]
                same = same[best]
            _refine(context, pool, same, metric, ranking.threshold, stage)
            if stage == INITIAL:
                counters['refined'] += same.shape[0]
            continue
        indices = tuple(int(i) for i in pool.combos[top])
        closure, score, payload = evaluate(indices)
        pool.stages[top] = EVALUATED
        counters['evaluated'] += 1
        if closure:
            counters['closure'] += 1
            ranking.add(score, indices, payload)


def _refine(context: WrenchBlocks, pool: _Pool, picked: IntArray, metric: QualityMetric,
            threshold: float, stage: int) -> None:
    """Refine the bounds of pooled rows ``picked`` from ``stage`` to the next stage."""
    combos = pool.combos[picked]
    count = FIRST_STARTS if stage == INITIAL else SECOND_STARTS
    _, starts = initial_bounds(context, combos, count)
    if stage != INITIAL:
        starts = starts[:, FIRST_STARTS:]
    stacked = context.gather(combos)
    scales = pool.scales[picked]
    # For epsilon a combination whose key falls below the cut needs no more work; for the
    # other metrics the refinement only looks for a non-closure certificate.
    floor = CERTIFICATE_LEVEL * scales
    if metric.refines_with_epsilon:
        floor = np.maximum(floor, threshold - BOUND_SLACK * scales)
    bounds = pool.bounds[picked]
    if starts.shape[1]:
        bounds = np.minimum(bounds, refine_bounds(stacked, starts, scales, floor))
    pool.bounds[picked] = bounds
    if metric.refines_with_epsilon:
        pool.keys[picked] = np.minimum(pool.keys[picked], _keys(metric, bounds, stacked, scales))
    pool.stages[picked] = stage + 1

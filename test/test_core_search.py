"""
Pruned grasp search: rank_grasps must answer exactly what the exhaustive oracle answers.

Correctness only (no wall-clock assertions): every comparison runs the oracle
(rank_grasps_exhaustive) on small candidate sets, so that the file stays fast.
"""

import itertools
import math

from grasp_factories import random_grasp, ring_candidates, tripod
from grasp_planner.core import _fast_hull
from grasp_planner.core import (
    Contact,
    ContactModel,
    evaluate_grasp,
    Grasp,
    InvalidInputError,
    rank_grasps,
    rank_grasps_exhaustive,
    SearchCancelled,
)
from grasp_planner.core import search_bounds, search_fast
from grasp_planner.core.search import (
    DUPLICATE_NORMAL_TOLERANCE,
    rank_grasps_sampled,
    search_with_stats,
    unique_candidate_indices,
)
import numpy as np
import pytest

HARD = ContactModel.HARD_FINGER
SOFT = ContactModel.SOFT_FINGER
FRICTIONLESS = ContactModel.FRICTIONLESS


def random_candidates(count, seed, dim=3, model=HARD, friction=0.5, tilt=0.5):
    """Return (candidates, center_of_mass) on the unit sphere or circle, normals near inward."""
    rng = np.random.default_rng(seed)
    grasp = random_grasp(rng, count, dim, model, friction,
                         torsional_friction=0.2 if model == SOFT else 0.0, tilt=tilt)
    return list(grasp.contacts), grasp.center_of_mass


def mixed_candidates(count, seed):
    """Return 3D candidates cycling through the three contact models (blocks of 1, m, 2m)."""
    rng = np.random.default_rng(seed)
    models = [HARD, SOFT, FRICTIONLESS]
    candidates = []
    for index in range(count):
        outward = rng.normal(size=3)
        outward /= np.linalg.norm(outward)
        normal = -outward + 0.3 * rng.normal(size=3)
        candidates.append(Contact(outward, normal, rng.uniform(0.3, 0.8), models[index % 3],
                                  0.1))
    return candidates, np.zeros(3)


def assert_same_ranking(fast, slow, metric='epsilon'):
    """Assert the same grasps in the same order, scores equal (to 1e-9, in fact identical)."""
    assert [r.contact_indices for r in fast] == [r.contact_indices for r in slow]
    for mine, reference in zip(fast, slow):
        assert abs(mine.score - getattr(reference.quality, metric)) <= 1e-9
        assert mine.score == getattr(mine.quality, metric)
        assert mine.quality.force_closure
        assert mine.grasp.torque_scale == reference.grasp.torque_scale


def raw_position_key(ranked):
    """Return a grasp's contacts (position, then normal) sorted: the tie-break key, raw."""
    return tuple(sorted(tuple(c.position) + tuple(c.normal) for c in ranked.grasp.contacts))


def by_metric(closure_grasps, metric, count):
    """
    Return the oracle's ranking by a metric, from its list of every closure grasp.

    Derived here from the tie rule of docs/search.md: greedy groups of scores within
    1e-12 + 1e-9 |s| of their best, each ordered by the sorted contact positions (random
    candidates have no coordinates within 1e-9 m of each other, so raw floats order as the
    clustered ranks do).
    """
    remaining = sorted(closure_grasps, key=lambda r: -getattr(r.quality, metric))
    ordered = []
    while remaining:
        best = getattr(remaining[0].quality, metric)
        floor = best - (1e-12 + 1e-9 * abs(best))
        group = [r for r in remaining if getattr(r.quality, metric) >= floor]
        remaining = remaining[len(group):]
        ordered.extend(sorted(group, key=raw_position_key))
    return ordered[:count]


# (dim, model, fingers, count, seed): each row runs the oracle once, on C(count, fingers)
# combinations, and compares both metrics and several max_grasps against it.
CASES = [
    (3, HARD, 3, 12, 0),
    (3, HARD, 3, 12, 1),
    (3, HARD, 3, 11, 2),
    (3, HARD, 4, 8, 3),
    (3, HARD, 5, 7, 4),
    (3, HARD, 2, 12, 5),
    (3, SOFT, 2, 12, 6),
    (3, SOFT, 3, 9, 7),
    (3, SOFT, 4, 7, 8),
    (3, FRICTIONLESS, 5, 9, 9),
    (2, HARD, 2, 14, 10),
    (2, HARD, 3, 11, 11),
    (2, HARD, 4, 9, 12),
    (2, FRICTIONLESS, 4, 10, 13),
    (2, FRICTIONLESS, 5, 9, 14),
]


@pytest.mark.parametrize('dim, model, fingers, count, seed', CASES)
def test_pruned_search_equals_the_exhaustive_oracle(dim, model, fingers, count, seed):
    candidates, center = random_candidates(count, seed, dim, model)
    scale = 2.0
    everything = rank_grasps_exhaustive(candidates, fingers, center, scale, 4, 'epsilon',
                                        max_grasps=10 ** 6)
    for metric, cuts in (('epsilon', (1, 4, 10, 10 ** 6)), ('volume', (3, 10 ** 6))):
        for max_grasps in cuts:
            fast = rank_grasps(candidates, fingers, center, scale, 4, metric, max_grasps)
            assert_same_ranking(fast, by_metric(everything, metric, max_grasps), metric)


def test_the_oracle_ranks_by_volume_as_the_test_derives_it():
    candidates, center = random_candidates(10, 20)
    everything = rank_grasps_exhaustive(candidates, 3, center, 2.0, 4, max_grasps=10 ** 6)
    volume = rank_grasps_exhaustive(candidates, 3, center, 2.0, 4, 'volume', max_grasps=5)
    assert_same_ranking(volume, by_metric(everything, 'volume', 5), 'volume')
    assert len(everything) > 5


@pytest.mark.parametrize('cone_edges', [3, 8])
def test_mixed_contact_models_and_cone_edges(cone_edges):
    candidates, center = mixed_candidates(10, 21)
    everything = rank_grasps_exhaustive(candidates, 3, center, 1.5, cone_edges,
                                        max_grasps=10 ** 6)
    assert len(everything) > 4, 'the fixture must contain closure grasps'
    for metric in ('epsilon', 'volume'):
        fast = rank_grasps(candidates, 3, center, 1.5, cone_edges, metric, 4)
        assert_same_ranking(fast, by_metric(everything, metric, 4), metric)


def test_many_grasps_near_the_closure_boundary():
    # Low friction on a ring: many triples are in closure by a hair, many just not.
    candidates = ring_candidates(12, friction=0.15, jitter=0.2, seed=3)
    slow = rank_grasps_exhaustive(candidates, 3, cone_edges=4, max_grasps=10 ** 6)
    fast = rank_grasps(candidates, 3, cone_edges=4, max_grasps=10 ** 6)
    assert 0 < len(slow) < math.comb(12, 3)
    assert_same_ranking(fast, slow)


def test_returned_grasps_carry_the_candidates_and_exact_qualities():
    candidates, center = random_candidates(12, 22)
    for item in rank_grasps(candidates, 3, center, 3.0, 4, max_grasps=5):
        positions = [tuple(c.position) for c in item.grasp.contacts]
        assert positions == sorted(positions) and len(set(item.contact_indices)) == 3
        for index, contact in zip(item.contact_indices, item.grasp.contacts):
            assert contact is candidates[index]
        expected = evaluate_grasp(Grasp(item.grasp.contacts, center, 3.0), 4)
        assert item.score == expected.epsilon
        assert item.quality.volume == expected.volume


def test_the_search_prunes():
    # Behaviour, not time: far fewer exact evaluations than combinations.
    candidates, center = random_candidates(18, 23)
    result = search_with_stats(candidates, 3, center, 2.0, 4, max_grasps=5)
    stats = result.outcome.stats
    assert stats.combinations == math.comb(18, 3)
    assert 5 <= stats.evaluated < stats.combinations // 10
    assert len(result.ranked_grasps) == 5


# --- edge cases ---------------------------------------------------------------------------

def test_fewer_candidates_than_fingers_give_an_empty_list():
    contacts = list(tripod().contacts)
    assert rank_grasps(contacts, fingers=4) == []
    assert rank_grasps([], fingers=1) == []
    assert rank_grasps_sampled(contacts, fingers=4) == []


def test_no_closure_grasp_gives_an_empty_list():
    # Frictionless 3D contacts need seven fingers; two hard fingers never resist the moment
    # about the line through them.
    candidates, center = random_candidates(10, 24, model=FRICTIONLESS)
    assert rank_grasps(candidates, 3, center) == []
    hard, center = random_candidates(10, 25)
    assert rank_grasps_exhaustive(hard, 2, center, cone_edges=4) == []
    result = search_with_stats(hard, 2, center, cone_edges=4)
    assert result.ranked_grasps == []
    assert result.outcome.stats.evaluated == 0  # all certified by the pair directions


def test_max_grasps_larger_than_the_closure_grasps():
    candidates, center = random_candidates(9, 26)
    slow = rank_grasps_exhaustive(candidates, 3, center, 2.0, 4, max_grasps=10 ** 6)
    fast = rank_grasps(candidates, 3, center, 2.0, 4, max_grasps=10 ** 6)
    assert 0 < len(slow) < math.comb(9, 3)
    assert_same_ranking(fast, slow)


def test_single_finger_grasps_are_never_in_closure():
    candidates, center = random_candidates(6, 27)
    assert rank_grasps(candidates, 1, center) == []


# --- near-duplicate candidates ------------------------------------------------------------

def test_exact_duplicates_tie_and_are_broken_by_indices_without_deduplication():
    base = ring_candidates(4, jitter=0.3, seed=5)
    candidates = base + base
    slow = rank_grasps_exhaustive(candidates, 3, cone_edges=4, max_grasps=100)
    fast = rank_grasps(candidates, 3, cone_edges=4, max_grasps=100, duplicate_tolerance=None)
    assert_same_ranking(fast, slow)
    assert len({r.score for r in fast}) < len(fast)  # there are ties


def test_duplicates_appear_once_and_the_first_in_canonical_order_is_kept():
    base, center = random_candidates(8, 28)
    rng = np.random.default_rng(0)
    copies = [Contact(c.position + 1e-8 * rng.normal(size=3), c.normal, c.friction)
              for c in base[:4]]
    candidates = base + copies  # 8..11 duplicate 0..3 within 1e-6 m
    # Of each pair the one with the smaller position (x, then y, then z) stays, so the kept
    # contact does not depend on which of the two comes first.
    expected = tuple(sorted(
        [i if tuple(base[i].position) < tuple(copies[i].position) else 8 + i
         for i in range(4)] + list(range(4, 8))))
    assert unique_candidate_indices(candidates, 1e-6) == expected
    swapped = copies + base[4:] + base[:4]
    kept = [tuple(swapped[i].position) for i in unique_candidate_indices(swapped, 1e-6)]
    assert sorted(kept) == sorted(tuple(candidates[i].position) for i in expected)
    fast = rank_grasps(candidates, 3, center, 2.0, 4, max_grasps=100)
    slow = rank_grasps_exhaustive(candidates, 3, center, 2.0, 4, max_grasps=100,
                                  duplicate_tolerance=1e-6)
    assert_same_ranking(fast, slow)
    assert all(set(r.contact_indices) <= set(expected) for r in fast)
    contact_sets = [frozenset(r.contact_indices) for r in fast]
    assert len(contact_sets) == len(set(contact_sets))


def test_what_counts_as_a_duplicate():
    first = Contact([0.0, 0.0, 0.05], [0.0, 0.0, -1.0], 0.5)
    near = Contact([1e-7, 0.0, 0.05], [0.0, 0.0, -1.0], 0.5)
    far = Contact([1e-3, 0.0, 0.05], [0.0, 0.0, -1.0], 0.5)
    tilted = Contact([0.0, 0.0, 0.05], [0.0, 0.01, -1.0], 0.5)
    slippery = Contact([0.0, 0.0, 0.05], [0.0, 0.0, -1.0], 0.2)
    assert unique_candidate_indices([first, near, far], 1e-6) == (0, 2)
    assert unique_candidate_indices([first, near, far], 1e-2) == (0,)
    assert unique_candidate_indices([first, tilted, slippery], 1e-6) == (0, 1, 2)
    assert unique_candidate_indices([first, near], None) == (0, 1)
    assert unique_candidate_indices([first, first], 0.0) == (0,)
    # A chain a ~ b ~ c with a, c apart: b goes, c stays (scanned in position order).
    chain = [Contact([x, 0.0, 0.05], [0.0, 0.0, -1.0]) for x in (0.0, 0.6e-6, 1.2e-6)]
    assert unique_candidate_indices(chain, 1e-6) == (0, 2)


def test_normals_exactly_the_normal_tolerance_apart_are_duplicates():
    # "At most DUPLICATE_NORMAL_TOLERANCE apart" includes the tolerance itself: find a tilt
    # whose unit normal is exactly 1e-6 from the first in floating point, and the next one
    # beyond it.
    first = Contact([0.0, 0.0, 0.05], [0.0, 0.0, -1.0], 0.5)

    def tilted(angle):
        return Contact([0.0, 0.0, 0.05], [np.sin(angle), 0.0, -np.cos(angle)], 0.5)

    def apart(angle):
        return float(np.linalg.norm(first.normal - tilted(angle).normal))
    angles = [1e-6 + k * 2e-22 for k in range(-1000, 1000)]
    exact = [a for a in angles if apart(a) == DUPLICATE_NORMAL_TOLERANCE]
    beyond = [a for a in angles if apart(a) > DUPLICATE_NORMAL_TOLERANCE]
    assert exact and beyond
    assert unique_candidate_indices([first, tilted(exact[0])], 1e-6) == (0,)
    assert unique_candidate_indices([first, tilted(beyond[0])], 1e-6) == (0, 1)


@pytest.mark.parametrize('value', [-1e-6, float('nan'), float('inf'), 'near', True])
def test_bad_duplicate_tolerance_is_named(value):
    with pytest.raises(InvalidInputError, match='duplicate_tolerance'):
        rank_grasps(list(tripod().contacts), duplicate_tolerance=value)
    with pytest.raises(InvalidInputError, match='duplicate_tolerance'):
        rank_grasps_exhaustive(list(tripod().contacts), duplicate_tolerance=value)


def test_max_combinations_refuses_large_enumerations():
    candidates, center = random_candidates(12, 29)
    with pytest.raises(InvalidInputError, match='max_combinations'):
        rank_grasps(candidates, 3, center, max_combinations=100)
    limited = rank_grasps(candidates, 3, center, cone_edges=4, max_combinations=220)
    assert_same_ranking(limited, rank_grasps(candidates, 3, center, cone_edges=4))
    assert limited


# --- the sampled (approximate) mode ------------------------------------------------------

def test_sampled_mode_is_deterministic_and_exact_on_its_sample():
    candidates, center = random_candidates(14, 30)
    first = rank_grasps_sampled(candidates, 3, center, 2.0, 4, samples=60, seed=7)
    again = rank_grasps_sampled(candidates, 3, center, 2.0, 4, samples=60, seed=7)
    assert [r.contact_indices for r in first] == [r.contact_indices for r in again]
    assert [r.score for r in first] == [r.score for r in again]
    assert first, 'the sample must contain closure grasps'
    for item in first:
        quality = evaluate_grasp(Grasp(item.grasp.contacts, center, 2.0), 4)
        assert quality.force_closure
        assert item.score == quality.epsilon
    scores = [r.score for r in first]
    assert scores == sorted(scores, reverse=True)
    result = search_with_stats(candidates, 3, center, 2.0, 4, samples=60, seed=7)
    assert result.outcome.stats.combinations == 60
    assert [r.contact_indices for r in result.ranked_grasps] == \
        [r.contact_indices for r in first]


def test_sampled_mode_is_the_ranking_of_its_sample():
    candidates, center = random_candidates(11, 31)
    rows = search_fast.sample_combinations(11, 3, 40, 3)
    sampled = rank_grasps_sampled(candidates, 3, center, 2.0, 4, max_grasps=100, samples=40,
                                  seed=3)
    everything = rank_grasps_exhaustive(candidates, 3, center, 2.0, 4, max_grasps=10 ** 6)
    # The sample indexes the candidates in their canonical order: by position, x first.
    canonical = sorted(range(11), key=lambda i: tuple(candidates[i].position))
    chosen = {tuple(sorted(canonical[int(i)] for i in row)) for row in rows}
    expected = [r for r in everything if tuple(sorted(r.contact_indices)) in chosen]
    assert_same_ranking(sampled, expected)
    # So the same candidates in another order give the same sample, and the same grasps.
    reversed_candidates = candidates[::-1]
    again = rank_grasps_sampled(reversed_candidates, 3, center, 2.0, 4, max_grasps=100,
                                samples=40, seed=3)
    assert [[tuple(c.position) for c in r.grasp.contacts] for r in again] == \
        [[tuple(c.position) for c in r.grasp.contacts] for r in sampled]


def test_sampled_mode_with_every_combination_is_the_full_search():
    candidates, center = random_candidates(9, 32)
    full = rank_grasps(candidates, 3, center, 2.0, 4, 'volume', 5)
    sampled = rank_grasps_sampled(candidates, 3, center, 2.0, 4, 'volume', 5, samples=10 ** 4)
    assert_same_ranking(sampled, full, 'volume')


@pytest.mark.parametrize('kwargs, field', [
    ({'samples': 0}, 'samples'),
    ({'samples': 2.5}, 'samples'),
    ({'seed': -1}, 'seed'),
    ({'seed': 'zero'}, 'seed'),
])
def test_bad_sampling_arguments_are_named(kwargs, field):
    with pytest.raises(InvalidInputError, match=field):
        rank_grasps_sampled(list(tripod().contacts), **kwargs)


@pytest.mark.parametrize('count, fingers, samples', [(30, 3, 50), (8, 3, 40), (8, 3, 56),
                                                     (40, 5, 300), (6, 6, 3)])
def test_sample_combinations_are_distinct_sorted_and_seeded(count, fingers, samples):
    rows = search_fast.sample_combinations(count, fingers, samples, seed=11)
    assert rows.shape == (min(samples, math.comb(count, fingers)), fingers)
    assert np.all(np.diff(rows, axis=1) > 0)
    assert rows.min() >= 0 and rows.max() < count
    assert len({tuple(r) for r in rows.tolist()}) == rows.shape[0]
    again = search_fast.sample_combinations(count, fingers, samples, seed=11)
    np.testing.assert_array_equal(rows, again)


@pytest.mark.parametrize('samples', [4, 8])
def test_samples_cover_the_combinations_uniformly(samples):
    # 3 among 6 (20 combinations), by rejection (4 samples) and by choice among all (8).
    counts = dict.fromkeys(itertools.combinations(range(6), 3), 0)
    for seed in range(400):
        for row in search_fast.sample_combinations(6, 3, samples, seed).tolist():
            counts[tuple(row)] += 1
    expected = 400 * samples / 20
    assert min(counts.values()) > 0.6 * expected
    assert max(counts.values()) < 1.4 * expected


# --- the kernels --------------------------------------------------------------------------

@pytest.mark.parametrize('count, fingers, rows', [(7, 1, 3), (7, 2, 5), (9, 3, 4), (8, 5, 7),
                                                  (5, 5, 2), (4, 5, 10)])
def test_combination_chunks_are_the_lexicographic_combinations(count, fingers, rows):
    chunks = list(search_fast.combination_chunks(count, fingers, rows))
    produced = [tuple(r) for chunk in chunks for r in chunk.tolist()]
    assert produced == list(itertools.combinations(range(count), fingers))


@pytest.mark.parametrize('dim, model, fingers, seed', [(3, HARD, 3, 40), (3, SOFT, 2, 41),
                                                       (2, HARD, 3, 42), (3, HARD, 4, 43)])
def test_bounds_hold_against_the_exact_metrics(dim, model, fingers, seed):
    candidates, center = random_candidates(8, seed, dim, model)
    context = search_bounds.wrench_blocks(candidates, center, 4, 2.0)
    combos = np.array(list(itertools.combinations(range(8), fingers)))
    bounds, starts = search_bounds.initial_bounds(context, combos, starts=3)
    stacked = context.gather(combos)
    scales = search_bounds.wrench_scales(stacked)
    refined = search_bounds.refine_bounds(stacked, starts, scales, np.full(len(combos), -np.inf))
    volumes = search_bounds.volume_bounds(stacked)
    # The supports at the starts are summed again (by the kernel, in another order).
    assert np.all(refined <= bounds + 1e-14 * scales)
    certified = 0
    for row, combo in enumerate(combos):
        quality = evaluate_grasp(Grasp([candidates[i] for i in combo], center, 2.0), 4)
        assert quality.epsilon <= max(refined[row], 0.0) + 1e-12
        assert quality.volume <= volumes[row] * (1.0 + 1e-9)
        if refined[row] <= search_fast.CERTIFICATE_LEVEL * scales[row]:
            certified += 1
            assert not quality.force_closure
        # The refined starts are unit directions: each bounds epsilon on its own.
        np.testing.assert_allclose(np.linalg.norm(starts[row], axis=1), 1.0)
    assert certified > 0


@pytest.mark.parametrize('dim, fingers, seed', [(3, 3, 44), (3, 4, 45), (2, 3, 46)])
def test_direction_masks_pass_exactly_the_rows_whose_fixed_bound_reaches_the_level(
        dim, fingers, seed):
    candidates, center = random_candidates(12, seed, dim)
    context = search_bounds.wrench_blocks(candidates, center, 4, 2.0)
    combos = np.array(list(itertools.combinations(range(12), fingers)))
    # The fixed-direction bound, from the support table directly.
    fixed = np.min(np.max(context.support[combos], axis=1), axis=1)
    masks = search_bounds.DirectionMasks(context)
    levels = np.quantile(fixed, [0.0, 0.1, 0.5, 0.9, 1.0])
    for level in list(levels) + [-1.0, fixed.max() + 1.0]:
        np.testing.assert_array_equal(masks.passing(combos, level, False), fixed >= level)
        np.testing.assert_array_equal(masks.passing(combos, level, True), fixed > level)
    # A row the masks drop has an initial bound below the level, and so a pruning key below
    # the cut the level was derived from.
    bounds, _ = search_bounds.initial_bounds(context, combos)
    level = float(np.median(fixed))
    assert np.all(bounds[~masks.passing(combos, level, False)] < level)
    norms = np.linalg.norm(context.blocks, axis=2).max(axis=1)
    assert masks.smallest_scale == norms.min() and masks.largest_scale == norms.max()


# The compiled bounds (grasp_planner.core._search_kernel) against their numpy oracles.

KERNEL_CASES = [(3, HARD, 3, 60), (3, SOFT, 2, 61), (2, HARD, 3, 62), (3, HARD, 4, 63),
                (3, 'mixed', 3, 64), (2, HARD, 2, 65)]


def kernel_case(dim, model, fingers, seed, count=12):
    """Return (candidates, center, context, combos, stacked, scales) of a random case."""
    if model == 'mixed':
        candidates, center = mixed_candidates(count, seed)
    else:
        candidates, center = random_candidates(count, seed, dim, model)
    context = search_bounds.wrench_blocks(candidates, center, 4, 2.0)
    combos = np.array(list(itertools.combinations(range(count), fingers)))
    stacked = context.gather(combos)
    return candidates, center, context, combos, stacked, search_bounds.wrench_scales(stacked)


def compiled():
    """Return the search kernel module (conftest waits for it to load)."""
    kernel = _fast_hull.KERNELS.search()
    assert kernel is not None, _fast_hull.KERNELS.search_error
    return kernel


@pytest.mark.parametrize('dim, model, fingers, seed', KERNEL_CASES)
def test_compiled_initial_bounds_are_the_oracles(dim, model, fingers, seed):
    _, _, context, combos, _, scales = kernel_case(dim, model, fingers, seed)
    assert _fast_hull.KERNELS.search() is not None
    for starts in (0, 1, 3):
        bounds, directions = search_bounds.initial_bounds(context, combos, starts)
        oracle, oracle_directions = search_bounds.initial_bounds_oracle(context, combos, starts)
        # The same table entries; only the pair supports on the other members are sums in
        # another order.
        np.testing.assert_allclose(bounds, oracle, rtol=0.0, atol=1e-14 * scales.max())
        assert directions.shape == oracle_directions.shape
        if starts:
            # The starts are the directions of the smallest values, best first: each one's
            # support is the oracle's value there (numpy may order exact ties otherwise).
            support = np.max(np.einsum('cpn,csn->csp', context.gather(combos),
                                       directions), axis=2)
            oracle_support = np.max(np.einsum('cpn,csn->csp', context.gather(combos),
                                              oracle_directions), axis=2)
            np.testing.assert_allclose(support, oracle_support, rtol=0.0,
                                       atol=1e-14 * scales.max())
            np.testing.assert_allclose(support[:, 0], bounds, rtol=0.0,
                                       atol=1e-14 * scales.max())
            assert np.all(np.diff(support, axis=1) >= -1e-14 * scales.max())


@pytest.mark.parametrize('dim, model, fingers, seed', KERNEL_CASES)
def test_combination_scales_are_those_of_the_gathered_wrenches(dim, model, fingers, seed):
    _, _, context, combos, stacked, scales = kernel_case(dim, model, fingers, seed)
    np.testing.assert_array_equal(search_bounds.combination_scales(context, combos), scales)


@pytest.mark.parametrize('dim, model, fingers, seed', KERNEL_CASES)
def test_compiled_pair_directions_are_the_oracles(dim, model, fingers, seed):
    _, _, context, _, _, _ = kernel_case(dim, model, fingers, seed)
    blocks = context.blocks
    first, second = np.triu_indices(blocks.shape[0], k=1)
    oracle, oracle_support = search_bounds.pair_directions_oracle(blocks, first, second)
    mine, support = compiled().pair_directions(blocks, first.astype(np.intp),
                                               second.astype(np.intp))
    np.testing.assert_allclose(np.linalg.norm(mine, axis=1), 1.0, rtol=0.0, atol=1e-15)
    stacked = np.concatenate([blocks[first], blocks[second]], axis=1)
    values = np.einsum('cpn,cn->cp', stacked, mine)
    np.testing.assert_allclose(support, np.column_stack([values.max(axis=1),
                                                         (-values).max(axis=1)]),
                               rtol=0.0, atol=1e-15)
    # An SVD's vector has an arbitrary sign; where the smallest singular value is simple
    # the vector is unique up to it, and so are the supports (swapped with the sign).
    sign = np.where(np.sum(mine * oracle, axis=1) >= 0.0, 1.0, -1.0)
    singular = np.linalg.svd(stacked, compute_uv=False)
    simple = singular[:, -2] - singular[:, -1] > 1e-6
    assert np.mean(simple) > 0.5
    np.testing.assert_allclose((sign[:, None] * mine)[simple], oracle[simple], rtol=0.0,
                               atol=1e-12)
    aligned = np.where(sign[:, None] > 0.0, support, support[:, ::-1])
    np.testing.assert_allclose(aligned[simple], oracle_support[simple], rtol=0.0, atol=1e-12)
    # Two 3D hard fingers leave the moment about their line free: both find it to roundoff.
    if dim == 3 and model == HARD:
        assert np.all(np.abs(support) <= 1e-15)


def saddle_free_reference(matrix, tangent, floor):
    """Return the saddle-free step from LAPACK's eigenpairs."""
    values, vectors = np.linalg.eigh(matrix)
    return -vectors @ ((vectors.T @ tangent) / np.maximum(np.abs(values), floor))


@pytest.mark.parametrize('size', [1, 2, 3, 4, 5])
def test_compiled_saddle_free_solve_is_lapacks(size):
    # The QL solve of the search kernel (eigenpairs never formed) against numpy's eigh, on
    # random, indefinite, diagonal, split (a zero off-diagonal), repeated-eigenvalue and tiny
    # matrices; and the Jacobi fallback takes over when too few rotations may be kept.
    kernel = compiled()
    rng = np.random.default_rng(size)
    floor = 1e-3
    cases = []
    for index in range(400):
        matrix = rng.normal(size=(size, size))
        matrix = matrix + matrix.T
        if index % 5 == 1:
            matrix = np.diag(rng.normal(size=size))
        elif index % 5 == 2 and size > 2:
            matrix[0, 1:] = matrix[1:, 0] = 0.0
        elif index % 5 == 3:
            basis, _ = np.linalg.qr(rng.normal(size=(size, size)))
            matrix = basis @ np.diag([1.0, 1.0, -2.0, -2.0, 3.0][:size]) @ basis.T
        elif index % 5 == 4:
            matrix *= 1e-6
        cases.append((matrix, rng.normal(size=size)))
    for matrix, tangent in cases:
        out = np.empty(size)
        assert kernel._saddle_free_solve(matrix.copy(), tangent, floor, out,
                                         np.empty((size + 2, size + 1)), np.empty((2, 64)),
                                         np.empty(64, dtype=np.intp))
        expected = saddle_free_reference(matrix, tangent, floor)
        np.testing.assert_allclose(out, expected, rtol=0.0,
                                   atol=1e-11 * np.max(np.abs(expected)))
    if size > 1:
        matrix, tangent = cases[0]
        assert not kernel._saddle_free_solve(matrix.copy(), tangent, floor, np.empty(size),
                                             np.empty((size + 2, size + 1)), np.empty((2, 0)),
                                             np.empty(0, dtype=np.intp))


@pytest.mark.parametrize('dim', [3, 6])
def test_compiled_newton_step_falls_back_to_jacobi_with_the_same_step(dim):
    # With no room for the QL rotations the step is Jacobi's: the same step to roundoff, on
    # indefinite and on positive definite Hessians (where Cholesky answers both times).
    kernel = compiled()
    rng = np.random.default_rng(dim)
    for index in range(200):
        u = rng.normal(size=dim)
        u /= np.linalg.norm(u)
        gradient = rng.normal(size=dim)
        hessian = rng.normal(size=(dim, dim))
        hessian = hessian + hessian.T if index % 2 else hessian @ hessian.T + dim * np.eye(dim)
        steps = []
        for room in (64, 0):
            step = np.empty(dim)
            length = kernel._newton_step(u, gradient, hessian, 1e-3,
                                         np.empty((4, max(dim, 5), dim)),
                                         np.empty((dim + 1, dim)), np.empty((2, room)),
                                         np.empty(room, dtype=np.intp), step)
            assert length == pytest.approx(np.linalg.norm(step), rel=1e-12)
            steps.append(step)
        np.testing.assert_allclose(steps[0], steps[1], rtol=0.0,
                                   atol=1e-10 * np.max(np.abs(steps[1])))


@pytest.mark.parametrize('dim, model, fingers, seed', KERNEL_CASES)
@pytest.mark.parametrize('temperature, steps', [(0.03, 1), (0.001, 1), (0.006, 2)])
def test_compiled_newton_steps_are_the_oracles(monkeypatch, dim, model, fingers, seed,
                                               temperature, steps):
    # A step or two, from the same starts: the compiled iteration (tangent-space curvature,
    # Cholesky or the QL solve) must give the oracle's iterates to roundoff. A wrong formula shows
    # here on most rows; only a trial within roundoff of being rejected may branch.
    _, _, context, combos, stacked, scales = kernel_case(dim, model, fingers, seed)
    _, starts = search_bounds.initial_bounds_oracle(context, combos, 3)
    free = np.full(len(combos), -np.inf)
    monkeypatch.setattr(search_bounds, 'TEMPERATURES', (temperature,))
    monkeypatch.setattr(search_bounds, 'NEWTON_STEPS', steps)
    oracle = search_bounds.refine_bounds_oracle(stacked, starts, scales, free)
    mine = compiled().refine(np.ascontiguousarray(stacked), np.ascontiguousarray(starts),
                             scales, free, np.array([temperature]), steps)
    close = np.abs(mine - oracle) <= 1e-12 * scales
    assert np.mean(close) >= 0.99, np.max(np.abs(mine - oracle) / scales)


@pytest.mark.parametrize('dim, model, fingers, seed', KERNEL_CASES)
def test_compiled_refinement_agrees_with_the_oracle_and_bounds_epsilon(dim, model, fingers,
                                                                       seed):
    candidates, center, context, combos, stacked, scales = kernel_case(dim, model, fingers,
                                                                       seed)
    bounds, starts = search_bounds.initial_bounds(context, combos, 3)
    free = np.full(len(combos), -np.inf)
    mine = search_bounds.refine_bounds(stacked, starts, scales, free)
    oracle = search_bounds.refine_bounds_oracle(stacked, starts, scales, free)
    # 18 steps amplify roundoff where a trial is accepted by a hair (the step tests above
    # check the iterates themselves), as they do between the oracle and itself with its
    # starts moved by an ulp; the planar pairs (four wrenches, flat stretches) differ most.
    assert np.mean(np.abs(mine - oracle) <= 1e-9 * scales) >= 0.8
    assert np.all(mine <= bounds + 1e-14 * scales)
    for row, combo in enumerate(combos):
        quality = evaluate_grasp(Grasp([candidates[i] for i in combo], center, 2.0), 4)
        assert quality.epsilon <= max(mine[row], 0.0) + 1e-12


def test_the_search_answers_the_same_without_its_compiled_bounds(monkeypatch):
    candidates, center = random_candidates(16, 66)
    with_kernel = search_with_stats(candidates, fingers=3, center_of_mass=center,
                                    torque_scale=2.0, cone_edges=4, max_grasps=6)
    monkeypatch.setattr(_fast_hull.KERNELS, 'search', lambda: None)
    without = search_with_stats(candidates, fingers=3, center_of_mass=center,
                                torque_scale=2.0, cone_edges=4, max_grasps=6)
    assert [r.contact_indices for r in with_kernel.ranked_grasps] == [
        r.contact_indices for r in without.ranked_grasps]
    assert [r.score for r in with_kernel.ranked_grasps] == [
        r.score for r in without.ranked_grasps]
    assert with_kernel.outcome.stats.combinations == without.outcome.stats.combinations


def test_refinement_stops_at_the_floor_and_stays_a_valid_bound():
    candidates, center = random_candidates(10, 47)
    context = search_bounds.wrench_blocks(candidates, center, 4, 2.0)
    combos = np.array(list(itertools.combinations(range(10), 3)))
    bounds, starts = search_bounds.initial_bounds(context, combos, starts=1)
    stacked = context.gather(combos)
    scales = search_bounds.wrench_scales(stacked)
    free = search_bounds.refine_bounds(stacked, starts, scales, np.full(len(combos), -np.inf))
    floor = np.full(len(combos), float(np.median(free)))
    stopped = search_bounds.refine_bounds(stacked, starts, scales, floor)
    # Stopping early never lowers a bound below what running on finds, and a row stops only
    # once at its floor: a row whose full run stays above the floor runs in full.
    assert np.all(stopped >= free - 1e-12)
    above = free > floor
    np.testing.assert_allclose(stopped[above], free[above], rtol=1e-12, atol=1e-15)
    assert np.all(stopped[~above] <= floor[~above])
    assert np.any(stopped[~above] > free[~above])


def test_should_stop_cancels_the_search_between_chunks_and_evaluations():
    candidates = _ring_for_stop(10)
    calls = []

    def stop_on_third_call():
        calls.append(None)
        return len(calls) >= 3

    with pytest.raises(SearchCancelled):
        rank_grasps(candidates, fingers=3, should_stop=stop_on_third_call)
    assert len(calls) == 3
    with pytest.raises(SearchCancelled):
        rank_grasps_sampled(candidates, fingers=3, samples=50, seed=1,
                            should_stop=lambda: True)


def test_should_stop_cancels_a_search_that_never_reaches_an_exact_evaluation():
    # The planner's timeout must stop a search even while it only streams and filters
    # combinations (a hand that rejects them all): the check runs per chunk, not only per
    # exact evaluation.
    candidates = _ring_for_stop(10)

    def reject_all(rows):
        return np.zeros(len(rows), dtype=bool)
    assert rank_grasps(candidates, fingers=3, combination_filter=reject_all) == []
    with pytest.raises(SearchCancelled):
        rank_grasps(candidates, fingers=3, should_stop=lambda: True,
                    combination_filter=reject_all)


def test_a_should_stop_that_never_fires_changes_nothing():
    candidates = _ring_for_stop(9)
    plain = rank_grasps(candidates, fingers=3)
    watched = rank_grasps(candidates, fingers=3, should_stop=lambda: False)
    assert [g.contact_indices for g in watched] == [g.contact_indices for g in plain]
    assert [g.score for g in watched] == [g.score for g in plain]
    assert plain


def _ring_for_stop(count):
    contacts = []
    for angle in 2.0 * np.pi * np.arange(count) / count:
        outward = np.array([np.cos(angle), np.sin(angle), 0.1 * np.sin(3 * angle)])
        outward /= np.linalg.norm(outward)
        contacts.append(Contact(0.05 * outward, -outward, 0.6))
    return contacts

"""
Behaviour a controller depends on, each pinned by a test that a small planted bug fails.

Every test here was checked against the bug it names (docs/testing.md, "Planted bugs"): the
stale-target withdrawal on both sides of ``max_input_age``, re-optimized targets on the
published grasp, ``max_grasps`` under every metric, the pruned search at a near-tie on the
``max_grasps`` cut, the interior point method just outside the range of G, the documented
seed formulas of the robust metrics and reproducible bandit choices.
"""

import time
import zlib

from builtin_interfaces.msg import Time
from grasp_factories import antipodal_pair, random_grasp, ring_candidates, tripod
from grasp_planner.core import (
    Contact,
    evaluate_grasp,
    evaluate_wrenches,
    ForceObjective,
    ForceOptimizer,
    Grasp,
    InvalidInputError,
    optimize_forces,
    optimize_forces_linearized,
    rank_grasps,
    rank_grasps_exhaustive,
)
from grasp_planner.core import search_fast
from grasp_planner.core._perturb import rotation_matrices
from grasp_planner.core.robust import (
    grasp_seed,
    robust_quality,
    robust_rerank,
    Uncertainty,
    wilson_interval,
)
from grasp_planner.core.search import rank_grasps_sampled, search_with_stats
from grasp_planner.planning.bandit import GraspBandit
from grasp_planner.planning.force_targets import target_options
from grasp_planner.planning.parameters import from_values, QUALITY_METRICS
from grasp_planner.planning.planner import GraspPlanner, PlanStatus
from grasp_planner.ros.node import COMMAND_CHECK_PERIOD
import msg_adapters
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from test_node import tripod_contacts, wait_until
from test_node_robust import ring_contacts, ROBUST

NS = 1_000_000_000


def planner_on_ring(overrides, **kwargs):
    planner = GraspPlanner(from_values({**ROBUST, **overrides}), **kwargs)
    planner.set_object_pose(np.eye(3), np.zeros(3), 0)
    planner.set_candidates(ring_contacts(), 0, False)
    return planner


# --- the node: a stale target is withdrawn, not earlier and not much later -----------------

def test_a_stale_target_is_withdrawn_within_one_check_period_after_max_input_age(harness):
    # On sim time the bound is exact whatever the machine's load: the target stays while the
    # inputs are younger than max_input_age, and is withdrawn (an empty ~/contact_wrenches)
    # at the latest one check period after that.
    age = 0.5
    h = harness({'max_input_age': age}, args=['--ros-args', '-p', 'use_sim_time:=true'])
    clock = h.peer.create_publisher(Clock, '/clock', 10)
    start = 1000 * NS

    def set_clock(ns):
        clock.publish(Clock(clock=Time(sec=ns // NS, nanosec=ns % NS)))
        assert wait_until(lambda: h.node.get_clock().now().nanoseconds == ns), ns
    set_clock(start)
    stamp = Time(sec=start // NS)
    h.publish_pose(stamp=stamp)
    h.publish_candidates(tripod_contacts(), stamp=stamp)
    h.wait_for('contact_wrenches', predicate=lambda m: len(m.data) > 0)
    h.settle()
    seen = h.count('contact_wrenches')

    def withdrawn():
        return [m for m in h.received['contact_wrenches'][seen:]
                if msg_adapters.multiarray_to_contact_wrenches(m).shape[0] == 0]
    # Up to just below max_input_age, in steps of half a check period: never withdrawn.
    step = int(COMMAND_CHECK_PERIOD * NS) // 2
    for now in range(start + step, start + int(age * NS) - step // 2, step):
        set_clock(now)
        assert not wait_until(withdrawn, timeout=0.1), f'withdrawn {(now - start) / NS} s old'
    set_clock(start + int(age * NS) - 1_000_000)
    assert not wait_until(withdrawn, timeout=0.3), 'withdrawn before max_input_age'
    # One check period (and a millisecond) past max_input_age: withdrawn.
    set_clock(start + int((age + COMMAND_CHECK_PERIOD) * NS) + 1_000_000)
    assert wait_until(withdrawn), 'still active one check period after max_input_age'


# --- the planner ------------------------------------------------------------------------------

def physical_residual(result, wrench):
    """|sum of the contact wrenches + wrench| [N, N m] on the published grasp (object frame)."""
    best = result.best
    forces, torsion = best.force.world_forces, best.force.world_torsion
    positions = best.grasp.positions - best.grasp.center_of_mass
    force = forces.sum(axis=0) + wrench[:3]
    torque = np.cross(positions, forces).sum(axis=0) + torsion.sum(axis=0) + wrench[3:]
    return float(np.linalg.norm(np.concatenate([force, torque])))


def test_reoptimized_targets_balance_the_wrench_on_the_bandit_chosen_grasp():
    planner = planner_on_ring({'bandit_enabled': True, 'bandit_prior_strength': 0.0},
                              bandit_seed=3)
    nominal = planner_on_ring({'quality_metric': 'epsilon'}).plan(0).grasps[0].ranked
    for _ in range(20):
        result = planner.plan(0)
        if result.grasps[0].ranked.contact_indices != nominal.contact_indices:
            break
        assert planner.record_outcome(False) == 'recorded'
    chosen = result.grasps[0].ranked
    assert chosen.contact_indices != nominal.contact_indices, 'the bandit never left the first'
    push = np.array([0.4, -0.3, -2.0, 0.01, -0.02, 0.004])
    planner.set_external_wrench(push, 0, False)
    again = planner.reoptimize(0)
    assert again.status is PlanStatus.PLANNED and again.grasps[0].ranked is chosen
    assert physical_residual(again, push) < 1e-6
    # The same forces as an optimizer of the published grasp alone gives.
    params = planner.params
    bound = params.max_normal_force if params.max_normal_force > 0.0 else None
    own = ForceOptimizer(chosen.grasp, params.force_objective, bound,
                         **target_options(params)).solve(-push)
    np.testing.assert_allclose(again.best.force.forces, own.forces, atol=1e-6)


@pytest.mark.parametrize('metric', QUALITY_METRICS)
@pytest.mark.parametrize('bandit', [False, True])
def test_max_grasps_is_kept_under_every_metric(metric, bandit):
    # A pool of 4 (robust_pool) and max_grasps 2: the first two of the full ranking.
    overrides = {'quality_metric': metric, 'bandit_enabled': bandit}
    full = planner_on_ring({**overrides, 'max_grasps': 4}, bandit_seed=1).plan(0)
    cut = planner_on_ring({**overrides, 'max_grasps': 2}, bandit_seed=1).plan(0)
    assert len(full.grasps) == 4 and len(cut.grasps) == 2
    names = [g.ranked.contact_indices for g in cut.grasps]
    assert len(set(names)) == 2
    if not bandit:
        assert names == [g.ranked.contact_indices for g in full.grasps[:2]]


def test_bandit_choices_are_reproducible_under_a_seed():
    def choices(seed):
        planner = planner_on_ring({'bandit_enabled': True, 'bandit_prior_strength': 0.0},
                                  bandit_seed=seed)
        picked = []
        for trial in range(12):
            picked.append(planner.plan(0).grasps[0].ranked.contact_indices)
            assert planner.record_outcome(trial % 3 == 0) == 'recorded'
        return picked
    first = choices(3)
    assert len(set(first)) > 1, 'uniform priors: the choice must vary'
    assert choices(3) == first


# --- the pruned search against its oracle at a near-tie on the cut --------------------------

def exact_for_some(original, chosen):
    """Wrap refine_bounds to give the exact epsilon (a valid, tight bound) on chosen rows."""
    def refine(stacked, starts, scales, floor):
        bounds = np.array(original(stacked, starts, scales, floor))
        for row, wrenches in enumerate(stacked):
            if chosen(wrenches):
                quality = evaluate_wrenches(wrenches)
                if quality.force_closure:
                    bounds[row] = min(bounds[row], quality.epsilon)
        return bounds
    return refine


@pytest.mark.parametrize('parity', [0, 1])
def test_near_ties_on_the_max_grasps_cut_equal_the_oracle_even_with_exact_bounds(
        monkeypatch, parity):
    # Ten candidates, the second five a copy of the first moved by about 1e-12: grasps come
    # in near-tying pairs (score differences far below BOUND_SLACK), so every cut of
    # max_grasps splits or borders such a pair. Bounds are upper bounds; the refinement
    # rarely makes them exact, so some rows (a fixed half, by a checksum of their wrenches)
    # get the exact epsilon as their bound. The search must still answer what the oracle
    # answers: a row tying with the cut is evaluated, never pruned.
    original = search_fast.refine_bounds
    monkeypatch.setattr(search_fast, 'refine_bounds', exact_for_some(
        original, lambda w: zlib.crc32(np.ascontiguousarray(w).tobytes()) % 2 == parity))
    for seed in range(2):
        base = ring_candidates(5, jitter=0.3, seed=seed)
        rng = np.random.default_rng(seed)
        near = [Contact(c.position * (1 + 1e-12 * rng.uniform(-1, 1)), c.normal, c.friction,
                        tangent=[0.0, 0.0, 1.0]) for c in base]
        candidates = base + near
        oracle = rank_grasps_exhaustive(candidates, 3, None, 20.0, 4, max_grasps=10 ** 6)
        scores = [g.score for g in oracle]
        assert min(abs(a - b) for a, b in zip(scores, scores[1:])) < 1e-9  # near-ties
        for cut in range(1, 8):
            fast = rank_grasps(candidates, 3, None, 20.0, 4, max_grasps=cut,
                               duplicate_tolerance=None)
            expected = oracle[:cut]
            assert [g.contact_indices for g in fast] == [g.contact_indices for g in expected]
            assert [g.score for g in fast] == [g.score for g in expected]


# --- the interior point method just outside the range of G ----------------------------------

@pytest.mark.parametrize('twist', [1e-7, 1e-6])
def test_interior_point_refuses_wrenches_just_outside_the_range_of_g(twist):
    # Two hard fingers on the x axis cannot twist the object about that axis: a wrench with
    # a small torque about x is infeasible, as Clarabel says, and never 'optimal'.
    grasp = antipodal_pair(0.5)
    wrench = np.array([0.0, 0.0, 1.0, twist, 0.0, 0.0])
    for objective in ForceObjective:
        exact = optimize_forces(grasp, wrench, objective)
        assert exact.status == 'infeasible'
        fast = ForceOptimizer(grasp, objective, solver='interior_point').solve(wrench)
        assert fast.status == exact.status and not fast.ok
        assert np.all(fast.forces == 0.0)
    # Inside the range (no twist) both find the same optimum.
    inside = wrench.copy()
    inside[3] = 0.0
    fast = ForceOptimizer(grasp, solver='interior_point').solve(inside)
    exact = optimize_forces(grasp, inside)
    assert fast.ok and exact.ok
    assert fast.objective == pytest.approx(exact.objective, rel=1e-6)


# --- the documented seed formulas of the robust metrics --------------------------------------

def test_grasp_seed_is_the_documented_seed_sequence_word():
    # numpy.random.SeedSequence([seed, len(indices), *indices]), the first 64-bit word
    # shifted right by one (63 bits); the pinned values keep it from drifting.
    for seed, indices in [(0, (0, 1, 2)), (7, (3, 5)), (123, (1, 4, 8, 9))]:
        word = np.random.SeedSequence([seed, len(indices), *indices]).generate_state(
            1, dtype=np.uint64)[0]
        assert grasp_seed(seed, indices) == int(word) >> 1
    assert grasp_seed(0, (0, 1, 2)) == 8896153632065238994
    assert grasp_seed(7, (3, 5)) == 6426087045124450123
    # The length is in the entropy: (1, 2) and the prefix-padded (0, 1, 2) differ.
    assert grasp_seed(0, (1, 2)) != grasp_seed(0, (0, 1, 2))


def test_robust_rerank_samples_each_grasp_with_its_own_seed():
    candidates = ring_contacts()
    pool = rank_grasps(candidates, 3, None, 20.0, 4, max_grasps=4)
    uncertainty = Uncertainty(position_std=0.003, normal_std=0.3, friction_std=0.2)
    reranked = robust_rerank(pool, uncertainty, 16, 5, 'p_force_closure', 4)
    by_indices = {g.contact_indices: g for g in reranked}
    assert sorted(by_indices) == sorted(g.contact_indices for g in pool)
    for nominal in pool:
        own = robust_quality(nominal.grasp, uncertainty, 16,
                             grasp_seed(5, nominal.contact_indices), 4)
        robust = by_indices[nominal.contact_indices].robust
        np.testing.assert_array_equal(robust.force_closure, own.force_closure)
        np.testing.assert_array_equal(robust.epsilons, own.epsilons)
    # Each grasp's draws are its own: the same grasp under another grasp's seed differs.
    first = pool[0]
    others = {tuple(robust_quality(first.grasp, uncertainty, 16, grasp_seed(5, g.contact_indices),
                                   4).epsilons) for g in pool}
    assert len(others) == len(pool)


# --- survivors of make mutate that were real gaps --------------------------------------------

@pytest.mark.parametrize('solver', ['clarabel', 'interior_point'])
def test_solve_time_is_the_time_the_solve_took(solver):
    # A measurement, not a speed requirement: within the wall time around the call.
    grasp = antipodal_pair(0.5)
    optimizer = ForceOptimizer(grasp, solver=solver)
    wrench = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    before = time.perf_counter()
    solution = optimizer.solve(wrench)
    elapsed = time.perf_counter() - before
    assert solution.ok and 0.0 < solution.solve_time <= elapsed
    before = time.perf_counter()
    solution = optimize_forces_linearized(grasp, wrench)
    assert 0.0 < solution.solve_time <= time.perf_counter() - before


def test_the_linearized_optimizer_uses_eight_cone_edges_by_default():
    grasp = antipodal_pair(0.5)
    wrench = np.array([0.3, 0.2, 1.0, 0.0, 0.01, 0.0])
    default = optimize_forces_linearized(grasp, wrench)
    eight = optimize_forces_linearized(grasp, wrench, cone_edges=8)
    nine = optimize_forces_linearized(grasp, wrench, cone_edges=9)
    np.testing.assert_array_equal(default.forces, eight.forces)
    assert np.abs(nine.forces - eight.forces).max() > 1e-6  # the count matters here


def test_one_wrench_and_planar_wrenches_are_valid_input():
    # The smallest inputs the validation accepts: one wrench (never closure) and n = 2.
    single = evaluate_wrenches([[1.0, 0.0, 0.0]])
    assert not single.force_closure and single.num_wrenches == 1
    planar = evaluate_wrenches([[1.0, 0.0], [-1.0, 0.5], [0.0, -1.0]])
    assert planar.force_closure and planar.epsilon > 0.0


def test_the_search_functions_default_to_eight_cone_edges():
    # Every ranking entry point scores with m = 8 and three fingers unless told otherwise
    # (docs/search.md).
    candidates = ring_candidates(5, jitter=0.3, seed=2)
    rankings = (rank_grasps(candidates, max_grasps=3),
                rank_grasps_exhaustive(candidates, max_grasps=3),
                search_with_stats(candidates, max_grasps=3).ranked_grasps,
                rank_grasps_sampled(candidates, max_grasps=3, samples=10, seed=0))
    for ranking in rankings:
        assert len(ranking) == 3
        for ranked in ranking:
            assert len(ranked.contact_indices) == 3
            assert ranked.score == pytest.approx(evaluate_grasp(ranked.grasp, 8).epsilon,
                                                 rel=1e-12)
            assert ranked.score != pytest.approx(evaluate_grasp(ranked.grasp, 9).epsilon,
                                                 rel=1e-9)


@pytest.mark.parametrize('scale', [0.0, -1.0, float('inf'), float('nan')])
def test_the_search_rejects_a_torque_scale_that_is_not_finite_and_positive(scale):
    candidates = ring_candidates(4)
    for search in (rank_grasps, rank_grasps_exhaustive):
        with pytest.raises(InvalidInputError, match='torque_scale'):
            search(candidates, 3, None, scale)


def test_search_stats_account_for_every_combination_on_cases_known_by_hand():
    # Three frictionless contacts give 3 < 7 primitive wrenches: all rejected by count. Two
    # hard fingers can never resist the moment about their line: all certified non-closure
    # by the pair directions as they stream in. Nothing is refined or evaluated.
    rng = np.random.default_rng(24)
    slippery = list(random_grasp(rng, 10, 3, 'frictionless', 0.5).contacts)
    stats = search_with_stats(slippery, 3, np.zeros(3)).outcome.stats
    assert (stats.combinations, stats.rejected_count, stats.rejected_initial) == (120, 120, 0)
    assert (stats.refined, stats.evaluated, stats.closure) == (0, 0, 0)
    hard = list(random_grasp(rng, 10, 3, 'hard_finger', 0.5).contacts)
    stats = search_with_stats(hard, 2, np.zeros(3), cone_edges=4).outcome.stats
    assert (stats.combinations, stats.rejected_count, stats.rejected_initial) == (45, 0, 45)
    assert (stats.refined, stats.evaluated, stats.closure) == (0, 0, 0)
    # A tripod of three candidates: one combination, refined, evaluated once, in closure.
    stats = search_with_stats(list(tripod().contacts), 3).outcome.stats
    assert (stats.combinations, stats.rejected_count, stats.rejected_initial) == (1, 0, 0)
    assert (stats.refined, stats.evaluated, stats.closure) == (1, 1, 1)


def test_wilson_interval_takes_a_single_trial():
    for successes in (0, 1):
        low, high = wilson_interval(successes, 1)
        assert 0.0 <= low < high <= 1.0
        assert (low == 0.0) if successes == 0 else (high == 1.0)


def test_planar_rotation_matrices_turn_counterclockwise_as_the_3d_ones_about_z():
    angles = np.array([[0.3], [np.pi / 2], [-2.0]])
    planar = rotation_matrices(angles)
    spatial = rotation_matrices(np.hstack([np.zeros((3, 2)), angles]))
    np.testing.assert_allclose(planar, spatial[:, :2, :2], atol=1e-15)
    np.testing.assert_allclose(planar[1] @ [1.0, 0.0], [0.0, 1.0], atol=1e-15)


def test_robust_quality_per_sample_arrays_are_read_only():
    quality = robust_quality(tripod(), Uncertainty(position_std=0.002), 4, 1, 4)
    for array in (quality.force_closure, quality.epsilons):
        assert not array.flags.writeable
        with pytest.raises(ValueError):
            array[0] = 0


def test_inputs_exactly_max_input_age_old_are_fresh_one_nanosecond_more_stale():
    limit = NS  # max_input_age 1 s
    for name in ('pose', 'candidates', 'external'):
        planner = GraspPlanner(from_values({'max_input_age': 1.0}))
        now = 100 * NS
        stamps = {'pose': now, 'candidates': now, 'external': now}
        stamps[name] = now - limit
        planner.set_object_pose(np.eye(3), np.zeros(3), stamps['pose'])
        planner.set_candidates(tripod_contacts(), stamps['candidates'], in_world_frame=True)
        planner.set_external_wrench([0.0, 0.0, -1.0, 0.0, 0.0, 0.0], stamps['external'], True)
        assert planner.plan(now).status is PlanStatus.PLANNED, name
        late = planner.plan(now + 1)
        assert late.status is PlanStatus.STALE_INPUT, name


def test_a_grasp_exactly_match_tolerance_away_is_the_same_arm():
    def pair(z):
        return Grasp([Contact([0.05, 0.0, z], [-1.0, 0.0, 0.0]),
                      Contact([-0.05, 0.0, z], [1.0, 0.0, 0.0])])
    bandit = GraspBandit(match_tolerance=0.125)
    arm = bandit.register(pair(0.0), 0.5)
    assert bandit.match(pair(0.125)) == arm  # both contacts exactly 0.125 m away
    assert bandit.match(pair(0.125 + 1e-9)) is None

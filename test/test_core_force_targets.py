"""Targets that survive execution: friction margin, minimum normal force, the unique target."""

import itertools
import math

from grasp_factories import antipodal_pair, planar_pair, random_grasp, tripod
from grasp_planner.core import _clarabel_backend
from grasp_planner.core import (
    Contact,
    ForceOptimizer,
    Grasp,
    InvalidInputError,
    optimize_forces,
    optimize_forces_linearized,
)
import numpy as np
import pytest

GRAVITY = 9.81
SOLVERS = ('clarabel', 'interior_point', 'auto')


def weight(mass):
    """Wrench the contacts must apply to hold `mass` [kg] against gravity along -z."""
    return np.array([0.0, 0.0, mass * GRAVITY, 0.0, 0.0, 0.0])


def box_grasp(count=4):
    """Contacts on the side faces (and bottom) of a 10 cm box: a min-max optimum with a face."""
    faces = [([0.05, 0.01, 0.0], [-1, 0, 0]), ([-0.05, -0.01, 0.02], [1, 0, 0]),
             ([0.0, 0.05, -0.01], [0, -1, 0]), ([0.01, -0.05, 0.0], [0, 1, 0]),
             ([0.0, 0.0, -0.05], [0, 0, 1])]
    return Grasp([Contact(p, n, 0.6) for p, n in faces[:count]])


def cone_use(solution, grasp):
    """(k,) ||f_t|| / (mu f_z) of each contact: 1 on the cone's edge."""
    mu = np.array([c.friction for c in grasp.contacts])
    return np.linalg.norm(solution.forces[:, :2], axis=1) / (mu * solution.forces[:, 2])


@pytest.mark.parametrize('solver', SOLVERS)
def test_a_friction_margin_plans_inside_the_lowered_cone(solver):
    # Two fingers holding 1 kg: the exact optimum is on the cone's edge (f_t = mu f_z); with
    # a margin m the optimum is the one of friction (1 - m) mu: f_z = m g / (2 (1 - m) mu).
    mu, margin = 0.5, 0.25
    grasp = antipodal_pair(mu)
    exact = ForceOptimizer(grasp, solver=solver).solve(weight(1.0))
    planned = ForceOptimizer(grasp, solver=solver, friction_margin=margin).solve(weight(1.0))
    assert exact.ok and planned.ok
    np.testing.assert_allclose(cone_use(exact, grasp), 1.0, rtol=1e-6)
    np.testing.assert_allclose(cone_use(planned, grasp), 1.0 - margin, rtol=1e-6)
    lowered = mu * (1.0 - margin)
    np.testing.assert_allclose(planned.normal_forces, GRAVITY / (2.0 * lowered), rtol=1e-6)
    assert planned.objective == pytest.approx(GRAVITY / 2 * math.sqrt(1 + lowered ** -2),
                                              rel=1e-6)
    np.testing.assert_allclose(planned.world_forces.sum(axis=0), [0.0, 0.0, GRAVITY],
                               atol=1e-7)


@pytest.mark.parametrize('solver', SOLVERS)
def test_a_friction_margin_plans_planar_grasps_inside_the_lowered_cone(solver):
    # The planar counterpart: two fingers on the x axis hold a weight along y, so each
    # tangential force is half of it and the optimum uses the whole lowered cone. (A margin
    # used to rebuild planar contacts with their computed tangent, which a 2D Contact refuses.)
    mu, margin = 0.5, 0.25
    grasp = planar_pair(mu)
    load = np.array([0.0, GRAVITY, 0.0])
    planned = ForceOptimizer(grasp, solver=solver, friction_margin=margin).solve(load)
    assert planned.ok
    lowered = mu * (1.0 - margin)
    tangential = np.abs(planned.forces[:, 0])
    np.testing.assert_allclose(tangential, GRAVITY / 2, rtol=1e-6)
    np.testing.assert_allclose(planned.normal_forces, GRAVITY / (2.0 * lowered), rtol=1e-6)
    np.testing.assert_allclose(planned.world_forces.sum(axis=0)[:2], [0.0, GRAVITY],
                               atol=1e-7)


@pytest.mark.parametrize('solver', SOLVERS)
def test_a_minimum_normal_force_lifts_every_normal_force(solver):
    # The pair needs f_z = m g / (2 mu) = 9.81 N; asking for 12 N squeezes harder, J follows.
    grasp = antipodal_pair(0.5)
    solution = ForceOptimizer(grasp, solver=solver, min_normal_force=12.0).solve(weight(1.0))
    assert solution.ok
    np.testing.assert_allclose(solution.normal_forces, 12.0, rtol=1e-6)
    assert solution.objective == pytest.approx(math.hypot(12.0, GRAVITY / 2), rel=1e-6)
    # Below what the grasp needs anyway the minimum changes nothing.
    loose = ForceOptimizer(grasp, solver=solver, min_normal_force=5.0).solve(weight(1.0))
    np.testing.assert_allclose(loose.normal_forces, GRAVITY, rtol=1e-6)


def test_a_minimum_normal_force_holds_for_a_zero_wrench_by_a_squeeze():
    grasp = tripod(0.5)
    solution = optimize_forces(grasp, np.zeros(6), min_normal_force=2.0)
    assert solution.ok and solution.residual < 1e-9
    assert np.all(solution.normal_forces >= 2.0 * (1 - 1e-6))
    assert optimize_forces(grasp, np.zeros(6)).objective == 0.0


@pytest.mark.parametrize('solver', SOLVERS + ('linearized',))
def test_a_minimum_above_the_normal_bound_is_infeasible_never_nan(solver):
    objective = 'min_sum_squares' if solver == 'linearized' else 'min_max_force'
    grasp = tripod(0.5)
    solution = ForceOptimizer(grasp, objective, max_normal_force=3.0, solver=solver,
                              min_normal_force=4.0).solve(weight(0.1))
    assert solution.status == 'infeasible' and not solution.ok
    for array in (solution.forces, solution.world_forces, solution.torsion):
        assert np.all(array == 0.0)
    assert math.isfinite(solution.objective) and math.isfinite(solution.residual)


def test_the_linearized_backend_honours_margin_and_minimum():
    grasp = tripod(0.5)
    plain = optimize_forces_linearized(grasp, weight(1.0))
    both = optimize_forces_linearized(grasp, weight(1.0), friction_margin=0.3,
                                      min_normal_force=12.0)
    same = ForceOptimizer(grasp, 'min_sum_squares', solver='linearized', friction_margin=0.3,
                          min_normal_force=12.0).solve(weight(1.0))
    assert plain.ok and both.ok and same.ok
    assert np.all(both.normal_forces >= 12.0 * (1 - 1e-6))
    assert np.all(cone_use(both, grasp) <= 0.7 * (1 + 1e-6))
    assert np.max(cone_use(plain, grasp)) > 0.75
    np.testing.assert_allclose(same.forces, both.forces, atol=1e-9)
    # The margin alone: no minimum force to lift the forces off the cones' edges.
    margin = optimize_forces_linearized(grasp, weight(1.0), friction_margin=0.3)
    assert margin.ok and np.max(cone_use(margin, grasp)) <= 0.7 * (1 + 1e-6)
    assert margin.objective > plain.objective


def test_the_defaults_are_the_exact_optimum_bit_for_bit():
    grasp = box_grasp()
    wrench = np.array([1.0, 2.0, 9.81, 0.01, 0.0, 0.0])
    plain = optimize_forces(grasp, wrench)
    explicit = optimize_forces(grasp, wrench, friction_margin=0.0, min_normal_force=0.0,
                               optimum_tolerance=0.0)
    np.testing.assert_array_equal(plain.forces, explicit.forces)
    assert ForceOptimizer(grasp).problem.plain
    assert not ForceOptimizer(grasp, optimum_tolerance=0.1).problem.plain


@pytest.mark.parametrize('wrench', [weight(1.0), np.array([1.0, 2.0, 9.81, 0.01, 0.0, 0.0])])
def test_the_target_is_unique_where_the_exact_optimum_is_not(wrench):
    # Four side contacts of a box: the min-max optimum has a face of optimal forces, and two
    # solvers return different points of it (more than 0.1 % of J apart). The target (least
    # squares within 5 % of the optimum) is one point: every backend, every contact order.
    grasp = box_grasp()
    exact = [ForceOptimizer(grasp, solver=s).solve(wrench) for s in ('clarabel',
                                                                     'interior_point')]
    assert exact[0].objective == pytest.approx(exact[1].objective, rel=1e-6)
    assert np.max(np.abs(exact[0].world_forces - exact[1].world_forces)) > (
        1e-3 * exact[0].objective)
    reference = ForceOptimizer(grasp, solver='clarabel', optimum_tolerance=0.05).solve(wrench)
    assert reference.ok
    assert reference.objective <= 1.05 * exact[0].objective * (1 + 1e-6)
    squares = np.sum(reference.forces ** 2)
    assert squares < min(np.sum(e.forces ** 2) for e in exact)
    for order in itertools.permutations(range(grasp.num_contacts)):
        permuted = Grasp([grasp.contacts[i] for i in order])
        for solver in SOLVERS:
            target = ForceOptimizer(permuted, solver=solver, optimum_tolerance=0.05).solve(
                wrench)
            assert target.ok
            np.testing.assert_allclose(target.world_forces, reference.world_forces[list(order)],
                                       atol=1e-6 * reference.objective)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_the_target_is_continuous_in_the_wrench(seed):
    # Along a straight path of wrenches the targets move in steps that shrink with the step
    # of the wrench (Lipschitz): halving the step halves the largest change, and no step
    # jumps far above the typical one.
    rng = np.random.default_rng(seed)
    options = {'friction_margin': 0.2, 'min_normal_force': 1.0, 'optimum_tolerance': 0.05}
    while True:  # a grasp that holds the whole path with the margin
        grasp = random_grasp(rng, 4, friction=0.6, tilt=0.3)
        direction = rng.normal(size=6) * np.repeat([2.0, 0.1], 3)
        if all(optimize_forces(grasp, weight(1.0) + t * direction, **options).ok
               for t in (0.0, 0.1, 0.2)):
            break
    optimizer = ForceOptimizer(grasp, solver='clarabel', **options)
    largest = []
    for steps in (40, 80):
        path = [optimizer.solve(weight(1.0) + t * direction)
                for t in np.linspace(0.0, 0.2, steps + 1)]
        assert all(solution.ok for solution in path)
        changes = [np.max(np.abs(b.world_forces - a.world_forces))
                   for a, b in zip(path, path[1:])]
        assert max(changes) <= 3.0 * np.median(changes) + 1e-6
        largest.append(max(changes))
    assert largest[1] <= 0.6 * largest[0] + 1e-6


@pytest.mark.parametrize('name, value', [
    ('friction_margin', -0.1), ('friction_margin', 1.0), ('friction_margin', math.nan),
    ('min_normal_force', -1.0), ('min_normal_force', math.inf), ('min_normal_force', True),
    ('optimum_tolerance', -0.01), ('optimum_tolerance', 'a')])
def test_bad_target_options_are_rejected_by_name(name, value):
    with pytest.raises(InvalidInputError, match=name):
        ForceOptimizer(tripod(0.5), **{name: value})
    with pytest.raises(InvalidInputError, match=name):
        optimize_forces(tripod(0.5), weight(1.0), **{name: value})


def test_the_iterations_of_a_unique_target_count_both_stages():
    # ForceSolution.iterations is the solver's whole work: for the unique target that is the
    # min-max stage (the same problem as without the tolerance) and the least-squares stage.
    grasp, wrench = box_grasp(), weight(1.0)
    stage_one = ForceOptimizer(grasp, solver='clarabel').solve(wrench)
    both = ForceOptimizer(grasp, solver='clarabel', optimum_tolerance=0.05).solve(wrench)
    assert stage_one.ok and both.ok
    assert stage_one.iterations > 0
    assert both.iterations > stage_one.iterations


@pytest.mark.parametrize('tolerance', [0.0, 0.05])
def test_the_iterations_count_every_clarabel_run(monkeypatch, tolerance):
    # A 1 uN load on two contacts of friction 1e-5 needs 0.05 N normal forces: 5e4 times the
    # wrench, beyond the bound the solve lowers to (BOUND_SCALE_LIMIT), so Clarabel runs again
    # with the full 1 N bound (and, with a tolerance, the least-squares stage runs after).
    runs = []
    original = _clarabel_backend.ClarabelBackend._run

    def counted(self, *args, **kwargs):
        result = original(self, *args, **kwargs)
        runs.append(result.iterations)
        return result
    monkeypatch.setattr(_clarabel_backend.ClarabelBackend, '_run', counted)
    grasp = Grasp([Contact([0.05, 0.0, 0.0], [-1.0, 0.0, 0.0], 1e-5),
                   Contact([-0.05, 0.0, 0.0], [1.0, 0.0, 0.0], 1e-5)])
    solution = ForceOptimizer(grasp, solver='clarabel', max_normal_force=1.0,
                              optimum_tolerance=tolerance).solve([0.0, 0.0, 1e-6, 0, 0, 0])
    assert solution.ok
    np.testing.assert_allclose(solution.normal_forces, 0.05, rtol=1e-4)
    assert len(runs) == (3 if tolerance else 2) and min(runs) > 0
    assert solution.iterations == sum(runs)

"""
Force optimization answers that are right at every scale (issue 14, items 10 and 11).

Every solver path (``optimize_forces`` on Clarabel, ``ForceOptimizer`` with the compiled
interior point method, with Clarabel, and with the interior point method handing every solve
to its Clarabel fallback, the planner's re-optimization, and ``optimize_forces_linearized``)
must give the same answer, scaled, for wrenches from 1e-9 to 1e4 N, and never the status
'optimal' for forces outside the cones or off the wrench. The checks here rebuild ``G f``
from the contact frames and lever arms and test the cones by hand, relative to the wrench and
the forces. The linearized QP must solve feasible bounded problems (issue 14, item 10: bounds
just above the smallest feasible one, found by an independent LP on edge weights) and never
call them infeasible. Rows go to docs/reliability.md (``python -m
grasp_planner.tools.reliability_report``).
"""

from collections import Counter
import dataclasses
import math

from grasp_factories import antipodal_pair, tripod
from grasp_planner.core import (
    Contact,
    ContactModel,
    ForceOptimizer,
    Grasp,
    optimize_forces,
    optimize_forces_linearized,
)
from grasp_planner.core import forces
from grasp_planner.core._answer_check import ANSWER_TOLERANCE
from grasp_planner.core._force_problem import _checked
from grasp_planner.planning.parameters import from_values
from grasp_planner.planning.planner import GraspPlanner, PlanKind, PlanStatus
import numpy as np
import pytest
from reliability_record import record
from scipy.optimize import linprog

#: The wrench magnitudes every path must handle alike [N, N m].
SCALES = (1e-9, 1e-6, 1e-3, 1.0, 1e2, 1e4)
#: An optimal answer meets G f = w to this fraction of |w|, and its cones, torsion limits and
#: bound to this fraction of max_i |f_i| (of the bound).
TOLERANCE = 1e-6
#: Optima at two scales agree to this, relative (Clarabel and the interior point method stop
#: at 1e-8, relative to the scaled problem).
OPTIMUM_RTOL = 1e-6
OBJECTIVES = ('min_max_force', 'min_sum_squares', 'feasibility')
NS = 1_000_000_000


@pytest.fixture(scope='module', autouse=True)
def compiled_kernel():
    """Load the interior point kernel first (a cold numba cache compiles it here, once)."""
    forces.load_force_kernel()


# ---------------------------------------------------------------------------------------------
# Grasps and the independent check


def box_soft():
    """Five soft fingers on a 10 cm box (four sides and the bottom)."""
    faces = [([0.05, 0.01, 0.0], [-1, 0, 0]), ([-0.05, -0.01, 0.02], [1, 0, 0]),
             ([0.0, 0.05, -0.01], [0, -1, 0]), ([0.01, -0.05, 0.0], [0, 1, 0]),
             ([0.0, 0.0, -0.05], [0, 0, 1])]
    return Grasp([Contact(p, n, 0.5, 'soft_finger', 0.01) for p, n in faces],
                 center_of_mass=[0.002, -0.001, 0.003])


def mixed():
    """Hard, soft and frictionless contacts with different coefficients."""
    return Grasp([
        Contact([0.05, 0.0, 0.0], [-1, 0.1, 0], 0.4, 'hard_finger'),
        Contact([-0.05, 0.01, 0.0], [1, 0, 0.1], 0.7, 'soft_finger', 0.01),
        Contact([0.0, 0.05, 0.01], [0, -1, 0], 0.0, 'frictionless'),
        Contact([0.0, -0.05, 0.0], [0, 1, 0], 0.5, 'soft_finger', 0.005),
    ], center_of_mass=[0.0, 0.0, 0.01])


def planar():
    """Three planar frictional contacts around the origin."""
    angles = np.array([0.1, 2.2, 4.3])
    return Grasp([Contact(0.1 * np.array([math.cos(a), math.sin(a)]),
                          [-math.cos(a), -math.sin(a)], 0.4) for a in angles],
                 center_of_mass=[0.01, 0.0])


GRASPS = {'tripod': lambda: tripod(0.5), 'box_soft': box_soft, 'mixed': mixed,
          'planar': planar}


def unit_wrenches(grasp, count, seed):
    """Random wrenches with max |w_i| = 1 (torques of lever-arm size before that)."""
    rng = np.random.default_rng(seed)
    if grasp.wrench_dim == 3:
        raw = rng.normal(size=(count, 3)) * [1.0, 1.0, 0.05]
    else:
        raw = rng.normal(size=(count, 6)) * np.repeat([1.0, 0.05], 3)
    return raw / np.max(np.abs(raw), axis=1, keepdims=True)


def violation(grasp, solution, wrench, bound=None, edges=None):
    """
    Return how far an answer is from problem 5.5, relative; <= 0 is exact.

    G f is rebuilt from the contact frames and lever arms; the friction cone is the exact one,
    or with ``edges`` the inscribed pyramid of that many edges (its facets by hand).
    """
    largest = max(float(np.max(np.linalg.norm(solution.forces, axis=1))), 1e-300)
    size = float(np.linalg.norm(wrench))
    total = np.zeros(grasp.wrench_dim)
    worst = -math.inf
    for contact, (fx, fy, fz), tau in zip(grasp.contacts, solution.forces, solution.torsion):
        lever = contact.position - grasp.center_of_mass
        worst = max(worst, -fz / largest)
        if contact.model is ContactModel.FRICTIONLESS:
            worst = max(worst, math.hypot(fx, fy) / largest)
        elif edges is not None and grasp.dim == 3:
            facets = 2.0 * np.pi * (np.arange(edges) + 0.5) / edges
            reach = fx * np.cos(facets) + fy * np.sin(facets)
            inradius = contact.friction * math.cos(math.pi / edges) * fz
            worst = max(worst, (float(np.max(reach)) - inradius) / largest)
        else:
            worst = max(worst, (math.hypot(fx, fy) - contact.friction * fz) / largest)
        gamma = contact.torsional_friction if contact.model is ContactModel.SOFT_FINGER else 0.0
        worst = max(worst, (abs(tau) - gamma * fz) / (gamma * largest + size))
        if bound is not None:
            worst = max(worst, fz / bound - 1.0)
        if grasp.dim == 2:
            world = fx * contact.rotation[:, 0] + fz * contact.rotation[:, 1]
            total += [world[0], world[1], lever[0] * world[1] - lever[1] * world[0]]
        else:
            world = contact.rotation @ np.array([fx, fy, fz])
            total += np.concatenate([world, np.cross(lever, world) + tau * contact.normal])
    return max(worst, float(np.linalg.norm(total - wrench)) / size)


def power(objective):
    """J(a w) = a^power J(w)."""
    return 2 if objective == 'min_sum_squares' else 1


# ---------------------------------------------------------------------------------------------
# The solver paths


class AlwaysUndecided:
    """A kernel that decides nothing: every solve goes to the optimizer's Clarabel fallback."""

    def __call__(self, floats, ints, wrench, out):
        return 2, 0


def solver_paths():
    """Name -> function (grasp, objective, bound) -> solve(wrench)."""
    def optimizer(solver):
        return lambda grasp, objective, bound: ForceOptimizer(grasp, objective, bound,
                                                              solver=solver).solve

    def fallback(grasp, objective, bound):
        built = ForceOptimizer(grasp, objective, bound)
        built._backend._kernel = AlwaysUndecided()
        return built.solve

    return {
        'optimize_forces (Clarabel)': lambda grasp, objective, bound: (
            lambda w: optimize_forces(grasp, w, objective, bound)),
        'ForceOptimizer, interior point': optimizer('interior_point'),
        'ForceOptimizer, Clarabel': optimizer('clarabel'),
        'ForceOptimizer, interior point -> Clarabel fallback': fallback,
        'optimize_forces_linearized (OSQP)': lambda grasp, objective, bound: (
            lambda w: optimize_forces_linearized(grasp, w, max_normal_force=bound)),
    }


PATHS = solver_paths()
LINEARIZED = 'optimize_forces_linearized (OSQP)'


def objectives_of(path):
    return ('min_sum_squares',) if path == LINEARIZED else OBJECTIVES


# ---------------------------------------------------------------------------------------------
# Item 11: scale invariance on every path


@pytest.mark.parametrize('path', list(PATHS))
def test_every_solver_path_gives_the_same_answer_scaled_from_1e_9_to_1e4(path):
    make = PATHS[path]
    edges = 8 if path == LINEARIZED else None
    tally = Counter()
    worst_deviation = 0.0
    worst_violation = -math.inf
    for name, grasp_of in GRASPS.items():
        grasp = grasp_of()
        for objective in objectives_of(path):
            for wrench in unit_wrenches(grasp, 3, seed=len(name)):
                reference = make(grasp, objective, None)(wrench)
                # A bound that cuts into the unit optimum where there is one, scaled along.
                peak = float(np.max(reference.normal_forces)) if reference.ok else 1.0
                for bound in (None, 0.9 * peak):
                    unit = make(grasp, objective, bound)(wrench)
                    for scale in SCALES:
                        scaled_bound = None if bound is None else bound * scale
                        answer = make(grasp, objective, scaled_bound)(scale * wrench)
                        tally[answer.status.value] += 1
                        assert answer.status == unit.status, (name, objective, bound, scale)
                        if not answer.ok:
                            assert not np.any(answer.forces)
                            continue
                        gap = violation(grasp, answer, scale * wrench, scaled_bound, edges)
                        worst_violation = max(worst_violation, gap)
                        assert gap <= TOLERANCE, (name, objective, bound, scale, gap)
                        expected = unit.objective * scale ** power(objective)
                        deviation = abs(answer.objective - expected) / max(
                            expected, 1e-12 * scale ** power(objective))
                        worst_deviation = max(worst_deviation, deviation)
                        assert deviation <= OPTIMUM_RTOL, (name, objective, bound, scale)
    assert tally['optimal'] and tally['infeasible']
    record('force_answers', check='same answer, scaled, |w| from 1e-9 to 1e4 N', path=path,
           solves=sum(tally.values()),
           result=f'{tally["optimal"]} optimal, {tally["infeasible"]} infeasible at every scale '
                  f'alike; optimum within {worst_deviation:.1e} of the scaled unit one; '
                  f'optimal answers within {max(worst_violation, 0.0):.1e} of cones and wrench')


@pytest.mark.parametrize('path', list(PATHS))
def test_a_fixed_bound_far_above_tiny_wrenches_changes_nothing(path):
    # The node's max_normal_force stays put while wrenches shrink: a bound of 50 N over a
    # 1e-9 N wrench, lowered for the solve, must give the unbounded answer.
    make = PATHS[path]
    grasp = tripod(0.5)
    objective = objectives_of(path)[0]
    for wrench in unit_wrenches(grasp, 3, seed=3):
        for scale in (1e-9, 1e-3, 1.0):
            free = make(grasp, objective, None)(scale * wrench)
            bounded = make(grasp, objective, 50.0)(scale * wrench)
            assert bounded.status == free.status == 'optimal'
            assert bounded.objective == pytest.approx(free.objective, rel=OPTIMUM_RTOL)
            assert violation(grasp, bounded, scale * wrench, 50.0,
                             8 if path == LINEARIZED else None) <= TOLERANCE
    # And a bound that the forces need all of still holds, at any wrench scale.
    wrench = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    for scale in (1e-9, 1.0, 1e4):
        needed = make(grasp, objective, None)(scale * wrench)
        peak = float(np.max(needed.normal_forces))
        tight = make(grasp, objective, 1.000001 * peak)(scale * wrench)
        assert tight.ok and float(np.max(tight.normal_forces)) <= 1.000001 * peak * (1 + 1e-9)
        assert make(grasp, objective, 0.99 * peak)(scale * wrench).status == 'infeasible'


def test_the_tripod_under_a_nanonewton_wrench_gets_the_optimum_inside_the_cones():
    # The reported case: optimize_forces said 'optimal' with J = 6.2e-10 N while the optimum
    # is 1.34e-9 N, one friction cone violated by 110 % of |f|.
    grasp = tripod(0.5)
    direction = np.array([0.3, -0.2, 1.0, 0.01, -0.02, 0.005])
    unit = optimize_forces(grasp, direction)
    assert unit.ok and unit.objective == pytest.approx(math.sqrt(1.8), rel=1e-6)
    for path, make in PATHS.items():
        objective = objectives_of(path)[0]
        reference = make(grasp, objective, None)(direction)
        tiny = make(grasp, objective, None)(1e-9 * direction)
        assert tiny.ok, path
        assert violation(grasp, tiny, 1e-9 * direction, None,
                         8 if path == LINEARIZED else None) <= TOLERANCE, path
        assert tiny.objective == pytest.approx(reference.objective * 1e-9 ** power(objective),
                                               rel=OPTIMUM_RTOL), path
    record('force_answers', check='tripod, w = 1e-9 [0.3, -0.2, 1, 0.01, -0.02, 0.005]',
           path='every path', solves=2 * len(PATHS),
           result=f'optimal, J = {1e-9 * unit.objective:.4g} N (1e-9 times the unit optimum), '
                  'inside the cones')


def collinear_hard_fingers():
    """Three hard fingers on the x axis: no torque about x, whatever the forces."""
    return Grasp([Contact([0.05, 0.0, 0.0], [-1.0, 0.0, 0.0], 0.5),
                  Contact([-0.05, 0.0, 0.0], [1.0, 0.0, 0.0], 0.5),
                  Contact([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.5)])


@pytest.mark.parametrize('name, grasp_of, direction', [
    ('antipodal pair, w = [0, 0, 1, 1e-7, 0, 0]', antipodal_pair,
     [0.0, 0.0, 1.0, 1e-7, 0.0, 0.0]),
    ('collinear fingers, w = [0, 0.3, 1, 1e-3, 0, 0]', collinear_hard_fingers,
     [0.0, 0.3, 1.0, 1e-3, 0.0, 0.0]),
])
def test_wrenches_the_contacts_cannot_resist_are_infeasible_at_every_scale(name, grasp_of,
                                                                           direction):
    # Contacts on one line apply no torque about it: a wrench with such a torque is outside
    # the range of G, however small it is relative to the force; every path, every scale.
    grasp = grasp_of()
    direction = np.array(direction)
    statuses = Counter()
    for path, make in PATHS.items():
        for objective in objectives_of(path):
            solve = make(grasp, objective, None)
            for scale in SCALES:
                answer = solve(scale * direction)
                statuses[answer.status.value] += 1
                assert answer.status == 'infeasible', (path, objective, scale)
                assert not np.any(answer.forces)
    record('force_answers', check=name, path='every path, every objective',
           solves=sum(statuses.values()),
           result='infeasible at every scale from 1e-9 to 1e4 (never optimal)')


def test_a_zero_wrench_gets_zero_forces_on_every_path():
    grasp = box_soft()
    for path, make in PATHS.items():
        for objective in objectives_of(path):
            answer = make(grasp, objective, 10.0)(np.zeros(6))
            assert answer.ok and not np.any(answer.forces) and answer.objective == 0.0, path
            assert answer.residual == 0.0


def test_the_planner_reoptimizes_tiny_and_large_external_wrenches_alike():
    # Scale invariance is a property of the problem without a minimum normal force (an
    # absolute squeeze of 1 N by default); the margin and the unique target keep it.
    planner = GraspPlanner(from_values({'max_normal_force': 100.0, 'min_normal_force': 0.0}))
    planner.set_object_pose(np.eye(3), np.zeros(3), 100 * NS)
    planner.set_candidates(list(tripod(0.5).contacts), 100 * NS, in_world_frame=False)
    assert planner.plan(100 * NS).status is PlanStatus.PLANNED
    push = -np.array([0.3, -0.2, 1.0, 0.01, -0.02, 0.005])
    answers = {}
    for scale in SCALES:
        planner.set_external_wrench(scale * push, 100 * NS, in_world_frame=True)
        again = planner.reoptimize(100 * NS)
        # 1.34 N of contact force per newton of wrench: beyond the bound from 1e2 N on.
        expected_status = PlanStatus.PLANNED if scale <= 1.0 else PlanStatus.FORCE_INFEASIBLE
        assert again.status is expected_status, scale
        if again.status is PlanStatus.PLANNED:
            assert again.kind is PlanKind.REOPTIMIZE
            best = again.grasps[0]
            assert violation(best.grasp, best.force, -scale * push, 100.0) <= TOLERANCE
            answers[scale] = best.force.objective / scale
    # J scales with the wrench (the bound of 100 N is far above the small ones).
    np.testing.assert_allclose(list(answers.values()), answers[1.0], rtol=OPTIMUM_RTOL)
    record('force_answers', check='planner re-optimization, |w| from 1e-9 to 1e4 N, '
           'max_normal_force 100 N', path='GraspPlanner.reoptimize (interior point)',
           solves=len(SCALES),
           result='the same forces, scaled, up to 1 N; force_infeasible from 1e2 N on (the '
                  'forces would exceed 100 N)')


# ---------------------------------------------------------------------------------------------
# Item 10: the linearized QP with a normal bound


def issue_grasp():
    """Return the four-contact grasp of the report (mu = 0.5899)."""
    points = [(0.074833, -0.046001, 0.037484), (0.040605, 0.047533, 0.072201),
              (-0.044458, -0.083322, 0.014215), (0.012355, -0.002988, 0.094655)]
    normals = [(-0.783551, 0.481666, -0.392486), (-0.425158, -0.497709, -0.755993),
               (0.465505, 0.87244, -0.148838), (-0.129366, 0.031284, -0.991103)]
    return Grasp([Contact(p, n, 0.5899) for p, n in zip(points, normals)],
                 center_of_mass=(0.000243, 0.00678, -0.007929))


ISSUE_WRENCH = np.array([1.3458, 0.978841, -5.437929, 0.173232, 0.29174, -0.157376])


def shrunk(grasp, edges):
    """Return the grasp with friction mu cos(pi / m): its exact cone is inside the pyramid."""
    return Grasp([Contact(c.position, c.normal, c.friction * math.cos(math.pi / edges),
                          c.model, c.torsional_friction, c.tangent) for c in grasp.contacts],
                 grasp.center_of_mass)


def test_the_reported_bounded_case_is_solved():
    grasp = issue_grasp()
    free = optimize_forces_linearized(grasp, ISSUE_WRENCH)
    assert free.ok and float(np.max(free.normal_forces)) == pytest.approx(4.257, abs=1e-3)
    exact = optimize_forces(grasp, ISSUE_WRENCH, 'min_sum_squares')
    upper = optimize_forces(shrunk(grasp, 8), ISSUE_WRENCH, 'min_sum_squares')
    for bound in (4.3, 5.0, 10.0, 100.0):
        bounded = optimize_forces_linearized(grasp, ISSUE_WRENCH, max_normal_force=bound)
        assert bounded.status == 'optimal', bound
        assert violation(grasp, bounded, ISSUE_WRENCH, bound, edges=8) <= TOLERANCE
        # The bound is above the free optimum's normal forces: the same optimum, between the
        # exact cone's and the shrunk cone's.
        assert bounded.objective == pytest.approx(free.objective, rel=1e-6)
        assert exact.objective * (1 - 1e-6) <= bounded.objective <= upper.objective * (1 + 1e-6)
    record('force_answers', check='linearized, the reported 4-contact case, bounds 4.3 to '
           '100 N', path=LINEARIZED, solves=4,
           result=f'optimal (J = {free.objective:.4f} N^2, largest normal force '
                  f'{float(np.max(free.normal_forces)):.3f} N), as unbounded')


def edge_weight_threshold(grasp, wrench, edges):
    """
    Return the smallest bound on f_z with which the pyramid problem is feasible (None if none).

    An LP on nonnegative edge weights (edges of unit normal component, docs/core.md), the
    representation the QP does not use, so this is an independent oracle.
    """
    theta = 2.0 * np.pi * np.arange(edges) / edges
    columns = []
    for contact in grasp.contacts:
        lever = contact.position - grasp.center_of_mass
        local = np.column_stack([contact.friction * np.cos(theta),
                                 contact.friction * np.sin(theta), np.ones(edges)])
        world = local @ contact.rotation.T
        columns.append(np.hstack([world, np.cross(lever, world)]))
    matrix = np.vstack(columns).T                        # (6, k m)
    count = len(grasp.contacts)
    # Variables: the weights and t; minimize t with sum_j weight_ij <= t per contact.
    cost = np.zeros(count * edges + 1)
    cost[-1] = 1.0
    rows = np.zeros((count, count * edges + 1))
    for i in range(count):
        rows[i, i * edges:(i + 1) * edges] = 1.0
        rows[i, -1] = -1.0
    result = linprog(cost, A_ub=rows, b_ub=np.zeros(count),
                     A_eq=np.hstack([matrix, np.zeros((6, 1))]), b_eq=wrench,
                     bounds=[(0.0, None)] * (count * edges + 1), method='highs')
    return float(result.x[-1]) if result.status == 0 else None


def random_four_finger_case(rng):
    """Four hard fingers about 10 cm from the centre, as in the report, and a wrench."""
    contacts = []
    for _ in range(4):
        outward = rng.normal(size=3)
        outward /= np.linalg.norm(outward)
        contacts.append(Contact(0.1 * rng.uniform(0.5, 1.0) * outward,
                                -outward + 0.5 * rng.normal(size=3), rng.uniform(0.3, 1.0)))
    grasp = Grasp(contacts, center_of_mass=rng.normal(scale=0.005, size=3))
    return grasp, rng.normal(size=6) * [2.0, 2.0, 5.0, 0.2, 0.2, 0.2]


def test_bounds_just_above_the_smallest_feasible_one_are_solved_and_below_it_infeasible():
    rng = np.random.default_rng(14)
    tally = Counter()
    solvers = Counter()
    cases = 0
    while cases < 60:
        grasp, wrench = random_four_finger_case(rng)
        threshold = edge_weight_threshold(grasp, wrench, 8)
        if threshold is None:
            continue
        cases += 1
        free = optimize_forces_linearized(grasp, wrench)
        assert free.ok, cases
        above = [threshold * (1 + margin) for margin in (1e-4, 1e-3, 1e-2)]
        above.append(1.001 * max(threshold, float(np.max(free.normal_forces))))
        for bound in above:
            answer = optimize_forces_linearized(grasp, wrench, max_normal_force=bound)
            tally['feasible, ' + answer.status.value] += 1
            solvers[answer.solver] += 1
            assert answer.status == 'optimal', (cases, bound / threshold)
            assert violation(grasp, answer, wrench, bound, edges=8) <= TOLERANCE
            assert answer.objective >= free.objective * (1 - 1e-6)
            # The exact cone contains the pyramid: the SOCP is feasible, and no worse.
            exact = optimize_forces(grasp, wrench, 'min_sum_squares', max_normal_force=bound)
            assert exact.ok and exact.objective <= answer.objective * (1 + 1e-6)
        for bound in (threshold * (1 - 1e-3), threshold * (1 - 1e-2)):
            answer = optimize_forces_linearized(grasp, wrench, max_normal_force=bound)
            tally['infeasible, ' + answer.status.value] += 1
            solvers[answer.solver] += 1
            assert answer.status == 'infeasible', (cases, bound / threshold)
    assert tally['feasible, optimal'] == 4 * cases
    record('force_answers', check=f'linearized, {cases} random 4-finger grasps: bounds 1e-4, '
           '1e-3, 1e-2 above the smallest feasible one (an LP on edge weights) and above the '
           'free optimum; 1e-3 and 1e-2 below it', path=LINEARIZED,
           solves=sum(tally.values()),
           result=f'{tally["feasible, optimal"]} of {4 * cases} feasible optimal (none '
                  f'infeasible), {tally["infeasible, infeasible"]} of {2 * cases} infeasible '
                  f'infeasible; answered by OSQP {solvers["osqp"]}, by Clarabel '
                  f'{solvers["clarabel"]}')


def test_an_answer_exactly_at_the_answer_tolerance_stays_optimal():
    # "Must meet G f = w to ANSWER_TOLERANCE of ||w||" includes the tolerance itself: a
    # residual of exactly 1e-6 ||w|| keeps 'optimal', the next float above it is 'inaccurate'.
    wrench = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    optimizer = forces.ForceOptimizer(tripod(0.8), solver='clarabel')
    solution = optimizer.solve(wrench)
    assert solution.status is forces.SolveStatus.OPTIMAL and solution.residual < 1e-9
    layout = optimizer.problem.layout
    at = dataclasses.replace(solution, residual=ANSWER_TOLERANCE)
    above = dataclasses.replace(solution, residual=math.nextafter(ANSWER_TOLERANCE, 1.0))
    assert _checked(at, layout, None, wrench).status is forces.SolveStatus.OPTIMAL
    assert _checked(above, layout, None, wrench).status is forces.SolveStatus.INACCURATE

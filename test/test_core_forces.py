"""
Grasp force optimization, checked against hand derivations and independent cvxpy models.

The cvxpy oracles build the wrench of each contact from its frame and lever arm directly
(``f_world = R f``, ``tau = d x f_world + tau_n n``), not from the grasp map under test.
"""

import hashlib
import importlib.util
import math
from pathlib import Path
import threading

import cvxpy as cp
from grasp_factories import antipodal_pair, planar_pair, random_grasp, random_rotation, tripod
from grasp_planner.core import _interior_point
from grasp_planner.core import (
    Contact,
    ContactModel,
    forces,
    Grasp,
    InvalidInputError,
    load_force_kernel,
    SolverError,
)
from grasp_planner.core.forces import (
    _clarabel_solution,
    _clarabel_status_map,
    _layout,
    ForceObjective,
    ForceOptimizer,
    ForceSolution,
    ForceSolver,
    optimize_forces,
    optimize_forces_linearized,
    SolveStatus,
)
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

GRAVITY = 9.81
#: Tolerances for checking returned solutions (Clarabel solves to 1e-8).
CONE_TOL = 1e-6
RESIDUAL_TOL = 1e-6
#: ForceOptimizer's interior point optimum against Clarabel's: relative, and absolute for
#: optima near 0 (Clarabel's absolute gap tolerance is 1e-8).
OPTIMUM_RTOL = 1e-6
OPTIMUM_ATOL = 1e-8

HAS_NUMBA = importlib.util.find_spec('numba') is not None
needs_numba = pytest.mark.skipif(not HAS_NUMBA, reason='the interior point kernel needs numba')


@pytest.fixture(scope='module', autouse=True)
def compiled_kernel():
    """Load the interior point kernel first (a cold numba cache compiles it here, once)."""
    if HAS_NUMBA:
        forces._KERNEL.wait()


# ---------------------------------------------------------------------------------------------
# Grasps


def weight(mass):
    """Wrench the contacts must apply to hold `mass` [kg] against gravity along -z."""
    return np.array([0.0, 0.0, mass * GRAVITY, 0.0, 0.0, 0.0])


def box_grasp(model=ContactModel.HARD_FINGER, friction=0.6, torsional_friction=0.0, count=4):
    """Contacts on four side faces and the bottom of a 10 cm box, tangents rotated."""
    faces = [([0.05, 0.01, 0.0], [-1, 0, 0]), ([-0.05, -0.01, 0.02], [1, 0, 0]),
             ([0.0, 0.05, -0.01], [0, -1, 0]), ([0.01, -0.05, 0.0], [0, 1, 0]),
             ([0.0, 0.0, -0.05], [0, 0, 1])]
    contacts = []
    for index, (position, normal) in enumerate(faces[:count]):
        normal = np.asarray(normal, dtype=float)
        base = np.cross(normal, [0.3, 0.5, 0.8])
        angle = 0.7 * index
        tangent = math.cos(angle) * base + math.sin(angle) * np.cross(normal, base)
        contacts.append(Contact(position, normal, friction, model, torsional_friction, tangent))
    return Grasp(contacts, center_of_mass=[0.002, -0.001, 0.003])


def mixed_grasp():
    """Hard, soft and frictionless contacts with different coefficients."""
    return Grasp([
        Contact([0.05, 0.0, 0.0], [-1, 0.1, 0], 0.4, 'hard_finger'),
        Contact([-0.05, 0.01, 0.0], [1, 0, 0.1], 0.7, 'soft_finger', 0.01),
        Contact([0.0, 0.05, 0.01], [0, -1, 0], 0.0, 'frictionless'),
        Contact([0.0, -0.05, 0.0], [0, 1, 0], 0.5, 'soft_finger', 0.005),
    ], center_of_mass=[0.0, 0.0, 0.01])


def planar_triangle(friction=0.4):
    """Three planar frictional contacts around the origin."""
    angles = np.array([0.1, 2.2, 4.3])
    return Grasp([Contact(0.1 * np.array([math.cos(a), math.sin(a)]),
                          [-math.cos(a), -math.sin(a)], friction) for a in angles],
                 center_of_mass=[0.01, 0.0])


ORACLE_GRASPS = {
    'tripod_hard': lambda: tripod(0.5),
    'box_hard': lambda: box_grasp(),
    'box_soft': lambda: box_grasp(ContactModel.SOFT_FINGER, 0.5, 0.01, count=5),
    'mixed': mixed_grasp,
    'planar': planar_triangle,
}


def random_wrenches(grasp, count, seed, scale=5.0):
    """Random wrenches with forces of `scale` [N] and torques of lever-arm size."""
    rng = np.random.default_rng(seed)
    if grasp.wrench_dim == 3:
        return rng.normal(size=(count, 3)) * [scale, scale, 0.05 * scale]
    return rng.normal(size=(count, 6)) * np.repeat([scale, 0.05 * scale], 3)


# ---------------------------------------------------------------------------------------------
# Independent checks


def assert_valid_solution(grasp, solution, wrench, max_normal_force=None):
    """Check that an optimal solution satisfies every constraint of problem 5.5."""
    assert solution.status == 'optimal' and solution.ok
    k = grasp.num_contacts
    for array in (solution.forces, solution.world_forces, solution.world_torsion):
        assert array.shape == (k, 3) and np.all(np.isfinite(array))
    assert solution.torsion.shape == (k,)
    scale = max(1.0, float(np.max(np.abs(solution.forces))))
    wrench_world = np.zeros(grasp.wrench_dim)
    for i, contact in enumerate(grasp.contacts):
        fx, fy, fz = solution.forces[i]
        tau = solution.torsion[i]
        lever = contact.position - grasp.center_of_mass
        assert fz >= -CONE_TOL * scale
        if contact.model is ContactModel.FRICTIONLESS:
            assert fx == 0.0 and fy == 0.0
        else:
            assert math.hypot(fx, fy) <= contact.friction * fz + CONE_TOL * scale
        if contact.model is ContactModel.SOFT_FINGER:
            assert abs(tau) <= contact.torsional_friction * fz + CONE_TOL * scale
        else:
            assert tau == 0.0
        if max_normal_force is not None:
            assert fz <= max_normal_force * (1.0 + CONE_TOL)
        if grasp.dim == 2:
            assert fy == 0.0
            world = fx * contact.rotation[:, 0] + fz * contact.rotation[:, 1]
            np.testing.assert_allclose(solution.world_forces[i], [*world, 0.0], atol=1e-12)
            torque = lever[0] * world[1] - lever[1] * world[0]
            wrench_world += [world[0], world[1], torque]
        else:
            world = contact.rotation @ solution.forces[i]
            np.testing.assert_allclose(solution.world_forces[i], world, atol=1e-12 * scale)
            np.testing.assert_allclose(solution.world_torsion[i], tau * contact.normal,
                                       atol=1e-15)
            wrench_world += np.concatenate([world, np.cross(lever, world) + tau * contact.normal])
    residual = float(np.linalg.norm(wrench_world - wrench))
    assert residual <= RESIDUAL_TOL * max(1.0, float(np.linalg.norm(wrench)))
    assert solution.residual == pytest.approx(residual, abs=1e-9)
    norms = np.linalg.norm(solution.forces, axis=1)
    assert solution.max_contact_force == pytest.approx(float(norms.max()))


def assert_zero_solution(solution, grasp, wrench, status):
    """Check that a failed solve carries its status and finite zeros, never NaN."""
    assert solution.status == status and not solution.ok
    for array in (solution.forces, solution.torsion, solution.world_forces,
                  solution.world_torsion):
        assert np.all(array == 0.0)
    assert solution.forces.shape == (grasp.num_contacts, 3)
    assert solution.objective == 0.0
    assert solution.residual == pytest.approx(float(np.linalg.norm(wrench)))
    assert solution.max_contact_force == 0.0
    assert math.isfinite(solution.solve_time)


class CvxpyModel:
    """Problem 5.5 written in cvxpy from contact frames and lever arms (the oracle)."""

    def __init__(self, grasp, max_normal_force=None, force_bound=None, friction_scale=1.0):
        self.grasp = grasp
        self.forces = []
        self.constraints = []
        self.wrench = cp.Parameter(grasp.wrench_dim)
        total = 0
        for contact in grasp.contacts:
            lever = contact.position - grasp.center_of_mass
            mu = contact.friction * friction_scale
            if contact.dim == 2:
                f = cp.Variable(2)   # [f_t, f_n]
                world = contact.rotation @ f
                torque = lever[0] * world[1] - lever[1] * world[0]
                total = total + cp.hstack([world, cp.reshape(torque, (1,), order='C')])
                normal = f[1]
                if contact.model is ContactModel.FRICTIONLESS:
                    self.constraints.append(f[0] == 0)
                else:
                    self.constraints.append(cp.abs(f[0]) <= mu * normal)
            else:
                f = cp.Variable(3)
                normal = f[2]
                if contact.model is ContactModel.FRICTIONLESS:
                    self.constraints += [f[0] == 0, f[1] == 0]
                else:
                    self.constraints.append(cp.norm(f[:2]) <= mu * normal)
                world = contact.rotation @ f
                torque = skew(lever) @ world
                if contact.model is ContactModel.SOFT_FINGER:
                    tau = cp.Variable()
                    self.constraints.append(cp.abs(tau) <= contact.torsional_friction * normal)
                    torque = torque + tau * contact.normal
                total = total + cp.hstack([world, torque])
            self.constraints.append(normal >= 0)
            if max_normal_force is not None:
                self.constraints.append(normal <= max_normal_force)
            if force_bound is not None:
                self.constraints.append(cp.norm(f) <= force_bound)
            self.forces.append(f)
        self.constraints.append(total == self.wrench)

    def solve(self, wrench, objective):
        """Solve with the given objective; return (status, value)."""
        self.wrench.value = np.asarray(wrench, dtype=float)
        if objective == 'min_max_force':
            cost = cp.max(cp.hstack([cp.norm(f) for f in self.forces]))
        elif objective == 'min_sum_squares':
            cost = cp.sum([cp.sum_squares(f) for f in self.forces])
        else:
            cost = cp.Constant(0.0)
        problem = cp.Problem(cp.Minimize(cost), self.constraints)
        problem.solve(solver=cp.CLARABEL)
        return problem.status, problem.value

    def feasible(self, wrench):
        """Return whether some admissible forces apply the wrench."""
        status, _ = self.solve(wrench, 'feasibility')
        return status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def skew(vector):
    """Cross-product matrix of a 3-vector."""
    x, y, z = vector
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def bisect_min_max_force(grasp, wrench, upper, tolerance=1e-7):
    """
    Find the smallest F with admissible forces, ||f_i|| <= F and G f = w, by bisection.

    Each step asks cvxpy for the smallest ||G f - w|| over admissible forces with
    ||f_i|| <= F: always feasible (f = 0) and zero exactly when F is large enough, which is
    better posed than a pure feasibility problem at the threshold.
    """
    bound = cp.Parameter(nonneg=True)
    model = CvxpyModel(grasp, force_bound=bound)
    model.wrench.value = np.asarray(wrench, dtype=float)
    equation = model.constraints.pop()
    gap = equation.args[0] - equation.args[1]
    problem = cp.Problem(cp.Minimize(cp.norm(gap)), model.constraints)
    low, high = 0.0, upper
    while high - low > tolerance * high:
        bound.value = 0.5 * (low + high)
        problem.solve(solver=cp.CLARABEL)
        assert problem.status == cp.OPTIMAL
        if problem.value <= 1e-7 * max(1.0, float(np.linalg.norm(wrench))):
            high = bound.value
        else:
            low = bound.value
    return high


# ---------------------------------------------------------------------------------------------
# Hand-derived cases


@pytest.mark.parametrize('friction', [0.3, 0.5, 1.2])
def test_antipodal_pair_holding_weight_matches_hand_derivation(friction):
    # Two fingers squeeze along x; each carries m g / 2 upward by friction, so f_z >= m g / (2 mu)
    # and the smallest largest force is (m g / 2) sqrt(1 + 1 / mu^2).
    mass = 0.8
    grasp = antipodal_pair(friction)
    wrench = weight(mass)
    solution = optimize_forces(grasp, wrench)
    assert_valid_solution(grasp, solution, wrench)
    half = mass * GRAVITY / 2.0
    assert solution.objective == pytest.approx(half * math.sqrt(1.0 + friction ** -2), rel=1e-6)
    # The optimum is unique: equal normal forces, each finger carrying half the weight.
    np.testing.assert_allclose(solution.world_forces,
                               [[-half / friction, 0.0, half], [half / friction, 0.0, half]],
                               atol=1e-5)
    np.testing.assert_allclose(solution.normal_forces, [half / friction] * 2, rtol=1e-6)


def test_tripod_holding_weight_matches_hand_derivation():
    # By symmetry and convexity each of the three contacts carries m g / 3 along its t1 = z.
    mu, mass = 0.4, 1.5
    grasp = tripod(mu)
    solution = optimize_forces(grasp, weight(mass))
    assert_valid_solution(grasp, solution, weight(mass))
    third = mass * GRAVITY / 3.0
    assert solution.objective == pytest.approx(third * math.sqrt(1.0 + mu ** -2), rel=1e-6)
    np.testing.assert_allclose(solution.forces, [[third, 0.0, third / mu]] * 3, atol=1e-5)


def test_sum_of_squares_for_weight_matches_hand_derivation():
    mu, mass = 0.5, 1.0
    solution = optimize_forces(antipodal_pair(mu), weight(mass), 'min_sum_squares')
    half = mass * GRAVITY / 2.0
    assert solution.objective == pytest.approx(2.0 * half ** 2 * (1.0 + mu ** -2), rel=1e-6)


def test_soft_pair_resists_torque_about_its_axis_by_torsion_only():
    # Lever arms lie on the x axis, so only torsion gives a torque about x:
    # tau_x = tau_2 - tau_1 with |tau_i| <= gamma f_z, hence f_z >= tau_x / (2 gamma).
    gamma, torque = 0.01, 0.03
    wrench = np.array([0.0, 0.0, 0.0, torque, 0.0, 0.0])
    grasp = antipodal_pair(0.5, model='soft_finger', torsional_friction=gamma)
    solution = optimize_forces(grasp, wrench)
    assert_valid_solution(grasp, solution, wrench)
    assert solution.objective == pytest.approx(torque / (2.0 * gamma), rel=1e-6)
    np.testing.assert_allclose(solution.torsion, [-torque / 2.0, torque / 2.0], atol=1e-7)
    hard = optimize_forces(antipodal_pair(0.5), wrench)
    assert_zero_solution(hard, antipodal_pair(0.5), wrench, 'infeasible')


@pytest.mark.parametrize('objective', ['min_max_force', 'min_sum_squares', 'feasibility'])
def test_frictionless_pair_cannot_hold_weight(objective):
    grasp = antipodal_pair(model='frictionless')
    solution = optimize_forces(grasp, weight(1.0), objective)
    assert_zero_solution(solution, grasp, weight(1.0), SolveStatus.INFEASIBLE)
    assert solution.status == 'infeasible'
    again = ForceOptimizer(grasp, objective).solve(weight(1.0))
    assert_zero_solution(again, grasp, weight(1.0), 'infeasible')


def test_max_normal_force_limits_the_grasp():
    mu, mass = 0.5, 1.0
    needed = mass * GRAVITY / (2.0 * mu)
    grasp = antipodal_pair(mu)
    low = optimize_forces(grasp, weight(mass), max_normal_force=0.99 * needed)
    assert_zero_solution(low, grasp, weight(mass), 'infeasible')
    high = optimize_forces(grasp, weight(mass), 'feasibility', max_normal_force=1.01 * needed)
    assert_valid_solution(grasp, high, weight(mass), 1.01 * needed)


def test_a_bound_changes_the_sum_of_squares_optimum_as_derived():
    # Unbounded, the tripod squeezes just enough; a bound below that is infeasible, above it
    # is inactive and leaves the optimum unchanged.
    grasp = tripod(0.4)
    free = optimize_forces(grasp, weight(1.0), 'min_sum_squares')
    top = float(free.normal_forces.max())
    bounded = optimize_forces(grasp, weight(1.0), 'min_sum_squares', max_normal_force=2 * top)
    assert bounded.objective == pytest.approx(free.objective, rel=1e-7)
    assert optimize_forces(grasp, weight(1.0), max_normal_force=0.9 * top).status == 'infeasible'


def test_zero_wrench_needs_no_force():
    for objective in ForceObjective:
        solution = optimize_forces(tripod(0.5), np.zeros(6), objective)
        assert_valid_solution(tripod(0.5), solution, np.zeros(6))
    # Clarabel's absolute gap tolerance of 1e-8 applies to J: N for the largest force, N^2 for
    # the sum of squares (any squeeze is feasible, so 'feasibility' may return one).
    assert optimize_forces(tripod(0.5), np.zeros(6)).objective < 1e-7
    assert optimize_forces(tripod(0.5), np.zeros(6), 'min_sum_squares').objective < 1e-7


@pytest.mark.parametrize('friction', [0.25, 0.8])
def test_planar_pair_holding_weight(friction):
    # planar_pair squeezes along x at +-1 m; gravity along -y.
    mass = 2.0
    grasp = planar_pair(friction)
    wrench = np.array([0.0, mass * GRAVITY, 0.0])
    solution = optimize_forces(grasp, wrench)
    assert_valid_solution(grasp, solution, wrench)
    half = mass * GRAVITY / 2.0
    assert solution.objective == pytest.approx(half * math.sqrt(1.0 + friction ** -2), rel=1e-6)
    np.testing.assert_allclose(solution.world_forces,
                               [[-half / friction, half, 0.0], [half / friction, half, 0.0]],
                               atol=1e-5)
    assert np.all(solution.forces[:, 1] == 0.0)


def test_planar_pair_torque_needs_opposite_tangential_forces():
    # tz = -(f_t1 + f_t2) with lever arms of 1 m and y balance f_t1 = f_t2, so each
    # f_t = -tz / 2 and f_n >= |tz| / (2 mu).
    mu, torque = 0.5, 3.0
    grasp = planar_pair(mu)
    wrench = np.array([0.0, 0.0, torque])
    solution = optimize_forces(grasp, wrench)
    assert_valid_solution(grasp, solution, wrench)
    assert solution.objective == pytest.approx(torque / 2.0 * math.sqrt(1 + mu ** -2), rel=1e-6)
    np.testing.assert_allclose(solution.forces[:, 0], [-torque / 2.0] * 2, atol=1e-6)


def test_planar_frictionless_pair_only_squeezes():
    grasp = Grasp([Contact([1.0, 0.0], [-1.0, 0.0], model='frictionless'),
                   Contact([-1.0, 0.0], [1.0, 0.0], model='frictionless')])
    assert_zero_solution(optimize_forces(grasp, [0.0, 1.0, 0.0]), grasp, [0.0, 1.0, 0.0],
                         'infeasible')
    squeeze = optimize_forces(grasp, np.zeros(3), 'feasibility')
    assert_valid_solution(grasp, squeeze, np.zeros(3))


def test_zero_friction_hard_finger_equals_frictionless():
    wrench = np.array([0.3, -0.2, 0.1, 0.0, 0.0, 0.0])
    faces = [([0.05, 0, 0], [-1, 0, 0]), ([-0.05, 0, 0], [1, 0, 0]), ([0, 0.05, 0], [0, -1, 0]),
             ([0, -0.05, 0], [0, 1, 0]), ([0, 0, 0.05], [0, 0, -1]), ([0, 0, -0.05], [0, 0, 1])]
    hard = Grasp([Contact(p, n, 0.0, 'hard_finger') for p, n in faces])
    frictionless = Grasp([Contact(p, n, 0.0, 'frictionless') for p, n in faces])
    for objective in ('min_max_force', 'min_sum_squares'):
        a = optimize_forces(hard, wrench, objective)
        b = optimize_forces(frictionless, wrench, objective)
        assert_valid_solution(hard, a, wrench)
        assert a.objective == pytest.approx(b.objective, rel=1e-6)
        np.testing.assert_allclose(a.forces[:, :2], 0.0, atol=1e-9)
    # The sum of squares has unique forces (the largest force alone leaves the others free).
    np.testing.assert_allclose(a.world_forces, b.world_forces, atol=1e-6)


def test_zero_torsional_friction_soft_finger_equals_hard_finger():
    wrench = random_wrenches(box_grasp(), 1, seed=3)[0]
    soft = optimize_forces(box_grasp(ContactModel.SOFT_FINGER), wrench, 'min_sum_squares')
    hard = optimize_forces(box_grasp(), wrench, 'min_sum_squares')
    assert_valid_solution(box_grasp(), hard, wrench)
    np.testing.assert_allclose(soft.torsion, 0.0, atol=1e-9)
    assert soft.objective == pytest.approx(hard.objective, rel=1e-6)


def test_optimum_is_invariant_under_rigid_motion_of_the_object_frame():
    rng = np.random.default_rng(11)
    grasp = mixed_grasp()
    wrench = random_wrenches(grasp, 1, seed=5, scale=1.0)[0]
    rotation = random_rotation(rng)
    moved = grasp.moved(rotation, [0.3, -0.2, 0.5])
    turned = np.concatenate([rotation @ wrench[:3], rotation @ wrench[3:]])
    for objective in ('min_max_force', 'min_sum_squares'):
        before = optimize_forces(grasp, wrench, objective)
        after = optimize_forces(moved, turned, objective)
        assert_valid_solution(moved, after, turned)
        assert after.objective == pytest.approx(before.objective, rel=1e-6)


# ---------------------------------------------------------------------------------------------
# Independent oracles


@pytest.mark.parametrize('name', sorted(ORACLE_GRASPS))
def test_sum_of_squares_matches_cvxpy(name):
    grasp = ORACLE_GRASPS[name]()
    model = CvxpyModel(grasp, max_normal_force=40.0)
    optimizer = ForceOptimizer(grasp, 'min_sum_squares', max_normal_force=40.0)
    for wrench in random_wrenches(grasp, 4, seed=1):
        status, value = model.solve(wrench, 'min_sum_squares')
        solution = optimizer.solve(wrench)
        if status == cp.INFEASIBLE:
            assert solution.status == 'infeasible'
            continue
        assert status == cp.OPTIMAL
        assert_valid_solution(grasp, solution, wrench, 40.0)
        assert solution.objective == pytest.approx(value, rel=1e-6, abs=1e-9)
        # The sum of squares is strictly convex in the forces: the forces are unique too, but
        # a gap tolerance eps on J fixes them only to about sqrt(eps J).
        expected = np.array([f.value if f.size == 3 else [f.value[0], 0.0, f.value[1]]
                             for f in model.forces])
        np.testing.assert_allclose(solution.forces, expected, atol=1e-3)


@pytest.mark.parametrize('name', ['tripod_hard', 'box_soft', 'mixed', 'planar'])
def test_min_max_force_matches_bisection_on_cvxpy_feasibility(name):
    grasp = ORACLE_GRASPS[name]()
    model = CvxpyModel(grasp)
    wrench = random_wrenches(grasp, 1, seed=7)[0]
    status, squares = model.solve(wrench, 'min_sum_squares')
    assert status == cp.OPTIMAL
    # A feasible point bounds the optimum: its largest force is at most sqrt(sum of squares).
    expected = bisect_min_max_force(grasp, wrench, upper=math.sqrt(squares) * 1.001)
    solution = optimize_forces(grasp, wrench)
    assert_valid_solution(grasp, solution, wrench)
    assert solution.objective == pytest.approx(expected, rel=1e-6)


def test_min_max_force_satisfies_kkt_with_an_independent_dual():
    # Hard fingers: min s s.t. G f = w, (mu f_z, f_x, f_y) in Q3, (s, f_i) in Q4. Its dual is
    # max w'y s.t. sum_i v_i0 = 1, G_i'y + (u_i1, u_i2, mu u_i0) + v_i[1:] = 0, u_i in Q3,
    # v_i in Q4 (written in cvxpy here). Equal optimal values and complementary slackness with
    # our primal certify that the returned forces are optimal.
    grasp = box_grasp(friction=0.5)
    wrench = random_wrenches(grasp, 1, seed=2)[0]
    solution = optimize_forces(grasp, wrench)
    assert_valid_solution(grasp, solution, wrench)
    y = cp.Variable(6)
    u = [cp.Variable(3) for _ in grasp.contacts]
    v = [cp.Variable(4) for _ in grasp.contacts]
    constraints = [cp.sum([vi[0] for vi in v]) == 1]
    for contact, ui, vi in zip(grasp.contacts, u, v):
        lever = contact.position - grasp.center_of_mass
        basis = np.vstack([contact.rotation, skew(lever) @ contact.rotation])   # G_i
        constraints += [basis.T @ y + cp.hstack([ui[1], ui[2], contact.friction * ui[0]])
                        + vi[1:] == 0,
                        cp.SOC(ui[0], ui[1:]), cp.SOC(vi[0], vi[1:])]
    dual = cp.Problem(cp.Maximize(wrench @ y), constraints)
    dual.solve(solver=cp.CLARABEL)
    assert dual.status == cp.OPTIMAL
    assert solution.objective == pytest.approx(dual.value, rel=1e-6)
    s = solution.objective
    for contact, f, ui, vi in zip(grasp.contacts, solution.forces, u, v):
        friction_slack = np.array([contact.friction * f[2], f[0], f[1]])
        epigraph_slack = np.concatenate([[s], f])
        assert abs(ui.value @ friction_slack) <= 1e-6 * s * (1.0 + np.linalg.norm(ui.value))
        assert abs(vi.value @ epigraph_slack) <= 1e-6 * s
        # Dual feasibility (self-dual cones), checked on the returned dual point.
        assert ui.value[0] >= np.linalg.norm(ui.value[1:]) - 1e-7
        assert vi.value[0] >= np.linalg.norm(vi.value[1:]) - 1e-7


def test_feasibility_agrees_with_cvxpy():
    grasp = mixed_grasp()
    model = CvxpyModel(grasp, max_normal_force=20.0)
    optimizer = ForceOptimizer(grasp, 'feasibility', max_normal_force=20.0)
    outcomes = set()
    scales = np.geomspace(0.5, 50.0, 12)[:, np.newaxis]
    for wrench in random_wrenches(grasp, 12, seed=4, scale=1.0) * scales:
        solution = optimizer.solve(wrench)
        assert solution.ok == model.feasible(wrench)
        if solution.ok:
            assert_valid_solution(grasp, solution, wrench, 20.0)
            assert solution.objective == 0.0
        outcomes.add(solution.status)
    assert outcomes == {SolveStatus.OPTIMAL, SolveStatus.INFEASIBLE}


# ---------------------------------------------------------------------------------------------
# ForceOptimizer


@pytest.mark.parametrize('solver', ['clarabel', pytest.param('interior_point', marks=needs_numba)])
@pytest.mark.parametrize('objective', list(ForceObjective))
@pytest.mark.parametrize('name', ['box_soft', 'mixed', 'planar'])
def test_optimizer_equals_optimize_forces_and_does_not_drift(name, objective, solver):
    grasp = ORACLE_GRASPS[name]()
    optimizer = ForceOptimizer(grasp, objective, max_normal_force=30.0, solver=solver)
    assert optimizer.grasp is grasp and optimizer.objective is objective
    assert optimizer.max_normal_force == 30.0 and optimizer.solver == solver
    wrenches = random_wrenches(grasp, 15, seed=9, scale=8.0)
    first = [optimizer.solve(w) for w in wrenches]
    assert {s.status for s in first} >= {SolveStatus.OPTIMAL}
    for wrench, solution in zip(wrenches, first):
        expected = optimize_forces(grasp, wrench, objective.value, 30.0)
        assert solution.status == expected.status
        if solver == 'clarabel':
            # The same solver on the same data: bit for bit.
            assert solution.solver == 'clarabel'
            np.testing.assert_allclose(solution.forces, expected.forces, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(solution.torsion, expected.torsion, rtol=1e-9,
                                       atol=1e-9)
            assert solution.objective == pytest.approx(expected.objective, rel=1e-9, abs=1e-12)
        else:
            # Another method: the same optimum (the min-max forces need not be unique).
            assert solution.objective == pytest.approx(expected.objective, rel=OPTIMUM_RTOL,
                                                       abs=OPTIMUM_ATOL)
        if solution.ok:
            assert_valid_solution(grasp, solution, wrench, 30.0)
    again = [optimizer.solve(w) for w in wrenches[::-1]][::-1]
    for a, b in zip(first, again):
        assert a.status == b.status
        np.testing.assert_array_equal(a.forces, b.forces)
    assert optimizer.fallback_count == 0


def random_instance(rng):
    """
    Return a random (grasp, wrench, objective, max_normal_force) of every kind.

    2 to 5 contacts on a 5 cm sphere or circle (a fifth planar), inward normals tilted at
    random, any contact model, friction mostly 0.1 to 1.5 but also 0 and below 0.1, torsional
    friction to 0.02; wrenches of forces to about 15 N (and zero); bounds of 2 to 40 N or none.
    About half the instances are infeasible.
    """
    planar = rng.random() < 0.2
    contacts = []
    for _ in range(int(rng.integers(2, 6))):
        if planar:
            angle = rng.uniform(0.0, 2.0 * math.pi)
            outward = np.array([math.cos(angle), math.sin(angle)])
            contacts.append(Contact(0.05 * outward, -outward + 0.3 * rng.normal(size=2),
                                    float(rng.uniform(0.0, 1.2)),
                                    str(rng.choice(['frictionless', 'hard_finger']))))
            continue
        outward = rng.normal(size=3)
        outward /= np.linalg.norm(outward)
        model = str(rng.choice(['frictionless', 'hard_finger', 'soft_finger'],
                               p=[0.15, 0.55, 0.3]))
        friction = float(rng.choice([0.0, rng.uniform(0.01, 0.1), rng.uniform(0.1, 1.5)],
                                    p=[0.05, 0.1, 0.85]))
        contacts.append(Contact(0.05 * outward, -outward + 0.3 * rng.normal(size=3), friction,
                                model, float(rng.uniform(0.0, 0.02))))
    grasp = Grasp(contacts, center_of_mass=rng.normal(size=2 if planar else 3) * 0.01)
    size = float(rng.choice([0.0, 0.1, 1.0, 3.0], p=[0.05, 0.2, 0.5, 0.25]))
    wrench = random_wrenches(grasp, 1, int(rng.integers(2 ** 31)), scale=5.0 * size)[0]
    objective = str(rng.choice([o.value for o in ForceObjective]))
    bound = None if rng.random() < 0.5 else float(rng.uniform(2.0, 40.0))
    return grasp, wrench, objective, bound


@needs_numba
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_interior_point_matches_clarabel_on_random_instances(seed):
    # The fast path against the one-shot Clarabel SOCP: the same status, the same optimum
    # to 1e-6, every solution feasible, and nearly all answered without Clarabel.
    rng = np.random.default_rng(seed)
    answered = 0
    statuses = set()
    count = 150
    for _ in range(count):
        grasp, wrench, objective, bound = random_instance(rng)
        optimizer = ForceOptimizer(grasp, objective, bound, solver='interior_point')
        fast = optimizer.solve(wrench)
        exact = optimize_forces(grasp, wrench, objective, bound)
        answered += fast.solver == 'interior_point'
        assert optimizer.fallback_count == (fast.solver == 'clarabel')
        statuses.add(fast.status)
        if exact.status == 'numerical_error':
            # Clarabel gives up on some wrenches outside the range of a degenerate grasp map;
            # cvxpy agrees that they are infeasible.
            assert fast.status == 'infeasible'
            assert not CvxpyModel(grasp, max_normal_force=bound).feasible(wrench)
            continue
        assert fast.status == exact.status
        if fast.ok:
            assert_valid_solution(grasp, fast, wrench, bound)
            assert fast.objective == pytest.approx(exact.objective, rel=OPTIMUM_RTOL,
                                                   abs=OPTIMUM_ATOL)
        else:
            assert_zero_solution(fast, grasp, wrench, 'infeasible')
    assert statuses == {SolveStatus.OPTIMAL, SolveStatus.INFEASIBLE}
    assert answered >= 0.97 * count


@needs_numba
def test_interior_point_certifies_infeasibility_itself():
    # A frictionless pair cannot carry a weight (the wrench is outside the range of G), a bound
    # below the needed squeeze leaves a feasible-looking but empty set (a Farkas certificate),
    # and a hard pair cannot twist about its axis (rank-deficient G).
    mu, mass = 0.5, 1.0
    needed = mass * GRAVITY / (2.0 * mu)
    cases = [
        (antipodal_pair(model='frictionless'), weight(mass), None),
        (antipodal_pair(mu), weight(mass), 0.99 * needed),
        (tripod(0.3), weight(mass), 1.0),
        (antipodal_pair(mu), [0.0, 0.0, 0.0, 0.03, 0.0, 0.0], None),
    ]
    for grasp, wrench, bound in cases:
        for objective in ForceObjective:
            optimizer = ForceOptimizer(grasp, objective, bound, solver='interior_point')
            solution = optimizer.solve(wrench)
            assert_zero_solution(solution, grasp, wrench, 'infeasible')
            assert solution.solver == 'interior_point' and optimizer.fallback_count == 0
            assert optimize_forces(grasp, wrench, objective, bound).status == 'infeasible'
    # Just above the needed squeeze, feasible again.
    feasible = ForceOptimizer(antipodal_pair(mu), max_normal_force=1.01 * needed,
                              solver='interior_point').solve(weight(mass))
    assert_valid_solution(antipodal_pair(mu), feasible, weight(mass), 1.01 * needed)
    assert feasible.objective == pytest.approx(mass * GRAVITY / 2 * math.sqrt(1 + mu ** -2),
                                               rel=1e-6)


@needs_numba
def test_undecided_solves_fall_back_to_clarabel(monkeypatch):
    # With one iteration allowed the interior point method cannot decide: Clarabel answers,
    # and the optimizer counts it.
    monkeypatch.setattr(_interior_point, 'INTERIOR_POINT_MAX_ITERATIONS', 1)
    grasp = box_grasp()
    optimizer = ForceOptimizer(grasp, solver='interior_point')
    wrenches = random_wrenches(grasp, 3, seed=12)
    for count, wrench in enumerate(wrenches, start=1):
        solution = optimizer.solve(wrench)
        expected = optimize_forces(grasp, wrench)
        assert solution.solver == 'clarabel' and optimizer.fallback_count == count
        np.testing.assert_array_equal(solution.forces, expected.forces)
        assert_valid_solution(grasp, solution, wrench)


@needs_numba
def test_determined_forces_need_no_iterations():
    # Three planar frictionless contacts and the feasibility objective: G is square and
    # invertible, so G f = w fixes the forces and the answer is a check of f_n >= 0.
    grasp = Grasp([Contact([1.0, 0.0], [-1.0, 0.3], model='frictionless'),
                   Contact([-1.0, 0.0], [1.0, 0.3], model='frictionless'),
                   Contact([0.0, -1.0], [0.2, 1.0], model='frictionless')])
    matrix = np.column_stack([[*c.normal, c.position[0] * c.normal[1] - c.position[1] *
                               c.normal[0]] for c in grasp.contacts])
    optimizer = ForceOptimizer(grasp, 'feasibility', solver='interior_point')
    wrench = matrix @ [1.0, 2.0, 3.0]
    solution = optimizer.solve(wrench)
    assert_valid_solution(grasp, solution, wrench)
    assert solution.solver == 'interior_point' and solution.iterations == 0
    np.testing.assert_allclose(solution.normal_forces, [1.0, 2.0, 3.0], rtol=1e-12)
    pulled = matrix @ [1.0, -1.0, 3.0]
    assert_zero_solution(optimizer.solve(pulled), grasp, pulled, 'infeasible')
    assert optimize_forces(grasp, pulled, 'feasibility').status == 'infeasible'


@needs_numba
def test_auto_uses_the_interior_point_kernel_once_compiled():
    grasp = tripod(0.5)
    solution = ForceOptimizer(grasp, solver='auto').solve(weight(1.0))
    assert solution.solver == 'interior_point' and solution.iterations > 0
    assert ForceOptimizer(grasp, solver=ForceSolver.AUTO).solver is ForceSolver.AUTO
    # The default is the interior point method; the one-shot functions keep their solvers.
    assert ForceOptimizer(grasp).solver is ForceSolver.INTERIOR_POINT
    assert ForceOptimizer(grasp).solve(weight(1.0)).solver == 'interior_point'
    assert ForceOptimizer(grasp, solver='clarabel').solve(weight(1.0)).solver == 'clarabel'
    assert optimize_forces(grasp, weight(1.0)).solver == 'clarabel'
    assert optimize_forces_linearized(grasp, weight(1.0)).solver == 'osqp'


@needs_numba
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_the_default_optimizer_matches_the_clarabel_reference(seed):
    # ForceOptimizer(grasp) is the interior point method: the same answers as asking for it,
    # and against optimize_forces (Clarabel) the same status and the same optimum to 1e-6
    # relative on random grasps of every contact model.
    rng = np.random.default_rng(seed)
    answered = compared = 0
    for model in ContactModel:
        for num_contacts in (3, 4, 5):
            grasp = random_grasp(rng, num_contacts, model=model, friction=0.6,
                                 torsional_friction=0.01, tilt=0.4)
            bound = None if num_contacts == 4 else 25.0
            for objective in ForceObjective:
                default = ForceOptimizer(grasp, objective, bound)
                assert default.solver is ForceSolver.INTERIOR_POINT
                explicit = ForceOptimizer(grasp, objective, bound, solver='interior_point')
                for wrench in random_wrenches(grasp, 3, seed=int(rng.integers(2 ** 31))):
                    solution = default.solve(wrench)
                    exact = optimize_forces(grasp, wrench, objective, bound)
                    np.testing.assert_array_equal(solution.forces, explicit.solve(wrench).forces)
                    answered += solution.solver == 'interior_point'
                    assert solution.status == exact.status
                    if solution.ok:
                        compared += 1
                        assert_valid_solution(grasp, solution, wrench, bound)
                        assert solution.objective == pytest.approx(
                            exact.objective, rel=OPTIMUM_RTOL, abs=OPTIMUM_ATOL)
                    else:
                        assert_zero_solution(solution, grasp, wrench, exact.status)
                assert default.fallback_count == explicit.fallback_count
    total = len(ContactModel) * 3 * len(ForceObjective) * 3
    assert compared >= total // 4
    assert answered >= 0.97 * total


@needs_numba
def test_resolve_solver_maps_only_auto_to_the_loaded_kernel():
    # Once the kernel is loaded 'auto' means the interior point method; an explicit choice is
    # itself whatever the kernel's state (the planner's cache key records this answer).
    load_force_kernel()
    assert forces.resolve_solver('auto') is ForceSolver.INTERIOR_POINT
    for solver in ForceSolver:
        if solver is not ForceSolver.AUTO:
            assert forces.resolve_solver(solver) is solver
            assert forces.resolve_solver(solver.value) is solver


@needs_numba
def test_load_force_kernel_loads_the_kernel_for_every_later_optimizer():
    waited = load_force_kernel()
    assert isinstance(waited, float) and waited >= 0.0
    assert forces._KERNEL.get() is not None
    assert isinstance(load_force_kernel(timeout=0.0), float)
    solution = ForceOptimizer(tripod(0.5), solver='auto').solve(weight(1.0))
    assert solution.solver == 'interior_point'


@needs_numba
def test_the_kernel_is_cached_only_while_its_cone_operations_are_the_recorded_file(monkeypatch):
    from grasp_planner.core import _socp_cones, _socp_ipm

    # numba checks a cached kernel against _socp_ipm.py alone: an edit of _socp_cones.py has
    # to update CONES_SHA256 (and so _socp_ipm.py), or its cache would hold stale code.
    file_hash = hashlib.sha256(Path(_socp_cones.__file__).read_bytes()).hexdigest()
    assert _socp_ipm.CONES_SHA256 == file_hash
    assert _socp_ipm._JIT['cache'] is True
    monkeypatch.setattr(_socp_ipm, 'CONES_SHA256', '0' * 64)
    assert not _socp_ipm._cones_recorded()


def test_a_solution_built_without_init_equals_the_dataclass_built_one():
    from grasp_planner.core._force_problem import _built_solution, _SOLUTION_FIELDS

    # The interior point backend fills ForceSolution's dictionary by keyword: every field
    # once, nothing else, the values where the constructor puts them.
    values = (SolveStatus.OPTIMAL, np.ones((2, 3)), np.zeros(2), np.full((2, 3), 2.0),
              np.full((2, 3), 3.0), 1.5, 1e-9, 7, 2e-5, 'interior_point')
    built = _built_solution(*values)
    expected = ForceSolution(*values)
    assert type(built) is ForceSolution
    assert tuple(vars(built)) == _SOLUTION_FIELDS
    for name in _SOLUTION_FIELDS:
        assert getattr(built, name) is getattr(expected, name)
    assert built.ok and built.max_contact_force == expected.max_contact_force


def test_load_force_kernel_reports_an_unavailable_kernel(monkeypatch):
    kernel = forces._InteriorPointKernel()

    def fail():
        kernel._error = ImportError("No module named 'numba'")
        kernel._ready.set()

    monkeypatch.setattr(kernel, '_load', fail)
    monkeypatch.setattr(_interior_point, '_KERNEL', kernel)
    with pytest.raises(SolverError, match='unavailable: No module named') as raised:
        load_force_kernel()
    assert isinstance(raised.value.__cause__, ImportError)
    with pytest.raises(SolverError, match='unavailable'):
        ForceOptimizer(tripod(0.5))


def test_load_force_kernel_gives_up_after_its_timeout_and_loading_goes_on(monkeypatch):
    kernel = forces._InteriorPointKernel()
    release = threading.Event()

    def load():
        release.wait()
        kernel._solve = object()
        kernel._ready.set()

    monkeypatch.setattr(kernel, '_load', load)
    monkeypatch.setattr(_interior_point, '_KERNEL', kernel)
    try:
        with pytest.raises(SolverError, match='not compiled in 0.0 s'):
            load_force_kernel(timeout=0)
    finally:
        release.set()
    load_force_kernel()
    assert kernel.get() is not None


@pytest.mark.parametrize('timeout', [-1.0, math.nan, math.inf, '1', True])
def test_bad_load_force_kernel_timeout_is_rejected(timeout):
    with pytest.raises(InvalidInputError, match='timeout'):
        load_force_kernel(timeout)


def test_auto_solves_with_clarabel_while_the_kernel_is_unavailable(monkeypatch):
    monkeypatch.setattr(_interior_point._KERNEL, 'get', lambda: None)
    grasp = tripod(0.5)
    optimizer = ForceOptimizer(grasp, solver='auto')
    solution = optimizer.solve(weight(1.0))
    assert_valid_solution(grasp, solution, weight(1.0))
    assert solution.solver == 'clarabel' and optimizer.fallback_count == 0


def test_an_unavailable_kernel_is_an_error_for_interior_point(monkeypatch):
    kernel = forces._InteriorPointKernel()
    monkeypatch.setattr(kernel, '_load', lambda: kernel._ready.set())
    monkeypatch.setattr(_interior_point, '_KERNEL', kernel)
    with pytest.raises(SolverError, match='interior point kernel is unavailable'):
        ForceOptimizer(tripod(0.5), solver='interior_point')


def test_optimizer_accepts_lists_and_reports_timings():
    solution = ForceOptimizer(tripod(0.5)).solve([0.0, 0.0, 9.81, 0.0, 0.0, 0.0])
    assert solution.ok and solution.iterations > 0 and solution.solve_time > 0.0
    assert isinstance(solution, ForceSolution)


# ---------------------------------------------------------------------------------------------
# Linearized cones


@pytest.mark.parametrize('edges', [4, 8, 16])
@pytest.mark.parametrize('name', ['tripod_hard', 'box_soft', 'mixed'])
def test_linearized_optimum_is_bracketed_by_exact_cones(name, edges):
    # The m-edge pyramid lies inside the cone of friction mu and contains the cone of friction
    # mu cos(pi / m), so exact(mu) <= linearized <= exact(mu cos(pi / m)).
    grasp = ORACLE_GRASPS[name]()
    shrunk = CvxpyModel(grasp, friction_scale=math.cos(math.pi / edges))
    for wrench in random_wrenches(grasp, 3, seed=edges, scale=3.0):
        exact = optimize_forces(grasp, wrench, 'min_sum_squares')
        lower_status, upper = shrunk.solve(wrench, 'min_sum_squares')
        linear = optimize_forces_linearized(grasp, wrench, cone_edges=edges)
        if lower_status == cp.OPTIMAL:
            assert linear.ok
            assert_valid_solution(grasp, linear, wrench)
            assert exact.objective * (1 - 1e-6) <= linear.objective <= upper * (1 + 1e-6)
        if not exact.ok:
            assert linear.status == 'infeasible'


def test_linearized_forces_are_edge_combinations():
    grasp = tripod(0.5)
    edges = 6
    linear = optimize_forces_linearized(grasp, weight(1.0), cone_edges=edges)
    assert_valid_solution(grasp, linear, weight(1.0))
    # Inside the pyramid: for every edge facet normal, the tangential part projects within the
    # inradius mu cos(pi / m) f_z.
    facets = (np.arange(edges) + 0.5) * 2 * np.pi / edges
    for f in linear.forces:
        projection = f[0] * np.cos(facets) + f[1] * np.sin(facets)
        assert np.all(projection <= 0.5 * math.cos(math.pi / edges) * f[2] + 1e-7)


def test_linearized_can_be_infeasible_where_the_exact_cone_is_not():
    # Load along (0, 1, 1)/sqrt 2: in both contact frames that is a diagonal of the 4-edge
    # pyramid, where the pyramid reaches only mu cos(pi / 4): the exact problem needs
    # f_z = m g / (2 mu), the linearized one f_z / cos(pi / 4).
    mu, mass = 0.5, 1.0
    grasp = antipodal_pair(mu)
    wrench = np.array([0.0, 1.0, 1.0, 0.0, 0.0, 0.0]) * mass * GRAVITY / math.sqrt(2.0)
    bound = 1.2 * mass * GRAVITY / (2.0 * mu)
    exact = optimize_forces(grasp, wrench, 'min_sum_squares', max_normal_force=bound)
    assert_valid_solution(grasp, exact, wrench, bound)
    linear = optimize_forces_linearized(grasp, wrench, cone_edges=4, max_normal_force=bound)
    assert_zero_solution(linear, grasp, wrench, 'infeasible')
    looser = optimize_forces_linearized(grasp, wrench, cone_edges=4, max_normal_force=1.5 * bound)
    assert_valid_solution(grasp, looser, wrench, 1.5 * bound)


def test_planar_linearization_is_exact():
    grasp = planar_triangle()
    for wrench in random_wrenches(grasp, 3, seed=6, scale=2.0):
        exact = optimize_forces(grasp, wrench, 'min_sum_squares')
        linear = optimize_forces_linearized(grasp, wrench)
        assert linear.status == exact.status
        if exact.ok:
            assert_valid_solution(grasp, linear, wrench)
            assert linear.objective == pytest.approx(exact.objective, rel=1e-6)


def test_linearized_warm_start_gives_the_same_optimum():
    grasp = box_grasp(ContactModel.SOFT_FINGER, 0.5, 0.01, count=5)
    wrenches = random_wrenches(grasp, 2, seed=8, scale=2.0)
    cold = optimize_forces_linearized(grasp, wrenches[0])
    nearby = optimize_forces_linearized(grasp, wrenches[0] * 1.01, warm_start=cold)
    reference = optimize_forces_linearized(grasp, wrenches[0] * 1.01)
    assert nearby.ok and reference.ok
    assert nearby.objective == pytest.approx(reference.objective, rel=1e-6)
    with pytest.raises(InvalidInputError, match='warm_start'):
        optimize_forces_linearized(grasp, wrenches[1], warm_start=optimize_forces(
            tripod(0.5), np.zeros(6)))


# ---------------------------------------------------------------------------------------------
# Properties and statuses


@st.composite
def random_grasps(draw):
    """Three or four 3D contacts on a sphere of radius 5 cm, any model."""
    count = draw(st.integers(3, 4))
    seed = draw(st.integers(0, 2 ** 31))
    rng = np.random.default_rng(seed)
    contacts = []
    for _ in range(count):
        outward = rng.normal(size=3)
        outward /= np.linalg.norm(outward)
        model = draw(st.sampled_from(list(ContactModel)))
        # Torsional friction 0 or at least 0.1 mm: Clarabel itself fails on some grasps with
        # a coefficient like 1e-10 m (a residual of 1e-2, or a numerical error).
        contacts.append(Contact(0.05 * outward, -outward + 0.3 * rng.normal(size=3),
                                draw(st.floats(0.0, 1.5)), model,
                                draw(st.one_of(st.just(0.0), st.floats(1e-4, 0.02)))))
    return Grasp(contacts, center_of_mass=rng.normal(size=3) * 0.01)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grasp=random_grasps(), wrench=st.lists(st.floats(-10, 10), min_size=6, max_size=6),
       objective=st.sampled_from(list(ForceObjective)),
       bound=st.one_of(st.none(), st.floats(0.5, 50.0)))
def test_every_solution_is_feasible_or_finite_zeros(grasp, wrench, objective, bound):
    wrench = np.array(wrench)
    solution = optimize_forces(grasp, wrench, objective, bound)
    assert solution.status in (SolveStatus.OPTIMAL, SolveStatus.INFEASIBLE)
    if solution.ok:
        assert_valid_solution(grasp, solution, wrench, bound)
    else:
        assert_zero_solution(solution, grasp, wrench, 'infeasible')
    if HAS_NUMBA:
        assert_interior_point_agrees(grasp, wrench, objective, bound, solution)


def assert_interior_point_agrees(grasp, wrench, objective, bound, solution):
    """
    Check the interior point answer against Clarabel's ``solution`` of the same problem.

    Where they disagree on feasibility, a valid point decides: Clarabel's infeasibility
    certificate can be wrong on badly scaled instances (see the regression test below).
    """
    fast = ForceOptimizer(grasp, objective, bound, solver='interior_point').solve(wrench)
    if fast.ok:
        assert_valid_solution(grasp, fast, wrench, bound)  # a feasible point: a certificate
        if solution.ok:
            assert fast.objective == pytest.approx(solution.objective, rel=OPTIMUM_RTOL,
                                                   abs=OPTIMUM_ATOL)
    else:
        assert fast.status == solution.status == SolveStatus.INFEASIBLE
        assert_zero_solution(fast, grasp, wrench, 'infeasible')


@needs_numba
def test_interior_point_is_right_where_clarabel_reports_a_feasible_problem_infeasible():
    # Found by the property test above: a torque that four nearly aligned contacts (two
    # frictionless) hold only with forces of about 40 kN. Clarabel's min_sum_squares answer
    # is 'infeasible' (clarabel 0.11), its min_max_force and feasibility answers are optimal.
    contacts = [
        Contact([0.02449309, -0.0044289, -0.04336443], [-0.27707605, -0.26543605, 0.92345686],
                0.0, 'frictionless', tangent=[-0.07628234, 0.96412847, 0.25423867]),
        Contact([0.04348181, -0.02222479, -0.010742], [-0.92605239, 0.35524208, 0.12739715],
                1.0, 'hard_finger', tangent=[0.11894563, -0.04562862, 0.99185179]),
        Contact([-0.02503357, -0.02036311, 0.03819246], [0.58011416, 0.18816851, -0.79250248],
                1.0, 'hard_finger', tangent=[-0.11114462, 0.98213676, 0.1518363]),
        Contact([0.04276647, 0.00567047, -0.02527597], [-0.57659674, 0.01727102, 0.81684632],
                0.0, 'frictionless', tangent=[0.0099599, 0.99985084, -0.01410987])]
    grasp = Grasp(contacts, center_of_mass=[0.0017891, -0.01666311, -0.00863735])
    wrench = np.array([0.0, 0.0, 0.0, -3.0, 0.0, 0.0])
    assert optimize_forces(grasp, wrench, 'feasibility').ok
    assert optimize_forces(grasp, wrench, 'min_max_force').ok
    for objective in ForceObjective:
        fast = ForceOptimizer(grasp, objective).solve(wrench)
        assert fast.ok and fast.solver == 'interior_point'
        assert_valid_solution(grasp, fast, wrench)
        assert_interior_point_agrees(grasp, wrench, objective, None,
                                     optimize_forces(grasp, wrench, objective))
    # Its least-squares optimum is no larger than the min-max point's sum of squares.
    min_max = optimize_forces(grasp, wrench, 'min_max_force')
    least = ForceOptimizer(grasp, 'min_sum_squares').solve(wrench)
    assert least.objective <= np.sum(min_max.forces ** 2) * (1.0 + 1e-6)


class _FakeResult:
    """Stand-in for a Clarabel solution: status, x and iterations only."""

    def __init__(self, status, x):
        self.status = status
        self.x = list(x)
        self.iterations = 3


def test_solver_statuses_map_to_words_and_nan_never_escapes():
    import clarabel

    grasp = tripod(0.5)
    layout = _layout(grasp)
    statuses = _clarabel_status_map()
    wrench = weight(1.0)
    finite = np.ones(layout.num_variables + 1)
    expected = {
        clarabel.SolverStatus.Solved: 'optimal',
        clarabel.SolverStatus.AlmostSolved: 'inaccurate',
        clarabel.SolverStatus.PrimalInfeasible: 'infeasible',
        clarabel.SolverStatus.AlmostPrimalInfeasible: 'infeasible',
        clarabel.SolverStatus.MaxIterations: 'max_iterations',
        clarabel.SolverStatus.NumericalError: 'numerical_error',
        clarabel.SolverStatus.InsufficientProgress: 'numerical_error',
        clarabel.SolverStatus.DualInfeasible: 'failed',
        clarabel.SolverStatus.MaxTime: 'failed',
    }
    for status, word in expected.items():
        result = _clarabel_solution(layout, ForceObjective.MIN_MAX_FORCE, statuses,
                                    _FakeResult(status, finite), wrench, 0.0)
        assert result.status == word
        if word in ('optimal', 'inaccurate'):
            assert np.all(result.forces == 1.0)
        else:
            assert_zero_solution(result, grasp, wrench, word)
    broken = _FakeResult(clarabel.SolverStatus.Solved, [np.nan] * len(finite))
    result = _clarabel_solution(layout, ForceObjective.MIN_MAX_FORCE, statuses, broken, wrench,
                                0.0)
    assert_zero_solution(result, grasp, wrench, 'numerical_error')


def test_statuses_are_strings():
    assert [s.value for s in SolveStatus] == ['optimal', 'inaccurate', 'infeasible',
                                              'max_iterations', 'numerical_error', 'failed']
    assert SolveStatus('infeasible') is SolveStatus.INFEASIBLE
    assert isinstance(SolveStatus.OPTIMAL, str)


def test_solutions_are_read_only():
    solution = optimize_forces(tripod(0.5), weight(1.0))
    with pytest.raises(ValueError):
        solution.forces[0, 0] = 1.0
    with pytest.raises(AttributeError):
        solution.status = SolveStatus.FAILED


# ---------------------------------------------------------------------------------------------
# Invalid input


@pytest.mark.parametrize('wrench', [np.zeros(5), np.zeros(3), np.zeros((2, 6)),
                                    [0, 0, np.nan, 0, 0, 0], [0, 0, np.inf, 0, 0, 0], 'force',
                                    None])
def test_bad_wrench_is_rejected(wrench):
    grasp = tripod(0.5)
    with pytest.raises(InvalidInputError, match='wrench'):
        optimize_forces(grasp, wrench)
    with pytest.raises(InvalidInputError, match='wrench'):
        ForceOptimizer(grasp).solve(wrench)
    with pytest.raises(InvalidInputError, match='wrench'):
        optimize_forces_linearized(grasp, wrench)


@pytest.mark.parametrize('bad', [np.array([np.nan, 0, 0, 0, 0, 0.0]),
                                 np.array([np.inf, -np.inf, 0, 0, 0, 0.0]),
                                 np.array([0, 0, 0, 0, 0, -np.inf])])
def test_non_finite_float64_wrench_arrays_are_rejected_by_the_fast_check(bad):
    with pytest.raises(InvalidInputError, match='wrench must be finite'):
        ForceOptimizer(tripod(0.5)).solve(bad)


def test_huge_finite_and_big_endian_wrenches_are_accepted():
    optimizer = ForceOptimizer(tripod(0.5))
    # Entries whose sum overflows are still finite: the close look lets them through to the
    # solvers (which give up on them, with finite zero forces).
    with np.errstate(over='ignore'):
        huge = optimizer.solve(np.array([1e308, 1e308, 0.0, 0.0, 0.0, 0.0]))
    assert not huge.ok and np.isfinite(huge.forces).all()
    wrench = np.array([0.0, 0.0, 4.9, 0.0, 0.0, 0.0])
    swapped = optimizer.solve(wrench.astype('>f8'))
    assert swapped.ok and swapped.objective == optimizer.solve(wrench).objective


def test_planar_grasp_needs_a_planar_wrench():
    with pytest.raises(InvalidInputError, match=r'wrench must have shape \(3,\)'):
        optimize_forces(planar_pair(0.5), np.zeros(6))


@pytest.mark.parametrize('bound', [0, 0.0, -1.0, np.nan, np.inf, True, 'ten'])
def test_bad_max_normal_force_is_rejected(bound):
    with pytest.raises(InvalidInputError, match='max_normal_force'):
        optimize_forces(tripod(0.5), np.zeros(6), max_normal_force=bound)
    with pytest.raises(InvalidInputError, match='max_normal_force'):
        ForceOptimizer(tripod(0.5), max_normal_force=bound)
    with pytest.raises(InvalidInputError, match='max_normal_force'):
        optimize_forces_linearized(tripod(0.5), np.zeros(6), max_normal_force=bound)


@pytest.mark.parametrize('objective', ['max_force', '', None, 3])
def test_bad_objective_is_rejected(objective):
    with pytest.raises(InvalidInputError, match='objective'):
        optimize_forces(tripod(0.5), np.zeros(6), objective)
    with pytest.raises(InvalidInputError, match='objective'):
        ForceOptimizer(tripod(0.5), objective)


@pytest.mark.parametrize('solver', ['ipm', '', None, 'osqp'])
def test_bad_solver_is_rejected(solver):
    with pytest.raises(InvalidInputError, match='solver'):
        ForceOptimizer(tripod(0.5), solver=solver)


def test_bad_grasp_and_cone_edges_are_rejected():
    with pytest.raises(InvalidInputError, match='grasp'):
        optimize_forces([Contact([0, 0, 0], [0, 0, 1])], np.zeros(6))
    with pytest.raises(InvalidInputError, match='grasp'):
        ForceOptimizer(None)
    for edges in (2, 4.5, True):
        with pytest.raises(InvalidInputError, match='cone_edges'):
            optimize_forces_linearized(tripod(0.5), np.zeros(6), cone_edges=edges)
    assert issubclass(InvalidInputError, ValueError)


def test_objective_accepts_the_enum_and_its_value():
    a = optimize_forces(tripod(0.5), weight(1.0), ForceObjective.MIN_SUM_SQUARES)
    b = optimize_forces(tripod(0.5), weight(1.0), 'min_sum_squares')
    assert a.objective == b.objective


def _socp_arrays(socp):
    return [*socp.P, socp.q, *socp.A, socp.b, socp.wrench_rows, socp.zero_rows,
            socp.nonnegative_rows, socp.soc_dims, socp.implied_rows, socp.bound_rows,
            socp.normal_rows, socp.cap_row]


@pytest.mark.parametrize('model, dim', [(ContactModel.HARD_FINGER, 3),
                                        (ContactModel.SOFT_FINGER, 3),
                                        (ContactModel.FRICTIONLESS, 3),
                                        (ContactModel.HARD_FINGER, 2)])
def test_socp_rows_shared_by_a_structure_are_those_built_afresh(monkeypatch, model, dim):
    # _build_socp keeps the rows that do not depend on the contacts' positions per structure
    # (models, dimensions, friction, options): a problem built from that store must equal, bit
    # for bit, the one built with an empty store, and another friction or option must not
    # reuse the rows of the first.
    from grasp_planner.core import _force_problem

    rng = np.random.default_rng(21)
    gamma = 0.02 if model is ContactModel.SOFT_FINGER else 0.0
    grasps = [random_grasp(rng, 3, dim, model, friction=mu, torsional_friction=gamma,
                           torque_scale=scale)
              for mu, scale in ((0.5, 1.0), (0.5, 1.0), (0.3, 1.0), (0.5, 2.0))]
    options = [(ForceObjective.MIN_MAX_FORCE, None, False),
               (ForceObjective.MIN_MAX_FORCE, 4.0, True),
               (ForceObjective.MIN_SUM_SQUARES, None, False)]
    if model is ContactModel.FRICTIONLESS:
        grasps = grasps[:2]
    monkeypatch.setattr(_force_problem, '_SOCP_ROWS', {})
    built = []
    for grasp in grasps:
        for objective, bound, secondary in options:
            built.append(_force_problem._build_socp(grasp, _layout(grasp), objective, bound,
                                                    secondary))
    assert 0 < len(_force_problem._SOCP_ROWS) < len(built)
    index = 0
    for grasp in grasps:
        for objective, bound, secondary in options:
            monkeypatch.setattr(_force_problem, '_SOCP_ROWS', {})
            fresh = _force_problem._build_socp(grasp, _layout(grasp), objective, bound,
                                               secondary)
            for a, b in zip(_socp_arrays(built[index]), _socp_arrays(fresh)):
                if isinstance(a, np.ndarray):
                    assert a.dtype == b.dtype
                    np.testing.assert_array_equal(a, b)
                else:
                    assert a == b
            # Clarabel's matrices from the structure's CSC layout: those of the triplets.
            socp = built[index]
            size = socp.q.shape[0]
            for mine, theirs in zip(socp.csc_matrices(), (
                    _force_problem._csc(*socp.P, (size, size)),
                    _force_problem._csc(*socp.A, (socp.b.shape[0], size)))):
                assert mine.shape == theirs.shape
                for name in ('indptr', 'indices', 'data'):
                    np.testing.assert_array_equal(getattr(mine, name), getattr(theirs, name))
            index += 1

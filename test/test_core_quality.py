"""Force closure and wrench hull quality: expected answers derived by hand or independently."""

import dataclasses
import itertools
import math

from grasp_factories import (
    antipodal_pair,
    cube_faces,
    planar_frictionless_four,
    planar_pair,
    planar_rotation,
    planar_triangle,
    random_grasp,
    random_rotation,
    ring_candidates,
    seven_frictionless,
    SEVEN_FRICTIONLESS_WEIGHTS,
    tripod,
)
from grasp_planner.core import (
    Contact,
    contact_primitive_wrenches,
    ContactModel,
    evaluate_grasp,
    Grasp,
    GraspQuality,
    gws_epsilon,
    InvalidInputError,
    primitive_wrenches,
)
from grasp_planner.core import quality as quality_module
from grasp_planner.core import rank_grasps, rank_grasps_exhaustive, RankedGrasp, SolverError
from grasp_planner.core.quality import DEFAULT_TOLERANCES, evaluate_wrenches, QualityTolerances
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError

FRICTIONLESS = ContactModel.FRICTIONLESS


def facet_oracle_epsilon(wrenches):
    """
    Return epsilon by brute force over hyperplanes through n of the N points.

    A hyperplane through n affinely independent points of the set that has every point on one
    side supports a facet; epsilon is the smallest distance from the origin to such a plane.
    Shares no code with the qhull path; fine for N up to about 14 in 6D.
    """
    points = np.asarray(wrenches, dtype=float)
    count, dim = points.shape
    scale = np.max(np.linalg.norm(points, axis=1))
    subsets = np.array(list(itertools.combinations(range(count), dim)))
    # Solve [P, -1] (a, b) = 0 per subset: the plane a . x = b through the n points.
    systems = np.concatenate([points[subsets], -np.ones((len(subsets), dim, 1))], axis=2)
    _, singular, vt = np.linalg.svd(systems)
    independent = singular[:, -1] > 1e-9 * scale
    planes = vt[independent, -1, :]
    normals, offsets = planes[:, :dim], planes[:, dim]
    lengths = np.linalg.norm(normals, axis=1)
    usable = lengths > 1e-12
    normals, offsets = normals[usable] / lengths[usable, None], offsets[usable] / lengths[usable]
    side = points @ normals.T - offsets
    tol = 1e-9 * scale
    supporting = np.all(side <= tol, axis=0) | np.all(side >= -tol, axis=0)
    return float(np.min(np.abs(offsets[supporting])))


def resistible_magnitude(wrenches, direction):
    """Largest s with -s * direction in the convex hull of the wrenches (LP, independent)."""
    points = np.asarray(wrenches, dtype=float)
    count, dim = points.shape
    # variables (alpha, s): sum alpha w + s d = 0, sum alpha = 1, alpha >= 0; maximize s
    a_eq = np.zeros((dim + 1, count + 1))
    a_eq[:dim, :count] = points.T
    a_eq[:dim, count] = direction
    a_eq[dim, :count] = 1.0
    b_eq = np.zeros(dim + 1)
    b_eq[dim] = 1.0
    cost = np.zeros(count + 1)
    cost[count] = -1.0
    bounds = [(0.0, None)] * count + [(None, None)]
    result = linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method='highs')
    assert result.status == 0
    return float(result.x[count])


def assert_clean_non_closure(quality):
    assert quality.force_closure is False
    assert quality.epsilon == 0.0
    assert np.all(quality.weakest_direction == 0.0)
    for value in (quality.epsilon, quality.volume, quality.closure_margin,
                  quality.wrench_scale):
        assert math.isfinite(value)
    assert np.all(np.isfinite(quality.weakest_direction))


def wrench_rotation(rotation):
    """Block-diagonal map of a rigid rotation on [f; tau] (3D) or [fx, fy, tz] (2D)."""
    if rotation.shape == (2, 2):
        result = np.eye(3)
        result[:2, :2] = rotation
        return result
    return np.block([[rotation, np.zeros((3, 3))], [np.zeros((3, 3)), rotation]])


# --- planar examples of section 5.2.1 ---------------------------------------------------------

def test_three_frictionless_planar_contacts_are_not_in_closure():
    # Example 5.2.2: frictionless planar grasps need at least four contacts (n + 1 = 4).
    triangle = Grasp([Contact(c.position, c.normal, model=FRICTIONLESS)
                      for c in planar_triangle().contacts])
    assert_clean_non_closure(evaluate_grasp(triangle))
    rng = np.random.default_rng(1)
    for _ in range(20):
        grasp = random_grasp(rng, num_contacts=3, dim=2, model=FRICTIONLESS)
        assert_clean_non_closure(evaluate_grasp(grasp))


def test_four_frictionless_planar_contacts_can_be_in_closure():
    grasp = planar_frictionless_four(offset=0.5)
    wrenches, _ = primitive_wrenches(grasp)
    # Independent check of Theorem 5.2.3 for N = n + 1: the null space of W^T is one vector,
    # here (1, 1, 1, 1) by the factory's derivation, and W has rank 3.
    np.testing.assert_allclose(np.ones(4) @ wrenches, 0.0, atol=1e-15)
    assert np.linalg.matrix_rank(wrenches) == 3
    quality = evaluate_grasp(grasp)
    assert quality.force_closure
    assert quality.epsilon > 0.0
    # Any three of the four are not in closure.
    for drop in range(4):
        rest = [c for i, c in enumerate(grasp.contacts) if i != drop]
        assert_clean_non_closure(evaluate_grasp(Grasp(rest)))


@pytest.mark.parametrize('friction, half_width', [(0.5, 1.0), (0.2, 0.5), (1.5, 0.1)])
def test_planar_pair_closure_threshold_is_atan_friction(friction, half_width):
    # The segment from contact 2 (-h, offset) to contact 1 (h, 0) makes the angle
    # atan(|offset| / 2h) with both normals; it lies strictly inside both cones (half-angle
    # atan(mu)) iff |offset| < 2 h mu. On the boundary the two edge forces are collinear and
    # opposite: the origin is on the hull's boundary, not in closure.
    threshold = 2.0 * half_width * friction
    for ratio in (0.0, 0.3, 0.9, 0.99):
        for sign in (1.0, -1.0):
            grasp = planar_pair(friction, half_width, sign * ratio * threshold)
            assert evaluate_grasp(grasp).force_closure, ratio
    for ratio in (1.0, 1.01, 1.5, 3.0):
        for sign in (1.0, -1.0):
            grasp = planar_pair(friction, half_width, sign * ratio * threshold)
            assert_clean_non_closure(evaluate_grasp(grasp))


def test_closure_tolerance_rejects_grasps_within_it_of_the_boundary():
    # Just inside the threshold the LP margin is 1 - ratio (the two collinear edge forces
    # carry almost all the weight): above the 1e-6 tolerance closure, below it not.
    inside = evaluate_grasp(planar_pair(0.5, 1.0, (1 - 1e-4) * 1.0))
    assert inside.force_closure
    assert inside.closure_margin == pytest.approx(1e-4, rel=1e-6)
    borderline = evaluate_grasp(planar_pair(0.5, 1.0, (1 - 1e-8) * 1.0))
    assert borderline.closure_margin == pytest.approx(1e-8, rel=1e-3)
    assert_clean_non_closure(borderline)


def test_planar_pair_below_threshold_by_angle():
    friction = 0.4
    for angle in (np.arctan(friction) - 0.01, np.arctan(friction) + 0.01):
        offset = 2.0 * np.tan(angle)
        closure = evaluate_grasp(planar_pair(friction, 1.0, offset)).force_closure
        assert closure == (angle < np.arctan(friction))


def test_three_frictional_planar_contacts_are_in_closure():
    assert evaluate_grasp(planar_triangle(friction=0.3)).force_closure
    assert evaluate_grasp(planar_triangle(friction=0.05)).force_closure
    assert_clean_non_closure(evaluate_grasp(planar_triangle(friction=0.0)))


# --- 3D minimum contact counts (Example 5.2.3) -------------------------------------------------

def test_six_frictionless_contacts_are_never_in_closure():
    assert_clean_non_closure(evaluate_grasp(cube_faces(count=6)))
    rng = np.random.default_rng(2)
    for _ in range(20):
        grasp = random_grasp(rng, num_contacts=6, model=FRICTIONLESS, tilt=1.0)
        quality = evaluate_grasp(grasp)
        assert_clean_non_closure(quality)
        assert quality.num_wrenches == 6


def test_seven_frictionless_contacts_can_be_in_closure():
    grasp = seven_frictionless()
    wrenches, _ = primitive_wrenches(grasp)
    weights = np.array(SEVEN_FRICTIONLESS_WEIGHTS)
    np.testing.assert_allclose(weights @ wrenches, 0.0, atol=1e-14)
    assert np.linalg.matrix_rank(wrenches) == 6
    quality = evaluate_grasp(grasp)
    assert quality.force_closure
    assert quality.rank == 6 and quality.num_wrenches == 7
    assert quality.epsilon == pytest.approx(facet_oracle_epsilon(wrenches), rel=1e-9)
    # Every six-contact subset fails (N = 6 < n + 1).
    for drop in range(7):
        rest = [c for i, c in enumerate(grasp.contacts) if i != drop]
        assert_clean_non_closure(evaluate_grasp(Grasp(rest)))


@pytest.mark.parametrize('friction', [0.2, 0.5, 1.0, 3.0])
def test_two_hard_fingers_are_never_in_closure(friction):
    # Both forces pass through the contact line: no torque about it (rank 5 antipodally).
    quality = evaluate_grasp(antipodal_pair(friction=friction))
    assert_clean_non_closure(quality)
    assert quality.rank == 5
    assert quality.closure_margin == 0.0  # rank short of n: the LP is not run
    rng = np.random.default_rng(3)
    for _ in range(10):
        assert_clean_non_closure(evaluate_grasp(random_grasp(rng, 2, friction=friction)))


def test_two_soft_fingers_antipodally_are_in_closure():
    for gamma in (0.001, 0.01, 0.05):
        quality = evaluate_grasp(antipodal_pair(model='soft_finger', torsional_friction=gamma))
        assert quality.force_closure
        assert quality.num_wrenches == 2 * 2 * 8
    assert_clean_non_closure(evaluate_grasp(antipodal_pair(model='soft_finger')))


@pytest.mark.parametrize('friction', [0.1, 0.3, 0.5, 1.0])
def test_three_hard_fingers_at_120_degrees_are_in_closure(friction):
    assert evaluate_grasp(tripod(friction=friction)).force_closure
    assert evaluate_grasp(tripod(friction=friction), cone_edges=3).force_closure


def test_tripod_without_friction_is_not_in_closure():
    assert_clean_non_closure(evaluate_grasp(tripod(friction=0.0)))
    assert_clean_non_closure(evaluate_grasp(tripod(model='frictionless')))


# --- epsilon and volume against closed forms and the facet oracle ------------------------------

@pytest.mark.parametrize('friction, half_width, torque_scale',
                         [(0.5, 1.0, 1.0), (0.3, 0.05, 20.0), (1.2, 0.2, 1.0)])
def test_antipodal_planar_pair_epsilon_and_volume_closed_form(friction, half_width,
                                                              torque_scale):
    # With c = lambda h mu the four wrenches are (-1, -mu, -c), (-1, mu, c), (1, mu, -c),
    # (1, -mu, c): the vertices (s1, s2 mu, s3 c) with s1 s2 s3 = -1 of the box
    # [-1, 1] x [-mu, mu] x [-c, c]. The face opposite vertex s is
    # s1 x + s2 y / mu + s3 z / c = -1, at distance 1 / sqrt(1 + 1/mu^2 + 1/c^2) from the
    # origin, and this tetrahedron has a third of the box's volume: 8 mu c / 3.
    grasp = Grasp(planar_pair(friction, half_width).contacts, torque_scale=torque_scale)
    c = torque_scale * half_width * friction
    quality = evaluate_grasp(grasp)
    assert quality.force_closure
    assert quality.closure_margin == pytest.approx(1.0)
    assert quality.epsilon == pytest.approx(1.0 / math.sqrt(1 + friction ** -2 + c ** -2),
                                            rel=1e-12)
    assert quality.volume == pytest.approx(8.0 * friction * c / 3.0, rel=1e-12)
    assert quality.num_facets == 4


@pytest.mark.parametrize('dim, size', [(3, 1.0), (6, 2.5), (6, 1e-3)])
def test_cross_polytope_epsilon_and_volume(dim, size):
    # conv(+-size e_i): facets x . s = size for sign vectors s, at distance size / sqrt(n);
    # volume (2 size)^n / n!.
    wrenches = size * np.vstack([np.eye(dim), -np.eye(dim)])
    quality = evaluate_wrenches(wrenches)
    assert quality.force_closure
    assert quality.epsilon == pytest.approx(size / math.sqrt(dim), rel=1e-12)
    assert quality.volume == pytest.approx((2 * size) ** dim / math.factorial(dim), rel=1e-9)
    assert np.linalg.norm(quality.weakest_direction) == pytest.approx(1.0)
    np.testing.assert_allclose(np.abs(quality.weakest_direction), 1.0 / math.sqrt(dim))


@pytest.mark.parametrize('make', [
    lambda: tripod(friction=0.4),
    lambda: tripod(friction=0.8, radius=0.3),
    lambda: planar_triangle(friction=0.3),
    lambda: planar_pair(0.6, 1.0, 0.4),
    lambda: planar_frictionless_four(0.3),
    seven_frictionless,
])
def test_epsilon_matches_brute_force_facet_oracle(make):
    grasp = make()
    cone_edges = 4
    wrenches, _ = primitive_wrenches(grasp, cone_edges)
    quality = evaluate_grasp(grasp, cone_edges)
    assert quality.force_closure
    assert quality.epsilon == pytest.approx(facet_oracle_epsilon(wrenches), rel=1e-9)


def test_epsilon_matches_facet_oracle_on_random_grasps():
    rng = np.random.default_rng(4)
    checked = 0
    while checked < 6:
        grasp = random_grasp(rng, num_contacts=3, friction=0.8)
        wrenches, _ = primitive_wrenches(grasp, 4)
        quality = evaluate_grasp(grasp, 4)
        if quality.force_closure:
            assert quality.epsilon == pytest.approx(facet_oracle_epsilon(wrenches), rel=1e-9)
            checked += 1


def test_volume_of_a_full_dimensional_non_closure_set():
    # planar_pair beyond the threshold: four wrenches, origin outside, a tetrahedron anyway.
    grasp = planar_pair(0.5, 1.0, 1.5)
    wrenches, _ = primitive_wrenches(grasp)
    expected = abs(np.linalg.det(wrenches[1:] - wrenches[0])) / 6.0
    quality = evaluate_grasp(grasp)
    assert not quality.force_closure
    assert quality.volume == pytest.approx(expected, rel=1e-12)


# --- invariances and scaling -------------------------------------------------------------------

def closure_grasps():
    rng = np.random.default_rng(5)
    grasps = [tripod(0.5), seven_frictionless(),
              antipodal_pair(model='soft_finger', torsional_friction=0.02)]
    while len(grasps) < 6:
        grasp = random_grasp(rng, num_contacts=3, friction=0.9)
        if evaluate_grasp(grasp, 4).force_closure:
            grasps.append(grasp)
    return grasps


def test_metrics_are_invariant_under_rigid_motion_3d():
    rng = np.random.default_rng(6)
    for grasp in closure_grasps():
        rotation = random_rotation(rng)
        moved = grasp.moved(rotation, rng.normal(size=3))
        before, after = evaluate_grasp(grasp, 4), evaluate_grasp(moved, 4)
        assert after.force_closure
        assert after.epsilon == pytest.approx(before.epsilon, rel=1e-9)
        assert after.volume == pytest.approx(before.volume, rel=1e-9)
        rotated = wrench_rotation(rotation) @ before.weakest_direction
        moved_wrenches, _ = primitive_wrenches(moved, 4)
        # The rotated weakest direction is a weakest direction of the moved grasp (ties
        # between symmetric facets may pick another one of equal distance).
        assert np.max(moved_wrenches @ -rotated) == pytest.approx(after.epsilon, rel=1e-9)


def test_metrics_are_invariant_under_rigid_motion_generic_unique_direction():
    grasp = closure_grasps()[-1]
    rotation = random_rotation(np.random.default_rng(7))
    moved = grasp.moved(rotation, [0.3, -2.0, 1.0])
    before, after = evaluate_grasp(grasp, 4), evaluate_grasp(moved, 4)
    np.testing.assert_allclose(after.weakest_direction,
                               wrench_rotation(rotation) @ before.weakest_direction,
                               atol=1e-9)


def test_metrics_are_invariant_under_rigid_motion_2d():
    rotation = planar_rotation(0.7)
    for grasp in (planar_triangle(0.3), planar_pair(0.5, 1.0, 0.3),
                  planar_frictionless_four(0.2), planar_pair(0.5, 1.0, 1.3)):
        moved = grasp.moved(rotation, [1.0, -3.0])
        before, after = evaluate_grasp(grasp), evaluate_grasp(moved)
        assert after.force_closure == before.force_closure
        assert after.epsilon == pytest.approx(before.epsilon, rel=1e-9)
        assert after.volume == pytest.approx(before.volume, rel=1e-9)


@pytest.mark.parametrize('torque_scale', [0.1, 0.5, 3.0, 20.0])
def test_torque_scale_scaling(torque_scale):
    # w -> diag(1, lambda) w: volumes scale by det = lambda^3 (3D) or lambda (2D); the hull
    # contains and is contained in scaled copies, so epsilon is within min/max(1, lambda).
    for grasp in (tripod(0.5, radius=0.2), planar_triangle(0.3), seven_frictionless()):
        scaled = Grasp(grasp.contacts, grasp.center_of_mass, torque_scale)
        base, other = evaluate_grasp(grasp, 4), evaluate_grasp(scaled, 4)
        exponent = 3 if grasp.dim == 3 else 1
        assert other.force_closure == base.force_closure
        assert other.volume == pytest.approx(base.volume * torque_scale ** exponent, rel=1e-9)
        low, high = sorted((1.0, torque_scale))
        assert low * base.epsilon * (1 - 1e-9) <= other.epsilon
        assert other.epsilon <= high * base.epsilon * (1 + 1e-9)


# --- weakest direction -------------------------------------------------------------------------

def test_weakest_direction_resistible_magnitude_is_epsilon():
    rng = np.random.default_rng(8)
    for grasp in closure_grasps():
        wrenches, _ = primitive_wrenches(grasp, 4)
        quality = evaluate_grasp(grasp, 4)
        direction = quality.weakest_direction
        assert np.linalg.norm(direction) == pytest.approx(1.0)
        # The contacts must apply -s * direction; the largest such s is epsilon ...
        assert resistible_magnitude(wrenches, direction) == pytest.approx(quality.epsilon,
                                                                          rel=1e-7)
        # ... and no direction is resisted worse.
        for other in rng.normal(size=(5, grasp.wrench_dim)):
            other /= np.linalg.norm(other)
            assert resistible_magnitude(wrenches, other) >= quality.epsilon * (1 - 1e-7)


def test_weakest_direction_of_antipodal_soft_pair_is_torsion():
    # The torsion about the contact line (x) is limited to gamma per unit normal force; the
    # hull's nearest facet is the pure-torsion one, at distance gamma (with lambda = 1).
    gamma = 0.01
    quality = evaluate_grasp(antipodal_pair(model='soft_finger', torsional_friction=gamma))
    assert quality.epsilon == pytest.approx(gamma, rel=1e-9)
    np.testing.assert_allclose(np.abs(quality.weakest_direction), [0, 0, 0, 1, 0, 0],
                               atol=1e-9)


# --- degenerate inputs -------------------------------------------------------------------------

DEGENERATE = {
    'tripod mu=0': lambda: tripod(friction=0.0),
    'frictionless tripod': lambda: tripod(model='frictionless'),
    'one contact': lambda: Grasp([Contact([0, 0, 1], [0, 0, -1])]),
    'duplicate contacts': lambda: Grasp([Contact([0, 0, 1], [0, 0, -1])] * 5),
    'duplicate wrenches in closure set': lambda: Grasp(list(tripod(0.0).contacts) * 3),
    'two hard fingers': antipodal_pair,
    'soft fingers gamma=0': lambda: antipodal_pair(model='soft_finger'),
    'planar pair mu=0': lambda: planar_pair(0.0),
    'planar three frictionless': lambda: Grasp([
        Contact([1, 0], [-1, 0], model='frictionless'),
        Contact([-1, 0], [1, 0], model='frictionless'),
        Contact([0, 1], [0, -1], model='frictionless')]),
    'coplanar contacts with in-plane normals': lambda: Grasp([
        Contact([np.cos(a), np.sin(a), 0.0], [-np.cos(a), -np.sin(a), 0.0],
                model='frictionless') for a in np.linspace(0, 6, 8)]),
    'cube faces': cube_faces,
}


@pytest.mark.parametrize('name', sorted(DEGENERATE))
def test_degenerate_grasps_give_clean_zeros(name):
    grasp = DEGENERATE[name]()
    quality = evaluate_grasp(grasp)
    assert_clean_non_closure(quality)
    wrenches, _ = primitive_wrenches(grasp)
    centred = wrenches - wrenches.mean(axis=0)
    if np.linalg.matrix_rank(centred, tol=1e-9) < grasp.wrench_dim:
        assert quality.volume == 0.0
        assert quality.num_facets == 0
    assert gws_epsilon(grasp) == 0.0


@pytest.mark.parametrize('wrenches', [
    np.zeros((4, 3)),
    np.ones((7, 6)),
    np.eye(6),
    np.vstack([np.eye(3), -np.eye(3)])[:, [0, 1, 2, 0, 1, 2]],
    np.vstack([np.eye(6), -np.eye(6)]) * [1, 1, 1, 1, 1, 0],
    np.vstack([np.eye(6), -np.eye(6)]) * [1, 1, 1, 1, 1, 1e-14],
])
def test_degenerate_wrench_sets_give_clean_zeros(wrenches):
    quality = evaluate_wrenches(wrenches)
    assert_clean_non_closure(quality)
    assert quality.volume == 0.0


@pytest.mark.parametrize('thickness, rank', [(0.6e-9, 5), (2e-9, 6)])
def test_the_rank_cutoff_is_relative_to_the_largest_singular_value(thickness, rank):
    # The cross-polytope with one axis squeezed to `thickness`: its singular values are sqrt(2)
    # (five times) and sqrt(2) thickness, so the ratio to the largest is the thickness itself,
    # and QualityTolerances.rank (1e-9) splits the two cases. A cutoff of rank / s_max instead
    # of rank * s_max (0.7e-9 here) would count the thinner set as full-dimensional.
    quality = evaluate_wrenches(np.vstack([np.eye(6), -np.eye(6)]) * [1, 1, 1, 1, 1, thickness])
    assert quality.rank == rank
    if rank < 6:
        assert_clean_non_closure(quality)
        assert quality.volume == 0.0
    else:
        assert quality.volume == pytest.approx(2 ** 6 / math.factorial(6) * thickness, rel=1e-9)


@pytest.mark.parametrize('dim', [3, 6])
def test_simplex_with_the_origin_as_a_vertex_has_volume_but_no_closure(dim):
    wrenches = np.vstack([np.zeros(dim), np.eye(dim)])
    quality = evaluate_wrenches(wrenches)
    assert_clean_non_closure(quality)
    assert quality.volume == pytest.approx(1.0 / math.factorial(dim))


# --- errors ------------------------------------------------------------------------------------

def test_invalid_arguments_name_the_field():
    with pytest.raises(InvalidInputError, match='grasp'):
        evaluate_grasp([Contact([0, 0, 1], [0, 0, -1])])
    for cone_edges in (2, 2.5, 'eight', None):
        with pytest.raises(InvalidInputError, match='cone_edges'):
            evaluate_grasp(tripod(), cone_edges=cone_edges)
    with pytest.raises(InvalidInputError, match='wrenches'):
        evaluate_wrenches(np.zeros(6))
    with pytest.raises(InvalidInputError, match='wrenches'):
        evaluate_wrenches([[np.nan, 0.0, 0.0]])
    with pytest.raises(InvalidInputError, match='closure'):
        QualityTolerances(closure=0.0)
    with pytest.raises(InvalidInputError, match='rank'):
        QualityTolerances(rank=float('nan'))
    with pytest.raises(InvalidInputError, match='max_points'):
        gws_epsilon(tripod(), max_points=0)
    with pytest.raises(InvalidInputError, match='max_points'):
        gws_epsilon(tripod(), cone_edges=8, max_points=100)
    assert issubclass(InvalidInputError, ValueError)


@pytest.mark.parametrize('max_points', [0, -3, 2.5, True])
def test_gws_max_points_is_checked_before_anything_is_summed(max_points):
    # Even for a grasp that is not in closure (nothing would be summed), the argument itself
    # is refused; the smallest valid value, 1, is accepted there.
    pair = antipodal_pair(friction=0.5)
    with pytest.raises(InvalidInputError, match='max_points must be an integer >= 1'):
        gws_epsilon(pair, max_points=max_points)
    assert gws_epsilon(pair, max_points=1) == 0.0


def test_gws_max_points_is_the_largest_partial_sum_allowed():
    # Two soft fingers: the first partial sum has the V vertices of conv({0} u W_1), the second
    # V (P + 1) points (P primitive wrenches of the second contact plus the origin), the
    # largest partial sum. max_points = V (P + 1) is enough; one fewer is refused.
    grasp = antipodal_pair(model='soft_finger', torsional_friction=0.01)
    scale = evaluate_grasp(grasp, 4).wrench_scale
    first, second = (contact_primitive_wrenches(c, grasp.center_of_mass, 4, grasp.torque_scale)
                     / scale for c in grasp.contacts)
    vertices = quality_module._hull_vertices(np.vstack([np.zeros(6), first]),
                                             DEFAULT_TOLERANCES.rank).shape[0]
    largest = vertices * (second.shape[0] + 1)
    exact = gws_epsilon(grasp, cone_edges=4, max_points=largest)
    assert exact > 0.0
    assert exact == gws_epsilon(grasp, cone_edges=4)
    with pytest.raises(InvalidInputError, match=f'{largest} points'):
        gws_epsilon(grasp, cone_edges=4, max_points=largest - 1)


def oracle_path(monkeypatch):
    """Make every evaluation take the qhull and HiGHS path (the compiled ones fall back)."""
    monkeypatch.setattr(quality_module._fast_hull, 'hull_metrics', lambda *args, **kw: None)
    monkeypatch.setattr(quality_module._fast_hull, 'closure_margin', lambda *args, **kw: None)


def test_qhull_failure_on_a_closure_grasp_is_wrapped(monkeypatch):
    oracle_path(monkeypatch)

    def failing_hull(*args, **kwargs):
        raise QhullError('QH6154 simulated failure')

    monkeypatch.setattr(quality_module, 'ConvexHull', failing_hull)
    with pytest.raises(SolverError) as raised:
        evaluate_grasp(tripod())
    assert isinstance(raised.value.__cause__, QhullError)


def test_qhull_failure_on_a_non_closure_set_retries_joggled(monkeypatch):
    oracle_path(monkeypatch)
    real_hull = quality_module.ConvexHull
    options = []

    def flaky_hull(points, qhull_options=None):
        options.append(qhull_options)
        if qhull_options is None:
            raise QhullError('QH6154 simulated failure')
        return real_hull(points, qhull_options=qhull_options)

    monkeypatch.setattr(quality_module, 'ConvexHull', flaky_hull)
    grasp = planar_pair(0.5, 1.0, 1.5)
    quality = evaluate_grasp(grasp)
    assert options == [None, 'QJ']
    assert not quality.force_closure
    assert quality.volume == pytest.approx(evaluate_grasp_unpatched_volume(grasp), rel=1e-6)


def evaluate_grasp_unpatched_volume(grasp):
    wrenches, _ = primitive_wrenches(grasp)
    return abs(np.linalg.det(wrenches[1:] - wrenches[0])) / 6.0


def test_lp_failure_is_a_solver_error(monkeypatch):
    oracle_path(monkeypatch)

    class Failed:
        status = 4
        x = None
        message = 'simulated numerical difficulties'

    monkeypatch.setattr(quality_module, 'linprog', lambda *args, **kwargs: Failed())
    with pytest.raises(SolverError, match='HiGHS'):
        evaluate_grasp(tripod())


def test_grasp_quality_is_frozen():
    quality = evaluate_grasp(tripod())
    assert isinstance(quality, GraspQuality)
    with pytest.raises(dataclasses.FrozenInstanceError):
        quality.epsilon = 1.0
    with pytest.raises(ValueError):
        quality.weakest_direction[0] = 1.0
    assert quality.wrench_dim == 6


# --- grasp wrench space epsilon ----------------------------------------------------------------

@pytest.mark.parametrize('friction, half_width, torque_scale',
                         [(0.5, 1.0, 1.0), (0.3, 0.05, 20.0), (1.2, 0.2, 1.0)])
def test_gws_epsilon_closed_form_for_antipodal_planar_pair(friction, half_width, torque_scale):
    # With c = lambda h mu, the Minkowski sum of the triangles conv(0, w1, w2) and
    # conv(0, w3, w4) is {|x| <= 1, x + |y/mu + z/c| / 2 <= 1, -x + |y/mu - z/c| / 2 <= 1,
    # |y/mu +- z/c| <= 2} (x = s2 - s1, y = mu (p + q), z = c (p - q) with |p| <= s1,
    # |q| <= s2, s_i in [0, 1]). The nearest facets are x +- (y/mu +- z/c)/2 = 1, at distance
    # 1 / sqrt(1 + (1/mu^2 + 1/c^2) / 4).
    grasp = Grasp(planar_pair(friction, half_width).contacts, torque_scale=torque_scale)
    c = torque_scale * half_width * friction
    expected = 1.0 / math.sqrt(1.0 + (friction ** -2 + c ** -2) / 4.0)
    assert gws_epsilon(grasp) == pytest.approx(expected, rel=1e-12)


def test_gws_epsilon_bounds_the_hull_epsilon():
    # hull <= GWS <= k * conv({0} u hull) = k * hull for a closure grasp of k contacts.
    for grasp in (tripod(0.5), planar_triangle(0.3), seven_frictionless(),
                  antipodal_pair(model='soft_finger', torsional_friction=0.02)):
        hull_epsilon = evaluate_grasp(grasp, 4).epsilon
        value = gws_epsilon(grasp, 4)
        assert hull_epsilon * (1 - 1e-9) <= value <= grasp.num_contacts * hull_epsilon * (1 + 1e-9)


def test_gws_epsilon_is_zero_without_closure():
    assert gws_epsilon(antipodal_pair()) == 0.0
    assert gws_epsilon(planar_pair(0.5, 1.0, 1.5)) == 0.0


def test_gws_epsilon_is_invariant_under_rigid_motion():
    rotation = random_rotation(np.random.default_rng(9))
    grasp = tripod(0.6)
    moved = grasp.moved(rotation, [1.0, 2.0, 3.0])
    assert gws_epsilon(moved, 4) == pytest.approx(gws_epsilon(grasp, 4), rel=1e-9)


# --- the exhaustive reference grasp search ------------------------------------------------

def brute_force_scores(candidates, fingers, metric, **kwargs):
    """Every combination's score, evaluated here directly (closure ones only)."""
    scores = {}
    for indices in itertools.combinations(range(len(candidates)), fingers):
        quality = evaluate_grasp(Grasp([candidates[i] for i in indices], **kwargs), 4)
        if quality.force_closure:
            scores[indices] = getattr(quality, metric)
    return scores


@pytest.mark.parametrize('metric', ['epsilon', 'volume'])
def test_ranking_is_every_closure_combination_sorted_best_first(metric):
    candidates = ring_candidates(7, jitter=0.3, seed=1)
    ranked = rank_grasps_exhaustive(candidates, fingers=3, cone_edges=4, metric=metric,
                                    max_grasps=100)
    expected = brute_force_scores(candidates, 3, metric)
    assert expected, 'the fixture must contain closure grasps'
    assert {tuple(sorted(r.contact_indices)) for r in ranked} == set(expected)
    scores = [r.score for r in ranked]
    assert scores == sorted(scores, reverse=True)
    for item in ranked:
        assert item.score == pytest.approx(expected[tuple(sorted(item.contact_indices))],
                                           rel=1e-12)
        assert item.score == getattr(item.quality, metric)
        assert item.quality.force_closure
        # The canonical contact order: by object-frame position, x first.
        positions = [tuple(c.position) for c in item.grasp.contacts]
        assert positions == sorted(positions)
        assert len(set(item.contact_indices)) == 3
        for index, contact in zip(item.contact_indices, item.grasp.contacts):
            assert contact is candidates[index]


def test_not_all_combinations_are_in_closure_and_those_are_dropped():
    # Three adjacent candidates on a ring of 9 (40 degrees apart) push the same way.
    candidates = ring_candidates(9, friction=0.3)
    ranked = rank_grasps_exhaustive(candidates, fingers=3, cone_edges=4, max_grasps=1000)
    assert (0, 1, 2) not in {tuple(sorted(r.contact_indices)) for r in ranked}
    assert (0, 3, 6) in {tuple(sorted(r.contact_indices)) for r in ranked}
    assert 0 < len(ranked) < 84


def test_max_grasps_cuts_the_sorted_list():
    candidates = ring_candidates(7, jitter=0.3, seed=2)
    full = rank_grasps_exhaustive(candidates, cone_edges=4, max_grasps=1000)
    assert len(full) > 3
    for cut in (1, 2, 3):
        head = rank_grasps_exhaustive(candidates, cone_edges=4, max_grasps=cut)
        assert [r.contact_indices for r in head] == [r.contact_indices for r in full[:cut]]


def test_ties_of_exact_duplicates_are_broken_by_sorted_contact_indices():
    # Duplicated candidates give exactly equal scores and equal position keys: (0, 1, 2),
    # (0, 1, 5), ..., (3, 4, 5) are all the same tripod, so the sorted indices decide.
    base = ring_candidates(3)
    candidates = base + base
    ranked = rank_grasps_exhaustive(candidates, fingers=3, cone_edges=4, max_grasps=100)
    best = [r for r in ranked if r.score == ranked[0].score]
    assert len(best) > 1
    indices = [tuple(sorted(r.contact_indices)) for r in best]
    assert indices == sorted(indices)
    assert indices[0] == (0, 1, 2)


def test_centre_of_mass_and_torque_scale_are_passed_to_every_grasp():
    candidates = ring_candidates(5)
    center = [0.01, -0.01, 0.0]
    ranked = rank_grasps(candidates, 3, center_of_mass=center, torque_scale=20.0,
                         cone_edges=4, max_grasps=3)
    for item in ranked:
        np.testing.assert_array_equal(item.grasp.center_of_mass, center)
        assert item.grasp.torque_scale == 20.0
        expected = evaluate_grasp(Grasp(item.grasp.contacts, center, 20.0), 4)
        assert item.score == expected.epsilon


def test_rank_grasps_equals_the_exhaustive_reference():
    candidates = ring_candidates(6, jitter=0.2, seed=3)
    fast = rank_grasps(candidates, cone_edges=4, max_grasps=5)
    slow = rank_grasps_exhaustive(candidates, cone_edges=4, max_grasps=5)
    assert [r.contact_indices for r in fast] == [r.contact_indices for r in slow]
    assert [r.score for r in fast] == [r.score for r in slow]


def test_planar_and_soft_finger_searches():
    planar = list(planar_triangle(0.3).contacts)
    ranked = rank_grasps(planar, fingers=2)
    assert ranked == []  # no pair of these three is antipodal enough
    assert [sorted(r.contact_indices) for r in rank_grasps(planar, fingers=3)] == [[0, 1, 2]]
    soft = list(antipodal_pair(model='soft_finger', torsional_friction=0.01).contacts)
    assert [sorted(r.contact_indices) for r in rank_grasps(soft, fingers=2, cone_edges=4)] \
        == [[0, 1]]
    hard = list(antipodal_pair().contacts)
    assert rank_grasps(hard, fingers=2) == []


def test_fewer_candidates_than_fingers_or_none_give_an_empty_list():
    assert rank_grasps(list(tripod().contacts), fingers=4) == []
    assert rank_grasps([], fingers=3) == []
    assert rank_grasps([], fingers=3, center_of_mass=[0.0, 0.0, 0.0]) == []


def test_ranked_grasp_is_frozen():
    item = rank_grasps(list(tripod().contacts), cone_edges=4)[0]
    assert isinstance(item, RankedGrasp)
    with pytest.raises(dataclasses.FrozenInstanceError):
        item.score = 0.0


@pytest.mark.parametrize('kwargs, field', [
    ({'fingers': 0}, 'fingers'),
    ({'fingers': 2.5}, 'fingers'),
    ({'fingers': True}, 'fingers'),
    ({'max_grasps': 0}, 'max_grasps'),
    ({'max_grasps': '3'}, 'max_grasps'),
    ({'metric': 'ferrari_canny'}, 'metric'),
    ({'cone_edges': 2}, 'cone_edges'),
    ({'cone_edges': 'eight'}, 'cone_edges'),
    ({'torque_scale': 0.0}, 'torque_scale'),
    ({'torque_scale': float('inf')}, 'torque_scale'),
    ({'center_of_mass': [0.0, 0.0]}, 'center_of_mass'),
    ({'center_of_mass': [np.nan, 0.0, 0.0]}, 'center_of_mass'),
])
def test_search_invalid_arguments_name_the_field(kwargs, field):
    with pytest.raises(InvalidInputError, match=field):
        rank_grasps_exhaustive(list(tripod().contacts), **kwargs)
    with pytest.raises(InvalidInputError, match=field):
        rank_grasps(list(tripod().contacts), **kwargs)


def test_search_invalid_candidates_name_the_field():
    with pytest.raises(InvalidInputError, match='candidates'):
        rank_grasps(5)
    with pytest.raises(InvalidInputError, match=r'candidates\[1\]'):
        rank_grasps([tripod().contacts[0], 'not a contact'])
    with pytest.raises(InvalidInputError, match='candidates'):
        rank_grasps([tripod().contacts[0], planar_triangle().contacts[0]])


def test_closure_lp_settles_when_the_simplex_ends_undecided():
    # HiGHS's dual simplex reports 'model_status is Unknown' on this soft-finger triple; the
    # origin is 0.119 R outside the hull (qhull's facet offsets and an NNLS fit agree), so the
    # answer must be a clean 'not in closure', not an error.
    mu, gamma = 0.3352831436186212, 0.23514831774228795
    contacts = [
        Contact([-0.25427170985873676, -0.03221964446637825, 0.9665959818227958],
                [0.16939845121239128, 0.02784324935433548, -0.9851542611145908],
                mu, 'soft_finger', gamma),
        Contact([-0.6801814232825147, -0.4741369170104961, 0.5590594023439321],
                [0.272443779517146, 0.4245884175867018, -0.8634228759151761],
                mu, 'soft_finger', gamma),
        Contact([0.6256685585135735, -0.26705145604092806, -0.7329545516019171],
                [-0.7824491318171125, 0.4797364371304673, 0.39702179664095544],
                mu, 'soft_finger', gamma),
    ]
    grasp = Grasp(contacts, [0.08523684434619112, -0.11244972769378045, 0.040217608333137006],
                  2.8143924063672707)
    quality = evaluate_grasp(grasp, 6)
    assert not quality.force_closure
    assert quality.epsilon == 0.0
    wrenches, _ = primitive_wrenches(grasp, 6)
    unit = wrenches / np.linalg.norm(wrenches, axis=1).max()
    assert ConvexHull(unit).equations[:, -1].max() > 0.1

"""The planner's force targets: the node's friction_margin, min_normal_force, optimum tolerance."""

from grasp_planner.core import Contact
from grasp_planner.core.force_stiffness import critical_stiffness
from grasp_planner.planning.planner import PlanStatus
import numpy as np
import pytest
from test_planner import NOW, planner_with

#: Candidates on a tilted, irregular ring: grasps whose exact optimum is not unique.
RNG = np.random.default_rng(19)


def irregular_ring(count=8, radius=0.04):
    contacts = []
    for angle in np.sort(RNG.uniform(0.0, 2.0 * np.pi, count)):
        outward = np.array([np.cos(angle), np.sin(angle), 0.3 * np.sin(3.0 * angle)])
        outward /= np.linalg.norm(outward)
        contacts.append(Contact(radius * outward, -outward))
    return contacts


CANDIDATES = irregular_ring()


def best_targets(contacts, **overrides):
    """World forces of the best grasp by contact position, and the plan."""
    result = planner_with(contacts, max_input_age=0.0, planning_timeout=60.0,
                          **overrides).plan(NOW)
    assert result.status is PlanStatus.PLANNED and result.has_contact_wrenches
    best = result.best
    order = np.lexsort(best.grasp.positions.T)
    return best.grasp.positions[order], best.force.world_forces[order], result


@pytest.mark.parametrize('seed', [1, 2])
def test_two_candidate_orders_give_the_same_targets(seed):
    order = np.random.default_rng(seed).permutation(len(CANDIDATES))
    positions, forces, _ = best_targets(CANDIDATES)
    shuffled_positions, shuffled_forces, _ = best_targets([CANDIDATES[i] for i in order])
    np.testing.assert_allclose(shuffled_positions, positions, atol=1e-12)
    np.testing.assert_allclose(shuffled_forces, forces, atol=1e-7)


def test_the_margin_and_the_minimum_change_the_targets_as_documented():
    *_, plain = best_targets(CANDIDATES, friction_margin=0.0, min_normal_force=0.0,
                             force_optimum_tolerance=0.0)
    *_, margins = best_targets(CANDIDATES, friction_margin=0.4, min_normal_force=5.0)
    assert margins.best.ranked.contact_indices == plain.best.ranked.contact_indices
    normals = plain.best.grasp.normals

    def cone_use(result):
        forces = result.best.force.world_forces
        normal = np.einsum('ij,ij->i', forces, normals)
        tangential = np.linalg.norm(forces - normal[:, None] * normals, axis=1)
        return normal, tangential / (0.5 * normal)

    exact_normal, exact_use = cone_use(plain)
    normal, use = cone_use(margins)
    assert np.max(exact_use) == pytest.approx(1.0, abs=1e-5)   # the exact optimum: on an edge
    assert np.all(use <= 0.6 * (1.0 + 1e-6))                   # inside (1 - 0.4) mu
    assert np.all(normal >= 5.0 * (1.0 - 1e-6)) and np.min(exact_normal) < 5.0
    # Both hold the same weight.
    np.testing.assert_allclose(margins.best.force.world_forces.sum(axis=0),
                               plain.best.force.world_forces.sum(axis=0), atol=1e-6)


def test_a_minimum_above_the_bound_is_a_force_infeasible_plan():
    result = planner_with(CANDIDATES, max_input_age=0.0, planning_timeout=60.0,
                          max_normal_force=0.5,
                          min_normal_force=1.0).plan(NOW)
    assert result.status is PlanStatus.FORCE_INFEASIBLE and result.grasps == ()
    assert result.reason == 'force_infeasible'


def test_grasps_whose_targets_need_a_stiffer_controller_are_published_last():
    def plan(stiffness):
        result = planner_with(CANDIDATES, max_input_age=0.0, planning_timeout=60.0,
                              fingertip_stiffness=stiffness).plan(NOW)
        assert result.status is PlanStatus.PLANNED and result.has_contact_wrenches
        needed = [critical_stiffness(g.grasp.positions, g.force.world_forces)
                  for g in result.grasps]
        return [g.ranked.contact_indices for g in result.grasps], needed

    ranked, needed = plan(0.0)                  # ranked order (the centre of mass is 0)
    # Half the stiffness at the median need: the grasps needing less first, in ranked order,
    # then the others, least need first.
    limit = float(np.median(needed))
    stable = [grasp for grasp, k in zip(ranked, needed) if k <= limit]
    rest = [grasp for _, grasp in sorted((k, i) for i, k in enumerate(needed) if k > limit)]
    order, published_needs = plan(2.0 * limit)
    assert order == stable + [ranked[i] for i in rest] != ranked
    assert published_needs[len(stable):] == sorted(published_needs[len(stable):])
    # A controller stiff enough for every grasp keeps the ranked order.
    assert plan(4.0 * max(needed))[0] == ranked

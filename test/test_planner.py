"""The ROS-free planner: inputs, planning, force re-optimization and the worker mailbox."""

import threading
import time

from grasp_factories import antipodal_pair, random_rotation, tripod
from grasp_planner.core import Contact
from grasp_planner.core.mesh import object_model_from_arrays
from grasp_planner.planning.parameters import from_values
from grasp_planner.planning.planner import (
    automatic_torque_scale,
    build_object_model,
    DEFAULT_OBJECT_MASS,
    GraspPlanner,
    ModelSource,
    object_mass_of,
    PlanKind,
    PlanningWorker,
    PlanStatus,
    sample_model_candidates,
    STANDARD_GRAVITY,
)
from mesh_fixtures import box_arrays, BOX_CENTER, box_volume
import numpy as np
import pytest

NS = 1_000_000_000
NOW = 100 * NS


def candidates_of(grasp):
    return list(grasp.contacts)


def ring(count, radius=0.05, height=0.0):
    """Candidates on a horizontal circle, normals toward the axis, t1 along +z."""
    contacts = []
    for angle in 2.0 * np.pi * np.arange(count) / count:
        outward = np.array([np.cos(angle), np.sin(angle), 0.0])
        contacts.append(Contact(radius * outward + [0.0, 0.0, height], -outward,
                                tangent=[0.0, 0.0, 1.0]))
    return contacts


def planner_with(contacts, rotation=np.eye(3), translation=np.zeros(3), **overrides):
    planner = GraspPlanner(from_values(overrides))
    planner.set_object_pose(rotation, translation, NOW)
    planner.set_candidates(contacts, NOW, in_world_frame=False)
    return planner


def world_wrenches(result):
    """(k, 6) wrenches each finger applies, world frame, and world contact positions."""
    pose = result.object_pose
    best = result.best
    forces = best.force.world_forces @ pose.rotation.T
    torques = best.force.world_torsion @ pose.rotation.T
    positions = best.grasp.positions @ pose.rotation.T + pose.translation
    return np.hstack([forces, torques]), positions


def assert_holds_weight(result, mass, rotation=np.eye(3), translation=np.zeros(3)):
    wrenches, positions = world_wrenches(result)
    weight = mass * STANDARD_GRAVITY
    np.testing.assert_allclose(wrenches[:, :3].sum(axis=0), [0.0, 0.0, weight], atol=1e-6)
    com = translation  # the centre of mass is the object-frame origin
    torque = (np.cross(positions - com, wrenches[:, :3]).sum(axis=0)
              + wrenches[:, 3:].sum(axis=0))
    np.testing.assert_allclose(torque, np.zeros(3), atol=1e-6)


def assert_inside_cones(result, friction):
    best = result.best
    for contact, force in zip(best.grasp.contacts, best.force.world_forces):
        normal = float(force @ contact.normal)
        tangential = np.linalg.norm(force - normal * contact.normal)
        assert normal >= -1e-9
        assert tangential <= friction * normal + 1e-6


def test_waits_for_a_pose_then_for_candidates():
    planner = GraspPlanner(from_values({}))
    result = planner.plan(NOW)
    assert result.status is PlanStatus.NO_OBJECT_POSE and result.reason == 'no_object_pose'
    planner.set_object_pose(np.eye(3), np.zeros(3), NOW)
    waiting = planner.plan(NOW)
    assert waiting.status is PlanStatus.NO_CANDIDATES and not waiting.grasps
    # No ranking was run: no torque scale or mass was chosen (/diagnostics shows 0).
    for early in (result, waiting):
        assert early.torque_scale == 0.0 and early.object_mass == 0.0


def test_tripod_is_planned_and_its_forces_hold_the_weight_inside_the_cones():
    result = planner_with(candidates_of(tripod(friction=0.5))).plan(NOW)
    assert result.status is PlanStatus.PLANNED and result.kind is PlanKind.PLAN
    assert len(result.grasps) == 1
    best = result.best
    assert best.ranked.quality.force_closure and best.ranked.score > 0.0
    assert sorted(best.ranked.contact_indices) == [0, 1, 2]
    assert result.has_contact_wrenches
    assert_holds_weight(result, 0.5)
    assert_inside_cones(result, 0.5)
    np.testing.assert_allclose(result.applied_wrench, [0, 0, 0.5 * STANDARD_GRAVITY, 0, 0, 0])
    assert result.message.startswith('1 force-closure grasp;')
    assert result.stamp_ns == NOW


def test_weight_is_held_under_a_non_identity_pose():
    rotation = random_rotation(np.random.default_rng(5))
    translation = np.array([0.3, -0.2, 0.8])
    result = planner_with(ring(5), rotation, translation, object_mass=1.2).plan(NOW)
    assert result.status is PlanStatus.PLANNED and result.grasps
    assert_holds_weight(result, 1.2, rotation, translation)
    assert_inside_cones(result, 0.5)


def test_grasps_are_ranked_best_first_with_at_most_max_grasps():
    result = planner_with(ring(7), max_grasps=4).plan(NOW)
    scores = [g.ranked.score for g in result.grasps]
    assert len(scores) == 4
    # Best first up to ties (scores within 1e-12 + 1e-9 |s|: a ring has exact ties).
    assert all(later <= earlier + 1e-12 + 1e-9 * abs(earlier)
               for earlier, later in zip(scores, scores[1:]))
    assert all(g.ranked.quality.force_closure for g in result.grasps)
    assert result.max_contact_forces().shape == (4,)
    assert np.all(result.score_extra_columns()['force_feasible'] == 1.0)


def test_two_hard_fingers_have_no_closure_but_two_soft_fingers_do():
    pair = candidates_of(antipodal_pair(friction=0.8))
    hard = planner_with(pair, fingers=2).plan(NOW)
    assert hard.status is PlanStatus.PLANNED
    assert hard.grasps == () and not hard.has_contact_wrenches
    assert hard.message.startswith('no force-closure grasp')
    soft = planner_with(pair, fingers=2, contact_model='soft_finger',
                        torsional_friction=0.01, friction_coefficient=0.8).plan(NOW)
    assert len(soft.grasps) == 1 and soft.has_contact_wrenches
    assert_holds_weight(soft, 0.5)


def test_fewer_candidates_than_fingers_plans_no_grasp():
    result = planner_with(ring(3), fingers=4).plan(NOW)
    assert result.status is PlanStatus.PLANNED and result.grasps == ()


def test_higher_friction_raises_the_score():
    planner = planner_with(ring(4))
    low = planner.plan(NOW).best.ranked.score
    planner.set_parameters(from_values({'friction_coefficient': 0.9}))
    high = planner.plan(NOW).best.ranked.score
    assert high > low > 0.0


def test_contact_parameters_come_from_the_parameters_not_the_candidates():
    frictionless = [Contact(c.position, c.normal, 0.0, 'frictionless') for c in ring(3)]
    result = planner_with(frictionless, friction_coefficient=0.7).plan(NOW)
    assert all(c.friction == 0.7 and c.model.value == 'hard_finger'
               for c in result.best.grasp.contacts)


def test_automatic_torque_scale_is_one_over_the_largest_candidate_radius():
    contacts = ring(3, radius=0.05) + [Contact([0.0, 0.0, 0.2], [0.0, 0.0, -1.0])]
    assert automatic_torque_scale(contacts, np.zeros(3)) == pytest.approx(5.0)
    assert planner_with(ring(3, radius=0.04)).plan(NOW).torque_scale == pytest.approx(25.0)
    assert planner_with(ring(3), torque_scale=2.0).plan(NOW).torque_scale == 2.0


def test_external_wrench_replaces_the_weight_and_reoptimizes_without_reranking():
    planner = planner_with(ring(5))
    first = planner.plan(NOW)
    push = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.05])
    planner.set_external_wrench(push, NOW + 1, in_world_frame=True)
    again = planner.reoptimize(NOW + 1)
    assert again.status is PlanStatus.PLANNED and again.kind is PlanKind.REOPTIMIZE
    assert again.grasps[0].ranked is first.grasps[0].ranked
    assert again.stamp_ns == NOW + 1
    np.testing.assert_allclose(again.applied_wrench, -push)
    wrenches, positions = world_wrenches(again)
    np.testing.assert_allclose(wrenches[:, :3].sum(axis=0), -push[:3], atol=1e-6)
    torque = np.cross(positions, wrenches[:, :3]).sum(axis=0) + wrenches[:, 3:].sum(axis=0)
    np.testing.assert_allclose(torque, -push[3:], atol=1e-6)


def test_object_frame_external_wrench_is_rotated_by_the_pose_only_when_in_world():
    rotation = random_rotation(np.random.default_rng(9))
    planner = planner_with(ring(4), rotation)
    wrench = np.array([0.0, 2.0, 0.0, 0.0, 0.0, 0.0])
    planner.set_external_wrench(wrench, NOW, in_world_frame=False)
    np.testing.assert_allclose(planner.plan(NOW).applied_wrench, -wrench, atol=1e-12)
    planner.set_external_wrench(wrench, NOW, in_world_frame=True)
    applied = planner.plan(NOW).applied_wrench
    np.testing.assert_allclose(rotation @ applied[:3], -wrench[:3], atol=1e-12)


def test_reoptimize_plans_in_full_after_new_candidates():
    planner = planner_with(ring(4))
    planner.plan(NOW)
    planner.set_candidates(ring(5), NOW, in_world_frame=False)
    assert planner.reoptimize(NOW).kind is PlanKind.PLAN
    assert GraspPlanner(from_values({})).reoptimize(NOW).status is PlanStatus.NO_OBJECT_POSE


def test_reoptimize_last_serves_the_published_plan_while_a_newer_one_is_pending():
    planner = planner_with(ring(4))
    first = planner.plan(NOW)
    assert first.plan_serial == 1
    assert planner.reoptimize_last(NOW, 0) is None  # nothing published yet
    # New candidates and a new pose: their plan is on its way; the wrench is answered now,
    # for the published grasp, with the latest pose.
    rotation = random_rotation(np.random.default_rng(4))
    planner.set_candidates(ring(6), NOW + 1, in_world_frame=False)
    planner.set_object_pose(rotation, np.array([0.1, 0.0, 0.2]), NOW + 2)
    push = np.array([0.5, 0.0, -3.0, 0.0, 0.01, 0.0])
    planner.set_external_wrench(push, NOW + 3, in_world_frame=True)
    served = planner.reoptimize_last(NOW + 3, first.plan_serial)
    assert served.status is PlanStatus.PLANNED and served.kind is PlanKind.REOPTIMIZE
    assert served.plan_serial == 1 and served.grasps[0].ranked is first.grasps[0].ranked
    assert served.object_pose.stamp_ns == NOW + 2 and served.stamp_ns == NOW + 3
    wrenches, positions = world_wrenches(served)
    np.testing.assert_allclose(wrenches[:, :3].sum(axis=0), -push[:3], atol=1e-6)
    com = np.array([0.1, 0.0, 0.2])
    torque = np.cross(positions - com, wrenches[:, :3]).sum(axis=0) + wrenches[:, 3:].sum(0)
    np.testing.assert_allclose(torque, -push[3:], atol=1e-6)
    # The worker's path plans the new inputs; until the node publishes plan 2, plan 1 is
    # still served, and plan 2 is too.
    second = planner.reoptimize(NOW + 3)
    assert second.kind is PlanKind.PLAN and second.plan_serial == 2
    assert planner.reoptimize_last(NOW + 3, 1) is not None
    assert planner.reoptimize_last(NOW + 3, 2).plan_serial == 2
    planner.plan(NOW + 3)
    assert planner.reoptimize_last(NOW + 3, 1) is None  # two plans later


def test_reoptimize_last_matches_the_workers_reoptimization():
    planner = planner_with(ring(5))
    planner.plan(NOW)
    planner.set_external_wrench([1.0, 0.0, -2.0, 0.0, 0.0, 0.02], NOW + 1, in_world_frame=True)
    fast = planner.reoptimize_last(NOW + 1, 1)
    slow = planner.reoptimize(NOW + 1)
    assert fast.kind is slow.kind is PlanKind.REOPTIMIZE
    np.testing.assert_array_equal(fast.grasps[0].force.forces, slow.grasps[0].force.forces)
    assert fast.stamp_ns == slow.stamp_ns and fast.message == slow.message


def test_reoptimize_last_serves_nothing_after_a_parameter_change_or_a_failed_plan():
    planner = planner_with(ring(5))
    planner.plan(NOW)
    planner.set_parameters(from_values({'friction_coefficient': 0.8}))
    assert planner.reoptimize_last(NOW, 1) is None  # the worker replans first
    planner.set_parameters(from_values({}))
    assert planner.reoptimize_last(NOW, 1) is not None
    planner.set_parameters(from_values({'max_combinations': 3}))
    assert planner.plan(NOW).status is PlanStatus.TOO_MANY_COMBINATIONS
    planner.set_parameters(from_values({}))
    assert planner.reoptimize_last(NOW, 1) is None


def test_reoptimize_last_reports_an_infeasible_wrench_without_dropping_the_plan():
    planner = planner_with(ring(3), max_normal_force=5.0)
    planner.plan(NOW)
    planner.set_external_wrench([0.0, 0.0, -1000.0, 0.0, 0.0, 0.0], NOW, in_world_frame=True)
    assert planner.reoptimize_last(NOW, 1).status is PlanStatus.FORCE_INFEASIBLE
    planner.set_external_wrench([0.0, 0.0, -1.0, 0.0, 0.0, 0.0], NOW, in_world_frame=True)
    assert planner.reoptimize_last(NOW, 1).has_contact_wrenches


def test_force_parameters_keep_the_ranking():
    # The publishing order of fingertip_stiffness depends on the forces: ranked order only.
    planner = planner_with(ring(5), fingertip_stiffness=0.0)
    first = planner.plan(NOW)
    planner.set_parameters(from_values({'object_mass': 2.0, 'force_objective':
                                        'min_sum_squares', 'fingertip_stiffness': 0.0}))
    second = planner.plan(NOW)
    assert [g.ranked for g in second.grasps] == [g.ranked for g in first.grasps]
    assert_holds_weight(second, 2.0)


def test_infeasible_forces_are_not_planned_and_say_so_with_the_timing():
    result = planner_with(ring(3), max_normal_force=0.1).plan(NOW)
    assert result.status is PlanStatus.FORCE_INFEASIBLE
    assert result.reason == 'force_infeasible' and result.grasps == ()
    assert 'infeasible after' in result.message and 'no new contact wrenches' in result.message
    assert result.planning_time > 0.0 and result.combinations == 1


def test_an_infeasible_reoptimization_keeps_the_last_plan():
    planner = planner_with(ring(3), max_normal_force=5.0)
    first = planner.plan(NOW)
    assert first.status is PlanStatus.PLANNED and first.has_contact_wrenches
    planner.set_external_wrench([0.0, 0.0, -1000.0, 0.0, 0.0, 0.0], NOW, in_world_frame=True)
    refused = planner.reoptimize(NOW)
    assert refused.status is PlanStatus.FORCE_INFEASIBLE and refused.grasps == ()
    planner.set_external_wrench([0.0, 0.0, -1.0, 0.0, 0.0, 0.0], NOW, in_world_frame=True)
    again = planner.reoptimize(NOW)
    assert again.kind is PlanKind.REOPTIMIZE and again.has_contact_wrenches
    assert again.grasps[0].ranked is first.grasps[0].ranked


def test_too_many_combinations_are_not_searched():
    result = planner_with(ring(10), max_combinations=119).plan(NOW)
    assert result.status is PlanStatus.TOO_MANY_COMBINATIONS and result.grasps == ()
    assert 'C(10, 3) = 120 combinations, more than max_combinations 119' in result.message
    assert result.combinations == 120
    assert planner_with(ring(5), max_combinations=10).plan(NOW).status is PlanStatus.PLANNED


def test_without_a_model_object_mass_zero_is_the_default_mass():
    result = planner_with(ring(3)).plan(NOW)
    assert result.object_mass == DEFAULT_OBJECT_MASS
    assert_holds_weight(result, DEFAULT_OBJECT_MASS)
    assert object_mass_of(from_values({'object_mass': 2.0}), None) == (2.0, 'parameter')


@pytest.mark.parametrize('object_mass, expected', [(0.3, 0.3), (2.5, 2.5), (0.0, None)])
def test_a_built_model_takes_object_mass_when_positive_else_density_times_volume(
        object_mass, expected):
    vertices, faces = box_arrays()
    params = from_values({'object_mass': object_mass, 'object_density': 500.0})
    model, notes = build_object_model(ModelSource('message', 'box', vertices, faces), params)
    assert model.mass == pytest.approx(500.0 * box_volume() if expected is None else expected)
    assert notes == []


# With an object model (a box whose centre is away from the object-frame origin).

def box_model(**kwargs):
    vertices, faces = box_arrays()
    return object_model_from_arrays(vertices, faces, **({'density': 1000.0} | kwargs))


def ring_about(center, count=4, radius=0.03):
    return [Contact(c.position + center, c.normal, tangent=c.tangent)
            for c in ring(count, radius)]


def test_the_object_model_gives_centre_of_mass_mass_and_torque_scale():
    model = box_model()
    planner = planner_with(ring_about(model.center_of_mass))
    planner.set_object_model(model)
    result = planner.plan(NOW)
    assert result.status is PlanStatus.PLANNED and result.grasps
    assert result.object_mass == pytest.approx(1000.0 * box_volume())
    assert result.torque_scale == pytest.approx(1.0 / model.radius)
    np.testing.assert_allclose(planner.center_of_mass, BOX_CENTER, atol=1e-12)
    np.testing.assert_allclose(result.best.grasp.center_of_mass, BOX_CENTER, atol=1e-12)
    wrenches, positions = world_wrenches(result)
    weight = result.object_mass * STANDARD_GRAVITY
    np.testing.assert_allclose(wrenches[:, :3].sum(axis=0), [0.0, 0.0, weight], atol=1e-6)
    torque = np.cross(positions - np.array(BOX_CENTER), wrenches[:, :3]).sum(axis=0)
    np.testing.assert_allclose(torque, np.zeros(3), atol=1e-6)
    planner.set_parameters(from_values({'object_mass': 1.5, 'torque_scale': 3.0}))
    explicit = planner.plan(NOW)
    assert (explicit.object_mass, explicit.torque_scale) == (1.5, 3.0)


def test_candidates_are_sampled_on_the_model_until_topic_candidates_arrive():
    model = box_model()
    planner = GraspPlanner(from_values({'mesh_candidates': 8, 'mesh_seed': 1}))
    planner.set_object_pose(np.eye(3), np.zeros(3), NOW)
    planner.set_object_model(model)
    result = planner.plan(NOW)
    assert result.status is PlanStatus.PLANNED and result.candidates_source == 'object_model'
    assert result.combinations == 56 and result.grasps
    low, high = model.bounds
    for grasp in result.grasps:
        for contact in grasp.grasp.contacts:
            p = contact.position
            assert np.all(p >= low - 1e-9) and np.all(p <= high + 1e-9)
            on_face = np.isclose(p, low, atol=1e-9) | np.isclose(p, high, atol=1e-9)
            assert on_face.any()
    # The same seed gives the same candidates: the cached ranking is kept.
    assert planner.plan(NOW).grasps[0].ranked is result.grasps[0].ranked
    planner.set_candidates(ring(3), NOW, in_world_frame=False)
    assert planner.plan(NOW).candidates_source == 'topic'
    planner.set_candidates([], NOW, in_world_frame=False)
    empty = planner.plan(NOW)
    assert empty.status is PlanStatus.PLANNED and empty.grasps == ()  # topics win, even empty


def test_two_fingers_get_antipodal_pairs_from_the_model():
    params = from_values({'fingers': 2, 'contact_model': 'soft_finger',
                          'torsional_friction': 0.01, 'mesh_candidates': 6})
    model = box_model()
    contacts = sample_model_candidates(model, params)
    assert len(contacts) == 6
    for first, second in zip(contacts[::2], contacts[1::2]):
        np.testing.assert_allclose(first.normal, -second.normal, atol=1e-9)
    planner = GraspPlanner(params)
    planner.set_object_pose(np.eye(3), np.zeros(3), NOW)
    planner.set_object_model(model)
    result = planner.plan(NOW)
    assert result.status is PlanStatus.PLANNED and result.has_contact_wrenches
    assert result.candidates_source == 'object_model'


def test_stale_inputs_are_not_planned_unless_the_clock_is_zero():
    planner = planner_with(ring(3))
    later = NOW + 2 * NS
    result = planner.plan(later)
    assert result.status is PlanStatus.STALE_INPUT and result.reason == 'stale_object_pose'
    assert planner.plan(0).status is PlanStatus.PLANNED
    planner.set_parameters(from_values({'max_input_age': 0.0}))
    assert planner.plan(later).status is PlanStatus.PLANNED


def test_object_frame_candidates_never_age_but_world_frame_ones_do():
    planner = planner_with(ring(3))
    planner.set_object_pose(np.eye(3), np.zeros(3), NOW + 5 * NS)
    assert planner.plan(NOW + 5 * NS).status is PlanStatus.PLANNED
    planner.set_candidates(ring(3), NOW, in_world_frame=True)
    assert planner.plan(NOW + 5 * NS).reason == 'stale_candidates'
    ages = planner.input_ages(NOW + 5 * NS)
    assert ages == {'object_pose': 0.0, 'candidates': 5.0, 'external_wrench': None}
    assert planner.input_ages(0)['object_pose'] is None


def test_a_plan_slower_than_the_timeout_is_discarded():
    planner = planner_with(ring(6), planning_timeout=0.001)
    result = planner.plan(NOW)
    assert result.status is PlanStatus.TIMEOUT and result.reason == 'planning_timeout'
    assert result.grasps == ()


def test_the_stamp_is_the_newest_input_stamp_or_now_when_unstamped():
    planner = planner_with(ring(3))
    planner.set_external_wrench(np.zeros(6), NOW + 7, in_world_frame=True)
    assert planner.plan(NOW + 7).stamp_ns == NOW + 7
    unstamped = GraspPlanner(from_values({'max_input_age': 0.0}))
    unstamped.set_object_pose(np.eye(3), np.zeros(3), 0)
    unstamped.set_candidates(ring(3), 0, in_world_frame=False)
    assert unstamped.plan(NOW).stamp_ns == NOW


# The worker mailbox.

class GatedJob:
    """A job that blocks until released, recording the kinds it ran."""

    def __init__(self):
        self.kinds = []
        self.started = threading.Event()
        self.release = threading.Event()

    def __call__(self, kind):
        self.kinds.append(kind)
        self.started.set()
        assert self.release.wait(10.0)
        if kind == 'boom':
            raise RuntimeError('boom')
        return len(self.kinds)


def test_requests_during_a_job_collapse_into_one_plan():
    job = GatedJob()
    worker = PlanningWorker(job)
    worker.start()
    try:
        first = worker.request(PlanKind.REOPTIMIZE)
        assert job.started.wait(10.0)
        assert worker.busy
        waiting = [worker.request(PlanKind.REOPTIMIZE), worker.request(PlanKind.PLAN),
                   worker.request(PlanKind.REOPTIMIZE)]
        job.release.set()
        assert first.result(timeout=10.0) == 1
        assert [f.result(timeout=10.0) for f in waiting] == [2, 2, 2]
        assert job.kinds == [PlanKind.REOPTIMIZE, PlanKind.PLAN]
        assert worker.stats() == {'requests': 4, 'jobs': 2, 'superseded': 2}
    finally:
        assert worker.stop(timeout=10.0)


def test_a_failing_job_reports_through_the_future_and_the_worker_survives():
    job = GatedJob()
    job.release.set()
    worker = PlanningWorker(job)
    worker.start()
    try:
        with pytest.raises(RuntimeError, match='boom'):
            worker.request('boom').result(timeout=10.0)
        assert worker.request(PlanKind.PLAN).result(timeout=10.0) == 2
    finally:
        assert worker.stop(timeout=10.0)


def test_stop_cancels_waiting_requests_and_refuses_new_ones():
    job = GatedJob()
    worker = PlanningWorker(job)
    worker.start()
    running = worker.request(PlanKind.PLAN)
    assert job.started.wait(10.0)
    waiting = worker.request(PlanKind.PLAN)
    stopper = threading.Thread(target=worker.stop, kwargs={'timeout': 10.0})
    stopper.start()
    deadline = time.monotonic() + 10.0
    while not worker.stopping and time.monotonic() < deadline:
        time.sleep(0.001)
    job.release.set()
    stopper.join(10.0)
    assert running.result(timeout=10.0) == 1
    assert waiting.cancelled()
    assert worker.request(PlanKind.PLAN).cancelled()
    assert job.kinds == [PlanKind.PLAN]


def test_the_timeout_stops_the_search_itself():
    # C(24, 3) = 2024 combinations cannot all be bounded and evaluated within 1 ms: the search
    # is cancelled from inside (its should_stop hook), not only discarded after it finished.
    planner = planner_with(ring(24), planning_timeout=0.001)
    result = planner.plan(NOW)
    assert result.status is PlanStatus.TIMEOUT and result.reason == 'planning_timeout'
    assert result.message.startswith('search stopped after')
    assert result.grasps == ()

"""
The node's robust metrics and grasp bandit through real topics (docs/robust.md).

Reuses the in-process harness of test_node.py: the node and a peer in a Context of their own.
"""

import json

from grasp_planner.core import Contact, Grasp, rank_grasps
from grasp_planner.core.ordering import canonical_contacts
from grasp_planner.core.robust import robust_rerank, Uncertainty
from grasp_planner.planning.bandit import BanditStateError, grasp_distance
from grasp_planner.planning.parameters import from_values
from grasp_planner.planning.planner import GraspPlanner, ROBUST_SEED
from grasp_planner.ros.node import GraspPlannerNode
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Bool
from test_node import WAIT, wait_until

TORQUE_SCALE = 20.0
ROBUST = {'planning_timeout': 60.0, 'torque_scale': TORQUE_SCALE, 'robust_samples': 8,
          'robust_pool': 4, 'max_grasps': 4, 'position_std': 0.003, 'normal_std': 0.2,
          'friction_std': 0.2}


def ring_contacts(radius=0.05):
    """Six contacts around a circle at irregular angles (no ties between grasps)."""
    contacts = []
    for angle in np.radians([0.0, 47.0, 115.0, 172.0, 236.0, 301.0]):
        outward = np.array([np.cos(angle), np.sin(angle), 0.0])
        contacts.append(Contact(radius * outward, -outward, tangent=[0.0, 0.0, 1.0]))
    return contacts


def label_of(msg):
    return msg.layout.dim[1].label.split(',')


def table_of(msg):
    columns = label_of(msg)
    data = np.array(msg.data).reshape(-1, len(columns))
    return {name: data[:, i] for i, name in enumerate(columns)}


def test_switching_to_a_robust_metric_publishes_probabilities_of_closure(harness):
    h = harness(ROBUST)
    h.publish_pose()
    candidates = ring_contacts()
    h.publish_candidates(candidates)
    nominal = h.wait_for('grasp_scores', predicate=lambda m: len(m.data) > 0)
    assert 'p_force_closure' not in label_of(nominal)
    h.settle()
    seen = h.count('grasp_scores')
    client = AsyncParameterClient(h.peer, 'grasp_planner')
    assert client.wait_for_services(timeout_sec=WAIT)
    future = client.set_parameters([Parameter('quality_metric', value='p_force_closure')])
    assert wait_until(future.done)
    assert future.result().results[0].successful
    robust = table_of(h.wait_for('grasp_scores', after=seen))
    assert label_of(h.received['grasp_scores'][-1])[-3:] == ['p_force_closure', 'p_low',
                                                             'p_high']
    np.testing.assert_array_equal(robust['score'], robust['p_force_closure'])
    assert np.all(np.diff(robust['p_force_closure']) <= 0.0)
    assert np.all(robust['p_low'] <= robust['p_force_closure'])
    assert np.all(robust['p_force_closure'] <= robust['p_high'])
    # The same numbers as the core on the same grasps, noise model and the documented base
    # seed 0 (docs/node.md; the planner indexes the candidates in their canonical order).
    pool = rank_grasps(canonical_contacts(candidates), fingers=3, torque_scale=TORQUE_SCALE,
                       max_grasps=4)
    assert ROBUST_SEED == 0
    expected = robust_rerank(pool, Uncertainty(0.003, 0.2, 0.2), 8, 0)
    np.testing.assert_array_equal(robust['p_force_closure'],
                                  [g.robust.p_force_closure for g in expected])
    np.testing.assert_allclose(robust['epsilon'], [g.quality.epsilon for g in expected],
                               rtol=1e-12)


def published_best_positions(h):
    contacts = h.wait_for('grasp_contacts', predicate=lambda m: len(m.poses) > 0)
    return np.array([[p.position.x, p.position.y, p.position.z] for p in contacts.poses[:3]])


def test_an_outcome_updates_the_persisted_bandit_state(harness, tmp_path):
    path = tmp_path / 'ring.json'
    h = harness({**ROBUST, 'bandit_enabled': True, 'bandit_state_file': str(path)})
    outcome_pub = h.peer.create_publisher(Bool, '/grasp_planner/grasp_outcome', 10)
    assert wait_until(lambda: outcome_pub.get_subscription_count() > 0)
    # Nothing published yet: an outcome has no grasp to apply to, it is ignored and counted.
    outcome_pub.publish(Bool(data=True))
    assert wait_until(lambda: h.node.rejections.snapshot().get(
        'grasp_outcome_no_pending_grasp') == 1)
    h.publish_pose()
    h.publish_candidates(ring_contacts())
    h.wait_for('grasp_scores', predicate=lambda m: len(m.data) > 0)
    h.settle()
    best = published_best_positions(h)
    seen = h.count('grasp_contacts')
    outcome_pub.publish(Bool(data=False))
    assert wait_until(path.exists), 'the outcome was not persisted'
    state = json.loads(path.read_text())
    tried = [arm for arm in state['arms'] if arm['failures'] + arm['successes'] > 0]
    assert len(tried) == 1 and (tried[0]['successes'], tried[0]['failures']) == (0, 1)
    assert grasp_distance(tried[0]['positions'], best) < 1e-9
    # The outcome released the choice: the node re-planned and committed to a grasp again.
    h.wait_for('grasp_contacts', after=seen)
    h.settle()
    assert h.node.planner.bandit().pending is not None
    # A restarted node reads the evidence back.
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = GraspPlannerNode(context=context, parameter_overrides=[
            Parameter('bandit_enabled', value=True),
            Parameter('bandit_state_file', value=str(path))])
        arm = node.planner.bandit().bandit.match(Grasp([Contact(p, -p) for p in best]))
        assert arm is not None and node.planner.bandit().bandit.arm(arm).failures == 1
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_a_corrupt_bandit_state_file_stops_the_node_at_start(tmp_path):
    path = tmp_path / 'state.json'
    path.write_text('{"schema": "something else"}')
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        with pytest.raises(BanditStateError, match='schema'):
            GraspPlannerNode(context=context, parameter_overrides=[
                Parameter('bandit_enabled', value=True),
                Parameter('bandit_state_file', value=str(path))])
    finally:
        rclpy.shutdown(context=context)
    assert path.read_text() == '{"schema": "something else"}'


def test_the_planner_publishes_the_bandit_choice_first_and_reoptimizes_it():
    # ROS-free: the planner object the node owns.
    params = from_values({**ROBUST, 'bandit_enabled': True, 'bandit_prior_strength': 0.0})
    planner = GraspPlanner(params, bandit_seed=3)
    planner.set_object_pose(np.eye(3), np.zeros(3), 0)
    planner.set_candidates(ring_contacts(), 0, False)
    reference = GraspPlanner(from_values({**ROBUST, 'quality_metric': 'epsilon'}))
    reference.set_object_pose(np.eye(3), np.zeros(3), 0)
    reference.set_candidates(ring_contacts(), 0, False)
    nominal = [g.ranked.contact_indices for g in reference.plan(0).grasps]
    firsts = set()
    for _ in range(8):
        result = planner.plan(0)
        chosen = result.grasps[0]
        assert planner.bandit().bandit.match(chosen.grasp) == planner.bandit().pending
        rest = [g.ranked.contact_indices for g in result.grasps[1:]]
        assert rest == [i for i in nominal if i != chosen.ranked.contact_indices]
        assert set(result.score_extra_columns()) >= {'p_force_closure', 'p_low', 'p_high'}
        firsts.add(chosen.ranked.contact_indices)
        assert planner.record_outcome(True) == 'recorded'
        assert planner.record_outcome(True) == 'no_pending_grasp'
    assert len(firsts) > 1, 'uniform priors and successes everywhere: the choice must vary'
    # A new external wrench re-solves the forces of the published (chosen) grasp.
    result = planner.plan(0)
    planner.set_external_wrench([0.0, 0.0, -3.0, 0.0, 0.0, 0.0], 0, False)
    again = planner.reoptimize(0)
    assert again.grasps[0].ranked is result.grasps[0].ranked
    np.testing.assert_allclose(again.grasps[0].force.world_forces.sum(axis=0), [0, 0, 3.0],
                               atol=1e-6)

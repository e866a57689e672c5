"""
The managed node grasp_planner_lifecycle_node: transitions through the lifecycle services.

Each test has its own Context; the transitions are requested as a lifecycle manager does, on
``~/change_state``, and every wait is bounded.
"""

import threading

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped
from grasp_planner.ros.executor import GraspPlannerExecutor
from grasp_planner.ros.lifecycle_node import GraspPlannerLifecycleNode
from grasp_planner.ros.node import INPUT_QOS, LATCHED_QOS
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from mesh_fixtures import write_box_stl
import msg_adapters
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, Header
from test_node import tripod_contacts, WAIT, wait_until

OURS = ('/grasp_planner/', '/diagnostics')


class LifecycleHarness:
    """A managed grasp_planner node, a peer with inputs, outputs and a lifecycle client."""

    def __init__(self, overrides=None):
        overrides = {'max_input_age': 60.0, **(overrides or {})}
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = GraspPlannerLifecycleNode(
            context=self.context, diagnostics_period=0.2,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.peer = rclpy.create_node('manager', context=self.context)
        self.lock = threading.Lock()
        self.wrenches, self.diagnostics = [], []
        self.peer.create_subscription(Float64MultiArray, '/grasp_planner/contact_wrenches',
                                      self._store(self.wrenches), LATCHED_QOS)
        self.peer.create_subscription(DiagnosticArray, '/diagnostics',
                                      self._store(self.diagnostics), 10)
        self.pose_pub = self.peer.create_publisher(PoseStamped, '/grasp_planner/object_pose',
                                                   INPUT_QOS)
        self.candidates_pub = self.peer.create_publisher(
            PoseArray, '/grasp_planner/contact_candidates', 10)
        self.change = self.peer.create_client(ChangeState, '/grasp_planner/change_state')
        self.get = self.peer.create_client(GetState, '/grasp_planner/get_state')
        # The executor of grasp_planner.ros.node.spin, which the lifecycle node's main uses.
        self.executor = GraspPlannerExecutor(num_threads=3, context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        assert self.change.wait_for_service(timeout_sec=WAIT)
        assert self.get.wait_for_service(timeout_sec=WAIT)

    def _store(self, store):
        def callback(msg):
            with self.lock:
                store.append(msg)
        return callback

    def call(self, client, request):
        future = client.call_async(request)
        assert wait_until(future.done), 'no reply from the lifecycle service'
        return future.result()

    def transition(self, transition_id):
        request = ChangeState.Request()
        request.transition.id = transition_id
        return self.call(self.change, request).success

    def state(self):
        return self.call(self.get, GetState.Request()).current_state.label

    def publish_inputs(self):
        stamp = self.peer.get_clock().now().to_msg()
        pose = PoseStamped(header=Header(frame_id='world', stamp=stamp))
        pose.pose.orientation.w = 1.0
        self.pose_pub.publish(pose)
        self.candidates_pub.publish(msg_adapters.contacts_to_pose_array(
            tripod_contacts(), Header(frame_id='object', stamp=stamp)))

    def wait_for_wrenches(self, after, predicate):
        def ready():
            with self.lock:
                found = [m for m in self.wrenches[after:] if predicate(m)]
            return found[-1] if found else None
        msg = wait_until(ready)
        assert msg is not None, f'no matching ~/contact_wrenches within {WAIT} s'
        return msg

    def diagnostics_state(self, state):
        def ready():
            with self.lock:
                for msg in reversed(self.diagnostics):
                    for status in msg.status:
                        values = {kv.key: kv.value for kv in status.values}
                        if status.hardware_id == 'grasp_planner' and values.get('state') == state:
                            return status
            return None
        status = wait_until(ready)
        assert status is not None, f'no diagnostics with state {state!r}'
        return status

    def our_entities(self):
        """Names of the node's topics and timers, besides parameter and lifecycle plumbing."""
        names = [p.topic_name for p in self.node.publishers] + [
            s.topic_name for s in self.node.subscriptions]
        names = [n for n in names if n.startswith(OURS) and not n.endswith('/transition_event')]
        services = [s.srv_name for s in self.node.services
                    if s.srv_name.endswith(('/plan', '/status'))]
        return sorted(names + services), len(list(self.node.timers))

    def close(self):
        self.executor.shutdown(timeout_sec=WAIT)
        # The spin thread leaves its wait set first (test_node.Harness.close says why).
        self.thread.join(WAIT)
        self.node.destroy_node()
        self.peer.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def lifecycle():
    made = []

    def make(overrides=None):
        made.append(LifecycleHarness(overrides))
        return made[-1]
    yield make
    for item in made:
        item.close()


def rows(msg):
    return msg_adapters.multiarray_to_contact_wrenches(msg).shape[0]


def test_configure_activate_deactivate_cleanup(lifecycle):
    h = lifecycle()
    assert h.state() == 'unconfigured'
    assert h.our_entities() == ([], 0)
    assert h.transition(Transition.TRANSITION_CONFIGURE)
    assert h.state() == 'inactive'
    configured = h.our_entities()
    # One timer (diagnostics); the stale-target check runs on a watchdog thread of its own.
    assert '/grasp_planner/contact_wrenches' in configured[0] and configured[1] == 1
    assert h.node._watchdog._thread.is_alive()
    status = h.diagnostics_state('inactive')
    assert status.level == b'\x01' and 'inactive' in status.message
    # Inactive: inputs are stored, nothing is planned or published.
    h.publish_inputs()
    assert wait_until(lambda: h.node.received.snapshot().get('contact_candidates'))
    assert not wait_until(lambda: h.wrenches, timeout=1.0)

    assert h.transition(Transition.TRANSITION_ACTIVATE)
    assert h.state() == 'active'
    # Activation plans on the inputs received while inactive.
    target = h.wait_for_wrenches(0, lambda m: rows(m) == 3)
    assert np.all(np.isfinite(msg_adapters.multiarray_to_contact_wrenches(target)))
    h.diagnostics_state('active')

    seen = len(h.wrenches)
    assert h.transition(Transition.TRANSITION_DEACTIVATE)
    assert h.state() == 'inactive'
    h.wait_for_wrenches(seen, lambda m: rows(m) == 0)  # withdrawn, latched empty
    h.diagnostics_state('inactive')
    seen = len(h.wrenches)
    h.publish_inputs()
    assert wait_until(lambda: h.node.received.snapshot().get('contact_candidates', 0) >= 2)
    assert not wait_until(lambda: len(h.wrenches) > seen, timeout=1.0)

    assert h.transition(Transition.TRANSITION_CLEANUP)
    assert h.state() == 'unconfigured'
    assert h.our_entities() == ([], 0)
    assert h.node.planning_idle and not h.node._worker._thread.is_alive()
    assert not h.node._watchdog._thread.is_alive()
    # And again, from scratch.
    assert h.transition(Transition.TRANSITION_CONFIGURE)
    assert h.transition(Transition.TRANSITION_ACTIVATE)
    h.publish_inputs()
    h.wait_for_wrenches(len(h.wrenches), lambda m: rows(m) == 3)


def test_configure_fails_on_a_bad_mesh_until_a_good_one_is_set(lifecycle, tmp_path):
    h = lifecycle({'object_mesh': str(tmp_path / 'missing.stl')})
    assert not h.transition(Transition.TRANSITION_CONFIGURE)
    assert h.state() == 'unconfigured' and h.our_entities() == ([], 0)
    # Parameters are validated while unconfigured too, and read at configure.
    [result] = h.node.set_parameters([Parameter('fingers', value=12)])
    assert not result.successful
    [result] = h.node.set_parameters([Parameter('object_mesh',
                                                value=write_box_stl(tmp_path / 'box.stl'))])
    assert result.successful
    assert h.transition(Transition.TRANSITION_CONFIGURE)
    assert h.node.planner.object_model is not None
    assert h.transition(Transition.TRANSITION_CLEANUP)


def test_configure_fails_on_a_broken_rule_until_a_set_repairs_it(lifecycle):
    # One node per test: two managed nodes of one name would both serve ~/change_state.
    bad = lifecycle({'sync_slop': 5.0, 'max_input_age': 1.0})
    assert not bad.transition(Transition.TRANSITION_CONFIGURE)
    assert bad.state() == 'unconfigured' and bad.our_entities() == ([], 0)
    [result] = bad.node.set_parameters([Parameter('sync_slop', value=0.05)])
    assert result.successful
    assert bad.transition(Transition.TRANSITION_CONFIGURE)
    assert bad.node.params.sync_slop == 0.05


def test_shutdown_from_active_withdraws_and_frees(lifecycle):
    h = lifecycle()
    assert h.transition(Transition.TRANSITION_CONFIGURE)
    assert h.transition(Transition.TRANSITION_ACTIVATE)
    h.publish_inputs()
    h.wait_for_wrenches(0, lambda m: rows(m) == 3)
    seen = len(h.wrenches)
    assert h.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert h.state() == 'finalized'
    h.wait_for_wrenches(seen, lambda m: rows(m) == 0)
    assert h.our_entities() == ([], 0)

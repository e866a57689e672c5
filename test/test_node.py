"""
The grasp_planner node in-process with real rclpy: each test has its own Context.

Inputs are published from a peer node, outputs received on latched subscriptions, and every
wait is bounded (WAIT seconds) and ends as soon as the awaited message is there.
"""

import pathlib
import threading
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
from grasp_planner.core import Contact
from grasp_planner.planning.parameters import InvalidParameterError, PARAMETER_NAMES
from grasp_planner.planning.planner import STANDARD_GRAVITY
from grasp_planner.ros.executor import GraspPlannerExecutor
from grasp_planner.ros.node import GraspPlannerNode, INPUT_QOS, LATCHED_QOS
from grasp_planner.ros.spin import run_node
import msg_adapters
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Float64MultiArray, Header
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'config'
WAIT = 10.0
MASS = 0.5
FRICTION = 0.5
OUTPUTS = {'ranked_grasps': PoseArray, 'grasp_contacts': PoseArray,
           'grasp_scores': Float64MultiArray, 'contact_wrenches': Float64MultiArray,
           'markers': MarkerArray}


def tripod_contacts(radius=0.05):
    contacts = []
    for angle in 2.0 * np.pi * np.arange(3) / 3.0:
        outward = np.array([np.cos(angle), np.sin(angle), 0.0])
        contacts.append(Contact(radius * outward, -outward, tangent=[0.0, 0.0, 1.0]))
    return contacts


def antipodal_contacts(half_width=0.04):
    return [Contact([half_width, 0.0, 0.0], [-1.0, 0.0, 0.0]),
            Contact([-half_width, 0.0, 0.0], [1.0, 0.0, 0.0])]


def rotation_about(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew


def wait_until(condition, timeout=WAIT):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.005)
    return condition()


class NodeLog:
    """
    The node's warnings as its console shows them (stderr, captured by pytest).

    The console handler writes each line as it is logged. /rosout (test_first_day.py reads it
    as a user would) goes through rcl's registry of one publisher per node name, which is
    process-wide: finalizing any node named grasp_planner unregisters the name for all of
    them. A fresh-clone CI run once received none of test_reliability's bad-input warnings on
    /rosout after its third case while the console printed every one.
    """

    def __init__(self, capfd):
        capfd.readouterr()  # only what is printed from now on counts
        self.capfd, self.text = capfd, ''

    def count(self, text):
        """Return how many WARN lines of the node containing text were printed so far."""
        self.text += self.capfd.readouterr().err
        return sum('[WARN]' in line and '[grasp_planner]' in line and text in line
                   for line in self.text.splitlines())

    def warned(self, text, timeout):
        """Return True once a WARN line of the node containing text was printed."""
        return wait_until(lambda: self.count(text) > 0, timeout=timeout)


class Harness:
    """
    A grasp_planner node and a peer node on one executor, in a Context of their own.

    The executor is the node's own (``grasp_planner.ros.node.spin`` uses it).
    """

    def __init__(self, overrides=None, args=None, **node_kwargs):
        # Generous input ages: a loaded test machine must not make inputs stale.
        overrides = {'max_input_age': 60.0, **(overrides or {})}
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=args)
        self.executor = GraspPlannerExecutor(num_threads=3, context=self.context)
        self.node = GraspPlannerNode(
            context=self.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
            **node_kwargs)
        self.peer = rclpy.create_node('peer', context=self.context)
        self.lock = threading.Condition()
        self.received = {name: [] for name in OUTPUTS}
        self.received['diagnostics'] = []
        for name, kind in OUTPUTS.items():
            self.subscribe(name, kind)
        self.peer.create_subscription(DiagnosticArray, '/diagnostics',
                                      self._collector('diagnostics'), 10)
        self.pose_pub = self.peer.create_publisher(PoseStamped, '/grasp_planner/object_pose',
                                                   INPUT_QOS)
        # A reliable publisher: the best-effort subscription accepts it too.
        self.candidates_pub = self.peer.create_publisher(
            PoseArray, '/grasp_planner/contact_candidates', 10)
        self.cloud_pub = None
        self.wrench_pub = self.peer.create_publisher(
            WrenchStamped, '/grasp_planner/external_wrench', 10)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        for publisher in (self.pose_pub, self.candidates_pub, self.wrench_pub):
            assert wait_until(lambda p=publisher: p.get_subscription_count() > 0)

    def subscribe(self, name, kind, store=None):
        callback = self._collector(name, store)
        return self.peer.create_subscription(kind, f'/grasp_planner/{name}', callback,
                                             LATCHED_QOS)

    def _collector(self, name, store=None):
        def collect(msg):
            with self.lock:
                (self.received[name] if store is None else store).append(msg)
        return collect

    def count(self, name):
        with self.lock:
            return len(self.received[name])

    def wait_for(self, name, after=0, predicate=None):
        """Return the newest message of an output once more than `after` arrived."""
        def ready():
            with self.lock:
                messages = self.received[name][after:]
            matching = [m for m in messages if predicate is None or predicate(m)]
            return matching[-1] if matching else None
        message = wait_until(ready)
        assert message is not None, f'no message on ~/{name} within {WAIT} s'
        return message

    def settle(self):
        """Wait until the node has planned on everything it received."""
        assert wait_until(lambda: self.node.planning_idle), 'the planner stayed busy'

    def plan_tripod(self):
        """Publish a pose and the tripod candidates; wait until they are planned."""
        self.publish_pose()
        self.publish_candidates(tripod_contacts())
        self.wait_for('contact_wrenches', predicate=lambda m: len(m.data))
        self.settle()

    def push(self, force_z, torque_z=0.0):
        """Publish a world-frame external wrench (force and torque along z)."""
        msg = WrenchStamped(header=Header(frame_id='world', stamp=self.stamp()))
        msg.wrench.force.z = force_z
        msg.wrench.torque.z = torque_z
        self.wrench_pub.publish(msg)

    def stamp(self):
        return self.peer.get_clock().now().to_msg()

    def publish_pose(self, rotation=np.eye(3), translation=np.zeros(3), stamp=None,
                     frame='world'):
        msg = PoseStamped(header=Header(frame_id=frame, stamp=stamp or self.stamp()))
        msg.pose = msg_adapters.transform_to_pose((rotation, translation))
        self.pose_pub.publish(msg)
        return msg

    def publish_candidates(self, contacts, frame='object', transform=None, stamp=None):
        header = Header(frame_id=frame, stamp=stamp or self.stamp())
        msg = msg_adapters.contacts_to_pose_array(contacts, header, transform)
        self.candidates_pub.publish(msg)
        return msg

    def call_plan(self):
        client = self.peer.create_client(Trigger, '/grasp_planner/plan')
        assert client.wait_for_service(timeout_sec=WAIT)
        future = client.call_async(Trigger.Request())
        assert wait_until(future.done), 'no reply from ~/plan'
        return future.result()

    def close(self):
        self.executor.shutdown(timeout_sec=WAIT)
        # The spin thread leaves its wait set first: a node destroyed while a wait set holds
        # it is finalized later, and rcl's /rosout publisher of a node name is dropped when
        # any node of that name is finalized, so a late one would silence the next test's node.
        self.thread.join(WAIT)
        self.node.destroy_node()
        self.peer.destroy_node()
        rclpy.shutdown(context=self.context)


def wrenches_of(msg):
    return msg_adapters.multiarray_to_contact_wrenches(msg)


def test_tripod_outputs_hold_the_weight_inside_the_cones(harness):
    h = harness()
    rotation = rotation_about([1.0, 2.0, 0.5], 0.7)
    translation = np.array([0.4, -0.1, 0.9])
    h.publish_pose(rotation, translation)
    start = time.perf_counter()
    h.publish_candidates(tripod_contacts())
    wrench_msg = h.wait_for('contact_wrenches', predicate=lambda m: len(m.data) > 0)
    latency = time.perf_counter() - start
    print(f'candidates -> contact_wrenches: {1000 * latency:.1f} ms')

    ranked = h.wait_for('ranked_grasps')
    contacts = h.wait_for('grasp_contacts')
    scores = msg_adapters.multiarray_to_scores(h.wait_for('grasp_scores'))
    markers = h.wait_for('markers')
    assert len(ranked.poses) == 1 and len(contacts.poses) == 3
    assert ranked.header == contacts.header
    assert ranked.header.frame_id == 'world'
    assert all(m.header.stamp == ranked.header.stamp for m in markers.markers)
    label = h.received['grasp_scores'][-1].layout.dim[1].label
    assert label.startswith('score,epsilon,volume,force_closure,max_contact_force')
    assert scores.force_closure.tolist() == [True] and scores.epsilon[0] > 0.0

    wrenches = wrenches_of(wrench_msg)
    assert wrenches.shape == (3, 6)
    assert np.all(np.isfinite(wrenches))
    np.testing.assert_allclose(wrenches[:, :3].sum(axis=0), [0, 0, MASS * STANDARD_GRAVITY],
                               atol=1e-6)
    positions = np.array([[p.position.x, p.position.y, p.position.z] for p in contacts.poses])
    torque = np.cross(positions - translation, wrenches[:, :3]).sum(axis=0)
    np.testing.assert_allclose(torque + wrenches[:, 3:].sum(axis=0), np.zeros(3), atol=1e-6)
    assert np.max(np.linalg.norm(wrenches[:, :3], axis=1)) == pytest.approx(
        scores.max_contact_force[0], rel=1e-6)
    for pose, wrench in zip(contacts.poses, wrenches):
        frame = msg_adapters.pose_to_transform(pose).rotation
        normal = frame[:, 2]
        along = float(wrench[:3] @ normal)
        assert along > 0.0
        assert np.linalg.norm(wrench[:3] - along * normal) <= FRICTION * along + 1e-6
    # The grasp frame's origin is the contacts' centroid.
    origin = ranked.poses[0].position
    np.testing.assert_allclose([origin.x, origin.y, origin.z], positions.mean(axis=0),
                               atol=1e-9)


def test_two_hard_fingers_publish_empty_outputs(harness):
    h = harness({'fingers': 2})
    h.publish_pose()
    h.publish_candidates(antipodal_contacts())
    ranked = h.wait_for('ranked_grasps')
    assert ranked.poses == []
    assert wrenches_of(h.wait_for('contact_wrenches')).shape == (0, 6)
    assert msg_adapters.multiarray_to_scores(h.wait_for('grasp_scores')).values.shape[0] == 0
    assert h.call_plan().message.startswith('no force-closure grasp')


def test_parameter_sets_are_validated_with_reasons(harness):
    h = harness()
    node = h.node
    cases = {
        'contact_model': ('sticky', 'contact_model: must be one of frictionless'),
        'friction_coefficient': (-1.0, 'friction_coefficient'),
        'fingers': (12, 'fingers'),
        'world_frame': ('map', 'read-only'),
        'torsional_friction': ('a lot', 'Wrong parameter type'),
    }
    for name, (value, reason) in cases.items():
        [result] = node.set_parameters([Parameter(name, value=value)])
        assert not result.successful, name
        assert reason in result.reason, result.reason
    [result] = node.set_parameters([Parameter('contact_model', value='soft_finger')])
    assert 'soft_finger needs torsional_friction > 0' in result.reason
    assert node.params.contact_model == 'hard_finger'
    # Both together pass the cross-field rule.
    result = node.set_parameters_atomically([Parameter('torsional_friction', value=0.01),
                                             Parameter('contact_model', value='soft_finger')])
    assert result.successful
    assert node.params.contact_model == 'soft_finger' and node.params.torsional_friction == 0.01
    # Through the parameter services, as `ros2 param set` does.
    client = AsyncParameterClient(h.peer, 'grasp_planner')
    assert client.wait_for_services(timeout_sec=WAIT)
    future = client.set_parameters([Parameter('quality_metric', value='ferrari_canny')])
    assert wait_until(future.done)
    [remote] = future.result().results
    assert not remote.successful and 'quality_metric: must be one of' in remote.reason
    descriptor = node.describe_parameter('fingers')
    assert descriptor.integer_range[0].to_value == 8 and descriptor.description
    # A parameter outside the planner's table (rclpy's own) is not the planner's to refuse.
    [result] = node.set_parameters([Parameter('use_sim_time', value=False)])
    assert result.successful, result.reason


def test_friction_change_replans_live(harness):
    h = harness()
    h.publish_pose()
    h.publish_candidates(tripod_contacts())
    first = msg_adapters.multiarray_to_scores(h.wait_for('grasp_scores'))
    h.settle()
    seen = h.count('grasp_scores')
    [result] = h.node.set_parameters([Parameter('friction_coefficient', value=0.9)])
    assert result.successful
    second = msg_adapters.multiarray_to_scores(h.wait_for('grasp_scores', after=seen))
    assert second.epsilon[0] > first.epsilon[0] > 0.0


def test_plan_service_reports_the_count_or_the_reason(harness):
    h = harness()
    reply = h.call_plan()
    assert not reply.success and 'waiting for an object pose' in reply.message
    h.publish_pose()
    h.publish_candidates(tripod_contacts())
    h.wait_for('contact_wrenches')
    h.settle()
    seen = h.count('ranked_grasps')
    reply = h.call_plan()
    assert reply.success and reply.message.startswith('1 force-closure grasp;')
    h.wait_for('ranked_grasps', after=seen)


def test_contact_wrenches_are_latched_for_a_late_controller(harness):
    h = harness()
    h.publish_pose()
    h.publish_candidates(tripod_contacts())
    expected = wrenches_of(h.wait_for('contact_wrenches', predicate=lambda m: len(m.data)))
    late = []
    h.subscribe('contact_wrenches', Float64MultiArray, store=late)
    assert wait_until(lambda: late), 'a late subscriber got no latched contact_wrenches'
    np.testing.assert_array_equal(wrenches_of(late[0]), expected)


def test_object_and_world_frame_candidates_give_the_same_world_wrenches(harness):
    h = harness()
    rotation = rotation_about([0.3, -1.0, 0.2], 1.1)
    translation = np.array([0.2, 0.5, 0.7])
    stamp = h.stamp()
    h.publish_pose(rotation, translation, stamp=stamp)
    contacts = tripod_contacts(radius=0.06)
    h.publish_candidates(contacts, frame='object', stamp=stamp)
    in_object = h.wait_for('contact_wrenches', predicate=lambda m: len(m.data))
    h.settle()
    seen = h.count('contact_wrenches')
    h.publish_candidates(contacts, frame='world', transform=(rotation, translation),
                         stamp=stamp)
    in_world = h.wait_for('contact_wrenches', after=seen)
    np.testing.assert_allclose(wrenches_of(in_world), wrenches_of(in_object), atol=1e-6)
    assert h.node.rejections.total() == 0


def test_world_frame_cloud_candidates_give_the_same_world_wrenches(harness):
    h = harness()
    cloud_pub = h.peer.create_publisher(PointCloud2, '/grasp_planner/contact_candidates_cloud',
                                        INPUT_QOS)
    assert wait_until(lambda: cloud_pub.get_subscription_count() > 0)
    rotation = rotation_about([0.0, 1.0, 1.0], -0.8)
    translation = np.array([-0.3, 0.1, 0.6])
    stamp = h.stamp()
    h.publish_pose(rotation, translation, stamp=stamp)
    contacts = tripod_contacts()
    h.publish_candidates(contacts, frame='object', stamp=stamp)
    in_object = h.wait_for('contact_wrenches', predicate=lambda m: len(m.data))
    h.settle()
    seen = h.count('contact_wrenches')
    cloud_pub.publish(msg_adapters.contacts_to_cloud(
        contacts, Header(frame_id='world', stamp=stamp), object_transform=(rotation, translation),
        datatype=PointField.FLOAT64))
    in_world = h.wait_for('contact_wrenches', after=seen)
    # The exact cones make the forces independent of the tangents the cloud lacks.
    np.testing.assert_allclose(wrenches_of(in_world), wrenches_of(in_object), atol=1e-5)


def test_external_wrench_reoptimizes_the_contact_wrenches(harness):
    h = harness()
    h.plan_tripod()
    ranked_seen = h.count('ranked_grasps')
    seen = h.count('contact_wrenches')
    start = time.perf_counter()
    h.push(-2.0, 0.01)
    wrenches = wrenches_of(h.wait_for('contact_wrenches', after=seen))
    print(f'external_wrench -> contact_wrenches: {1000 * (time.perf_counter() - start):.1f} ms')
    np.testing.assert_allclose(wrenches[:, :3].sum(axis=0), [0.0, 0.0, 2.0], atol=1e-6)
    assert h.count('ranked_grasps') == ranked_seen  # re-optimized, not re-ranked


def test_a_wrench_is_answered_in_its_callback_with_the_contact_wrenches_only(harness):
    h = harness()
    h.plan_tripod()
    h.wait_for('markers')
    jobs = h.node._worker.stats()['jobs']
    counts = {name: h.count(name) for name in OUTPUTS}
    for index in range(5):
        h.push(-1.0 - index)
        wrenches = wrenches_of(h.wait_for('contact_wrenches', after=counts['contact_wrenches']
                                          + index))
        np.testing.assert_allclose(wrenches[:, 2].sum(), 1.0 + index, atol=1e-6)
    time.sleep(0.2)
    assert h.count('contact_wrenches') == counts['contact_wrenches'] + 5
    for name in ('ranked_grasps', 'grasp_contacts', 'grasp_scores', 'markers'):
        assert h.count(name) == counts[name], name
    assert h.node._worker.stats()['jobs'] == jobs  # no job for the planning worker


def test_wrenches_are_answered_for_the_published_grasp_while_a_plan_runs(harness):
    h = harness()
    h.plan_tripod()
    planner = h.node.planner
    plan, entered, release = planner.plan, threading.Event(), threading.Event()

    def slow_plan(now_ns):
        entered.set()
        assert release.wait(WAIT)
        return plan(now_ns)
    planner.plan = slow_plan
    ranked_seen = h.count('ranked_grasps')
    seen = h.count('contact_wrenches')
    try:
        # New candidates: the worker plans them (held until released).
        h.publish_candidates(tripod_contacts(radius=0.06))
        assert entered.wait(WAIT)
        h.push(-3.0)
        wrenches = wrenches_of(h.wait_for('contact_wrenches', after=seen))
        np.testing.assert_allclose(wrenches[:, 2].sum(), 3.0, atol=1e-6)
        assert not h.node.planning_idle and h.count('ranked_grasps') == ranked_seen
    finally:
        release.set()
    # The new plan lands, for the new candidates and the latest wrench.
    ranked = h.wait_for('ranked_grasps', after=ranked_seen)
    h.settle()
    contacts = h.wait_for('grasp_contacts', predicate=lambda m: m.header == ranked.header)
    radii = [np.hypot(p.position.x, p.position.y) for p in contacts.poses]
    np.testing.assert_allclose(radii, 0.06, atol=1e-9)
    wrenches = wrenches_of(h.wait_for('contact_wrenches'))
    np.testing.assert_allclose(wrenches[:, 2].sum(), 3.0, atol=1e-6)


def test_rejected_inputs_are_counted_in_diagnostics(harness):
    h = harness()
    h.publish_pose(frame='camera')
    bad = PoseStamped(header=Header(frame_id='world', stamp=h.stamp()))
    bad.pose.orientation.w = 2.0
    h.pose_pub.publish(bad)

    def counted(msg):
        values = {kv.key: kv.value for status in msg.status for kv in status.values}
        return (values.get('rejected.unknown_frame') == '1'
                and values.get('rejected.bad_quaternion') == '1')
    status = h.wait_for('diagnostics', predicate=counted).status[0]
    assert status.name == 'grasp_planner: planning'
    assert status.level == b'\x01'  # warn: nothing planned yet


def test_params_file_and_sim_time_before_the_first_clock(harness):
    h = harness(args=['--ros-args', '--params-file', str(CONFIG / 'grasp_planner.yaml'),
                      '--params-file', str(CONFIG / 'parallel_jaw.yaml'),
                      '-p', 'use_sim_time:=true'])
    node = h.node
    names = set(node.list_parameters([], 0).names)
    # rclpy declares use_sim_time and start_type_description_service itself.
    assert names - {'use_sim_time', 'start_type_description_service'} == set(PARAMETER_NAMES)
    assert (node.params.fingers, node.params.contact_model) == (2, 'soft_finger')
    assert node.params.torsional_friction == 0.01
    assert node.get_clock().now().nanoseconds == 0
    # No /clock yet: unstamped inputs are not too old, two soft fingers plan a grasp.
    zero = Time()
    h.publish_pose(stamp=zero)
    h.publish_candidates(antipodal_contacts(), stamp=zero)
    wrenches = wrenches_of(h.wait_for('contact_wrenches', predicate=lambda m: len(m.data)))
    assert wrenches.shape == (2, 6)
    np.testing.assert_allclose(wrenches[:, :3].sum(axis=0), [0, 0, MASS * STANDARD_GRAVITY],
                               atol=1e-6)


def test_invalid_initial_parameters_fail_construction():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        with pytest.raises(InvalidParameterError, match='sync_slop'):
            GraspPlannerNode(context=context,
                             parameter_overrides=[Parameter('sync_slop', value=5.0)])
    finally:
        rclpy.shutdown(context=context)


def test_status_service_counts_inputs_and_outputs(harness):
    import json
    h = harness()
    client = h.peer.create_client(Trigger, '/grasp_planner/status')
    assert client.wait_for_service(timeout_sec=WAIT)

    def status():
        future = client.call_async(Trigger.Request())
        assert wait_until(future.done), 'no reply from ~/status'
        reply = future.result()
        assert reply.success
        return json.loads(reply.message)
    before = status()
    assert before['received']['object_pose'] == 0 and before['busy'] is False
    h.publish_pose()
    h.publish_candidates(tripod_contacts())
    h.wait_for('contact_wrenches', predicate=lambda m: len(m.data) > 0)
    h.settle()
    after = status()
    assert after['received']['object_pose'] >= 1 and after['received']['contact_candidates'] == 1
    assert after['published']['contact_wrenches'] >= 1 and after['busy'] is False
    assert after['planning']['jobs'] >= 1 and after['now_ns'] > before['now_ns']
    outputs = {'ranked_grasps', 'grasp_contacts', 'grasp_scores', 'contact_wrenches',
               'markers', 'diagnostics'}
    assert set(after['published']) >= outputs


def test_outward_cloud_normals_are_flipped_when_the_parameter_says_so(harness):
    h = harness({'cloud_normals_inward': False})
    cloud_pub = h.peer.create_publisher(PointCloud2, '/grasp_planner/contact_candidates_cloud',
                                        INPUT_QOS)
    assert wait_until(lambda: cloud_pub.get_subscription_count() > 0)
    h.publish_pose()
    contacts = tripod_contacts()
    h.publish_candidates(contacts, frame='object')
    from_poses = h.wait_for('contact_wrenches', predicate=lambda m: len(m.data))
    h.settle()
    seen = h.count('contact_wrenches')
    cloud = msg_adapters.contacts_to_cloud(contacts, Header(frame_id='object', stamp=h.stamp()),
                                           normals_inward=False)
    outward = msg_adapters.cloud_to_arrays(cloud, normals_inward=True).normals
    assert np.all(np.sum(outward * np.array([c.position for c in contacts]), axis=1) > 0.0)
    cloud_pub.publish(cloud)
    from_cloud = h.wait_for('contact_wrenches', after=seen)
    np.testing.assert_allclose(wrenches_of(from_cloud), wrenches_of(from_poses), atol=1e-5)


def test_a_failing_wrench_callback_path_falls_back_to_the_worker(harness):
    h = harness()
    h.plan_tripod()

    def broken(now_ns, plan_serial):
        raise RuntimeError('a bug in the fast path')
    h.node.planner.reoptimize_last = broken
    seen = h.count('contact_wrenches')
    h.push(-2.5)
    wrenches = wrenches_of(h.wait_for('contact_wrenches', after=seen))
    np.testing.assert_allclose(wrenches[:, 2].sum(), 2.5, atol=1e-6)
    assert h.thread.is_alive()  # the executor kept spinning


def test_run_node_answers_help_without_starting_ros(capsys):
    # In process (test_first_day_tools.py runs the executables): --help prints the usage and
    # returns 0 before a node is built.
    def never():
        raise AssertionError('a node was built for --help')
    assert run_node(never, ['--help']) == 0
    assert capsys.readouterr().out.startswith('usage: grasp_planner_node ')

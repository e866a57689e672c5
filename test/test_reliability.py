"""
Issue 7 through real topics: bad inputs are rejected, faults publish nothing new.

Every bad input of :data:`CASES` is published on the node's topic by a peer node; the node
must count it under its reason (and /diagnostics must show the counter), warn, publish
nothing new, keep the last target, and go on planning good inputs. The fault tests inject
infeasible forces, timeouts, core failures, non-finite solutions and oversized searches, and
check that the target is kept only while fresh and then withdrawn (an empty
``~/contact_wrenches``). Rows go to docs/reliability.md (``python -m
grasp_planner.tools.reliability_report``).
"""

from dataclasses import dataclass, replace
import math
import pathlib
import time
from typing import Callable, Optional

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
from grasp_planner.core import Contact, GraspPlannerError
from grasp_planner.planning import pipeline as pipeline_module
from grasp_planner.ros import inputs as inputs_module
from grasp_planner.ros.node import LATCHED_QOS
from mesh_fixtures import box_arrays
import msg_adapters
import numpy as np
import pytest
from rclpy.parameter import Parameter
from reliability_record import record
from sensor_msgs.msg import PointCloud2, PointField
from shape_msgs.msg import Mesh
from std_msgs.msg import Float64MultiArray, Header
from test_node import Harness, NodeLog, tripod_contacts, WAIT, wait_until

DOC = pathlib.Path(__file__).resolve().parents[1] / 'docs' / 'reliability.md'
#: Far beyond any test's duration, so the shared node never withdraws its target by age.
LONG_AGE = 3600.0
TWO_HOURS = 7200


def rows(msg):
    return msg_adapters.multiarray_to_contact_wrenches(msg).shape[0]


def stamp_offset(h, seconds):
    now = h.peer.get_clock().now().nanoseconds + int(seconds * 1e9)
    return Time(sec=now // 1_000_000_000, nanosec=now % 1_000_000_000)


def pose_msg(h, frame='world', position=(0.0, 0.0, 0.0), quaternion=(0.0, 0.0, 0.0, 1.0),
             stamp=None):
    msg = PoseStamped(header=Header(frame_id=frame, stamp=stamp or h.stamp()))
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, position)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = map(float, quaternion)
    return msg


def candidates_msg(h, contacts=None, frame='object', stamp=None):
    return msg_adapters.contacts_to_pose_array(
        tripod_contacts() if contacts is None else contacts,
        Header(frame_id=frame, stamp=stamp or h.stamp()))


def cloud_msg(h, positions=None, normals=None, frame='object', **kwargs):
    contacts = tripod_contacts()
    positions = np.array([c.position for c in contacts]) if positions is None else positions
    normals = np.array([c.normal for c in contacts]) if normals is None else normals
    return msg_adapters.arrays_to_cloud(positions, normals, Header(frame_id=frame,
                                                                   stamp=h.stamp()), **kwargs)


def wrench_msg(h, force=(0.0, 0.0, -2.0), frame='world', stamp=None):
    msg = WrenchStamped(header=Header(frame_id=frame, stamp=stamp or h.stamp()))
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = map(float, force)
    return msg


# --- the bad inputs --------------------------------------------------------------------------

def pose_array_with(h, index, **fields):
    msg = candidates_msg(h)
    for name, value in fields.items():
        owner, attribute = name.split('_')
        setattr(getattr(msg.poses[index], owner), attribute, value)
    return msg


def cloud_without(h, name):
    msg = cloud_msg(h)
    msg.fields = [f for f in msg.fields if f.name != name]
    return msg


def cloud_with_field_type(h, name, datatype):
    msg = cloud_msg(h)
    for field in msg.fields:
        if field.name == name:
            field.datatype = datatype
    return msg


def cloud_changed(h, **changes):
    msg = cloud_msg(h)
    for name, value in changes.items():
        setattr(msg, name, value(msg) if callable(value) else value)
    return msg


def dense_cloud_with_nan(h):
    positions = np.array([c.position for c in tripod_contacts()])
    positions[1, 2] = math.nan
    msg = cloud_msg(h, positions=positions)
    msg.is_dense = True
    return msg


def scaled_normal_cloud(h, scale):
    normals = np.array([c.normal for c in tripod_contacts()])
    normals[0] *= scale
    return cloud_msg(h, normals=normals)


def sphere_candidates(h, radius, cloud=False):
    """Eight object-frame candidates on a sphere of the given radius [m], normals inward."""
    rng = np.random.default_rng(4)
    directions = rng.normal(size=(8, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    header = Header(frame_id='object', stamp=h.stamp())
    if cloud:
        return msg_adapters.arrays_to_cloud(radius * directions, -directions, header,
                                            datatype=PointField.FLOAT64)
    msg = PoseArray(header=header)
    for direction in directions:
        pose = msg_adapters.transform_to_pose(msg_adapters.Transform(np.eye(3),
                                                                     radius * direction))
        msg.poses.append(pose)
    return msg


def broken_mesh(kind):
    msg = msg_adapters.arrays_to_mesh(*box_arrays())
    if kind == 'index':
        msg.triangles[2].vertex_indices = [0, 1, 50]
    elif kind == 'nan':
        msg.vertices[0].x = math.nan
    return msg


@dataclass
class Case:
    """One bad input: what is published, and the reason it must be counted under."""

    name: str
    topic: str
    what: str
    build: Callable
    reason: Optional[str]
    #: What must happen instead of a rejection ('accepted' or 'empty_ranking'), else None.
    outcome: Optional[str] = None


CASES = [
    Case('pose_nan_position', 'object_pose', 'position.x = NaN',
         lambda h: pose_msg(h, position=(math.nan, 0, 0)), 'non_finite'),
    Case('pose_inf_orientation', 'object_pose', 'orientation.z = Inf',
         lambda h: pose_msg(h, quaternion=(0, 0, math.inf, 1)), 'non_finite'),
    Case('pose_bad_quaternion', 'object_pose', '|q|^2 = 4',
         lambda h: pose_msg(h, quaternion=(0, 0, 0, 2.0)), 'bad_quaternion'),
    Case('pose_quaternion_off_by_5e-3', 'object_pose', '|q|^2 = 1.005 (within 1e-2)',
         lambda h: pose_msg(h, quaternion=(0, 0, 0, math.sqrt(1.005))), None, 'accepted'),
    Case('pose_unknown_frame', 'object_pose', "frame_id 'camera'",
         lambda h: pose_msg(h, frame='camera'), 'unknown_frame'),
    Case('pose_stale_stamp', 'object_pose', 'stamp 2 h old (max_input_age 1 h)',
         lambda h: pose_msg(h, stamp=stamp_offset(h, -TWO_HOURS)), 'stale_stamp'),
    Case('pose_future_stamp', 'object_pose', 'stamp 2 h ahead',
         lambda h: pose_msg(h, stamp=stamp_offset(h, TWO_HOURS)), 'future_stamp'),
    Case('candidates_nan_position', 'contact_candidates', 'pose 1 position.y = NaN',
         lambda h: pose_array_with(h, 1, position_y=math.nan), 'non_finite'),
    Case('candidates_inf_orientation', 'contact_candidates', 'pose 0 orientation.x = -Inf',
         lambda h: pose_array_with(h, 0, orientation_x=-math.inf), 'non_finite'),
    Case('candidates_bad_quaternion', 'contact_candidates', 'pose 2 orientation.w = 3',
         lambda h: pose_array_with(h, 2, orientation_w=3.0), 'bad_quaternion'),
    Case('candidates_unknown_frame', 'contact_candidates', "frame_id 'camera_link'",
         lambda h: candidates_msg(h, frame='camera_link'), 'unknown_frame'),
    Case('candidates_empty', 'contact_candidates', 'no poses',
         lambda h: candidates_msg(h, contacts=[]), 'too_few_candidates', 'empty_ranking'),
    Case('candidates_fewer_than_fingers', 'contact_candidates', '2 candidates, 3 fingers',
         lambda h: candidates_msg(h, contacts=tripod_contacts()[:2]), 'too_few_candidates',
         'empty_ranking'),
    Case('candidates_more_than_max_candidates', 'contact_candidates', '66 poses, max 64',
         lambda h: candidates_msg(h, contacts=tripod_contacts() * 22), 'too_many_points'),
    Case('candidates_on_a_sphere_of_radius_1e154', 'contact_candidates',
         '8 poses 1e154 m from the object origin', lambda h: sphere_candidates(h, 1e154),
         'out_of_range'),
    Case('candidates_on_a_sphere_of_radius_1e30', 'contact_candidates',
         '8 poses 1e30 m from the object origin', lambda h: sphere_candidates(h, 1e30),
         'out_of_range'),
    Case('candidates_stale_stamp', 'contact_candidates', 'world frame, stamp 2 h old',
         lambda h: candidates_msg(h, frame='world', stamp=stamp_offset(h, -TWO_HOURS)),
         'stale_stamp'),
    Case('candidates_future_stamp', 'contact_candidates', 'object frame, stamp 2 h ahead',
         lambda h: candidates_msg(h, stamp=stamp_offset(h, TWO_HOURS)), 'future_stamp'),
    Case('candidates_not_synchronized', 'contact_candidates',
         'world frame, stamped 30 min before any pose (sync_slop 0.1 s)',
         lambda h: [candidates_msg(h, contacts=tripod_contacts(radius=0.07), frame='world',
                                   stamp=stamp_offset(h, -1800.0)), pose_msg(h)],
         'no_synchronized_pose'),
    Case('cloud_missing_field', 'contact_candidates_cloud', 'no normal_z field',
         lambda h: cloud_without(h, 'normal_z'), 'cloud_missing_field'),
    Case('cloud_mistyped_field', 'contact_candidates_cloud', 'x is INT32',
         lambda h: cloud_with_field_type(h, 'x', PointField.INT32), 'cloud_field_type'),
    Case('cloud_point_step_too_small', 'contact_candidates_cloud', 'point_step 20 < fields',
         lambda h: cloud_changed(h, point_step=20, row_step=lambda m: 20 * m.width),
         'cloud_bad_layout'),
    Case('cloud_row_step_too_small', 'contact_candidates_cloud', 'row_step < width x step',
         lambda h: cloud_changed(h, row_step=lambda m: m.row_step - 1), 'cloud_bad_layout'),
    Case('cloud_truncated', 'contact_candidates_cloud', 'data 10 bytes short',
         lambda h: cloud_changed(h, data=lambda m: bytes(m.data)[:-10]), 'cloud_truncated'),
    Case('cloud_big_endian', 'contact_candidates_cloud', 'is_bigendian, swapped data',
         lambda h: cloud_msg(h, big_endian=True), None, 'accepted'),
    Case('cloud_nan_in_dense_cloud', 'contact_candidates_cloud', 'is_dense with a NaN z',
         dense_cloud_with_nan, 'non_finite'),
    Case('cloud_zero_normal', 'contact_candidates_cloud', 'normal 0 = (0, 0, 0)',
         lambda h: scaled_normal_cloud(h, 0.0), 'zero_normal'),
    Case('cloud_non_unit_normal', 'contact_candidates_cloud', 'normal 0 of length 0.5',
         lambda h: scaled_normal_cloud(h, 0.5), 'non_unit_normal'),
    Case('cloud_on_a_sphere_of_radius_1e154', 'contact_candidates_cloud',
         'FLOAT64 points 1e154 m from the object origin',
         lambda h: sphere_candidates(h, 1e154, cloud=True), 'out_of_range'),
    Case('cloud_more_than_max_candidates', 'contact_candidates_cloud', '66 points, max 64',
         lambda h: cloud_msg(h, positions=np.tile([c.position for c in tripod_contacts()],
                                                  (22, 1)),
                             normals=np.tile([c.normal for c in tripod_contacts()], (22, 1))),
         'too_many_points'),
    Case('wrench_nan', 'external_wrench', 'force.y = NaN',
         lambda h: wrench_msg(h, force=(0, math.nan, 0)), 'non_finite'),
    Case('wrench_unknown_frame', 'external_wrench', "frame_id 'base_link'",
         lambda h: wrench_msg(h, frame='base_link'), 'unknown_frame'),
    Case('wrench_stale_stamp', 'external_wrench', 'stamp 2 h old',
         lambda h: wrench_msg(h, stamp=stamp_offset(h, -TWO_HOURS)), 'stale_stamp'),
    Case('mesh_index_out_of_range', 'object_mesh', 'a triangle indexes vertex 50 of 8',
         lambda h: broken_mesh('index'), 'invalid_mesh'),
    Case('mesh_nan_vertex', 'object_mesh', 'vertex 0 x = NaN',
         lambda h: broken_mesh('nan'), 'non_finite'),
    Case('mesh_more_than_max_faces', 'object_mesh', '12 triangles, bound lowered to 4',
         lambda h: broken_mesh('large'), 'too_many_points'),
]


class Shared:
    """One node for all the bad-input cases, with a good target in place before each."""

    def __init__(self):
        self.h = Harness({'max_input_age': LONG_AGE, 'planning_timeout': 30.0})
        peer = self.h.peer
        self.publishers = {
            'object_pose': self.h.pose_pub, 'contact_candidates': self.h.candidates_pub,
            'external_wrench': self.h.wrench_pub,
            'contact_candidates_cloud': peer.create_publisher(
                PointCloud2, '/grasp_planner/contact_candidates_cloud', 10),
            'object_mesh': peer.create_publisher(Mesh, '/grasp_planner/object_mesh',
                                                 LATCHED_QOS)}
        for publisher in self.publishers.values():
            assert wait_until(lambda p=publisher: p.get_subscription_count() > 0)
        self.restore()

    def restore(self):
        """Publish a good pose and tripod; wait until both are in and their target is out."""
        h = self.h
        stamp, seen = h.stamp(), h.count('contact_wrenches')
        for message in (pose_msg(h, stamp=stamp), candidates_msg(h, stamp=stamp)):
            assert self.publish(message), 'a good input did not arrive'
        h.settle()
        h.wait_for('contact_wrenches', after=seen, predicate=lambda m: rows(m) == 3)
        quiet(h)
        assert rows(h.received['contact_wrenches'][-1]) == 3

    def publish(self, message):
        """Publish until the node's callback has run (inputs are best effort); True if so."""
        kind = {PoseStamped: 'object_pose', PoseArray: 'contact_candidates',
                PointCloud2: 'contact_candidates_cloud', WrenchStamped: 'external_wrench',
                Mesh: 'object_mesh'}[type(message)]
        for _ in range(int(WAIT)):
            before = self.h.node.received.snapshot().get(kind, 0)
            self.publishers[kind].publish(message)
            if wait_until(lambda: self.h.node.received.snapshot().get(kind, 0) > before,
                          timeout=1.0):
                return True
        return False


@pytest.fixture(scope='class')
def shared():
    # Class scope: gone before the fault tests start their own nodes of the same name.
    item = Shared()
    yield item
    item.h.close()


def published(h, name='contact_wrenches'):
    """Return how many messages the node itself published on an output."""
    return h.node.published.snapshot().get(name, 0)


def quiet(h, name='contact_wrenches', period=0.15):
    """Wait until the peer has received everything the node published on an output."""
    last = -1
    for _ in range(int(WAIT / period)):
        count = h.count(name)
        if count == last:
            return
        last = count
        time.sleep(period)


def publish_in_order(shared, case):
    """Publish the case's messages one after the other, each once the last is in."""
    messages = case.build(shared.h)
    for message in messages if isinstance(messages, list) else [messages]:
        assert shared.publish(message), f'{case.name}: the node never received the input'


class TestBadInputs:
    """The bad inputs, all on one node."""

    @pytest.mark.parametrize('case', CASES, ids=[c.name for c in CASES])
    def test_bad_input_is_rejected_counted_and_changes_nothing(self, shared, case,
                                                               monkeypatch, capfd):
        """Publish one bad input; check it is counted, warned of and changes nothing."""
        h = shared.h
        log = NodeLog(capfd)
        if case.name == 'mesh_more_than_max_faces':
            monkeypatch.setattr(inputs_module, 'MAX_MESH_FACES', 4)
        before = h.node.rejections.snapshot()
        outputs, peer_outputs = published(h), h.count('contact_wrenches')
        received = h.node.received.snapshot().get(case.topic, 0)
        last_target = h.received['contact_wrenches'][-1]

        def counted():
            if case.reason is None:
                return h.node.received.snapshot().get(case.topic, 0) > received
            return h.node.rejections.snapshot().get(case.reason, 0) > before.get(case.reason, 0)
        publish_in_order(shared, case)
        assert wait_until(counted), f'{case.name}: not counted as {case.reason}'
        h.settle()
        after = h.node.rejections.snapshot()
        new = {k: v - before.get(k, 0) for k, v in after.items() if v != before.get(k, 0)}
        if case.outcome == 'accepted':
            assert not new, new
            assert published(h) > outputs
            target = h.wait_for('contact_wrenches', after=peer_outputs,
                                predicate=lambda m: rows(m) == 3)
            assert np.all(np.isfinite(msg_adapters.multiarray_to_contact_wrenches(target)))
            did = 'accepted and planned (3 x 6 target)'
        elif case.outcome == 'empty_ranking':
            ranked = h.wait_for('ranked_grasps', predicate=lambda m: not m.poses)
            assert ranked.poses == []
            empty = h.wait_for('contact_wrenches', after=peer_outputs)
            assert rows(empty) == 0  # never a zero-force command
            did = 'kept and planned: empty ranking, 0 x 6 contact_wrenches (target withdrawn)'
        elif case.name == 'candidates_not_synchronized':
            assert set(new) == {case.reason}, new
            # The pose is valid and replans, on the last good (object-frame) tripod only.
            contacts = h.wait_for('grasp_contacts')
            radii = [np.hypot(p.position.x, p.position.y) for p in contacts.poses]
            np.testing.assert_allclose(radii, 0.05, atol=1e-9)
            did = 'counted; the candidates are not used (the pose replans the last good ones)'
        else:
            assert set(new) == {case.reason}, new
            assert published(h) == outputs, 'a rejected input changed the outputs'
            quiet(h)
            np.testing.assert_array_equal(h.received['contact_wrenches'][-1].data,
                                          last_target.data)
            did = 'rejected, counted; no new output, the last target kept'
        # The first of each reason is always logged; later ones at most every 5 s.
        first = case.reason is not None and after.get(case.reason, 0) == 1
        warned = case.reason is not None and log.warned(case.reason, WAIT if first else 0.2)
        assert warned or not first, f'no warning for the first {case.reason}'
        record('bad_inputs', case=case.name, topic=f'~/{case.topic}', input=case.what,
               reason=case.reason or '-', result=did, warned=warned)
        if case.outcome == 'empty_ranking' or case.name == 'candidates_not_synchronized':
            shared.restore()
        assert h.node.active and h.thread.is_alive()

    def test_diagnostics_carry_a_counter_per_reason(self, shared):
        h = shared.h
        reasons = {c.reason for c in CASES if c.reason}
        expected = {r: h.node.rejections.snapshot().get(r, 0) for r in reasons}
        assert all(expected.values()), expected

        def complete(msg):
            values = {kv.key: kv.value for kv in msg.status[0].values}
            return all(int(values.get(f'rejected.{r}', 0)) >= n for r, n in expected.items())
        status = h.wait_for('diagnostics', predicate=complete).status[0]
        values = {kv.key: kv.value for kv in status.values}
        assert int(values['rejected_total']) >= sum(expected.values())
        shared.restore()  # and the node still plans


def test_the_reliability_doc_lists_every_case():
    text = DOC.read_text()
    missing = [c.name for c in CASES if f'`{c.name}`' not in text]
    assert not missing, f'docs/reliability.md lacks {missing}: rerun ' \
        '`python -m grasp_planner.tools.reliability_report`'


# --- faults ----------------------------------------------------------------------------------

def diagnostics_matching(h, predicate):
    def matching(msg):
        status = msg.status[0]
        return predicate(status, {kv.key: kv.value for kv in status.values})
    status = h.wait_for('diagnostics', predicate=matching).status[0]
    return status, {kv.key: kv.value for kv in status.values}


def publish_good_inputs(h, contacts=None):
    stamp = h.stamp()
    h.pose_pub.publish(pose_msg(h, stamp=stamp))
    h.candidates_pub.publish(candidates_msg(h, contacts=contacts, stamp=stamp))
    return stamp


ERROR = b'\x02'


def test_infeasible_forces_keep_the_target_while_fresh_then_withdraw_it(harness):
    age = 1.5
    h = harness({'max_input_age': age})
    stamp = publish_good_inputs(h)
    h.wait_for('contact_wrenches', predicate=lambda m: rows(m) == 3)
    h.settle()
    seen = h.count('contact_wrenches')
    [result] = h.node.set_parameters([Parameter('max_normal_force', value=0.05)])
    assert result.successful
    status, values = diagnostics_matching(
        h, lambda s, v: v.get('last_status') == 'force_infeasible')
    assert status.level == ERROR and 'infeasible after' in status.message
    assert float(values['last_planning_time_s']) > 0.0
    assert h.count('contact_wrenches') == seen  # no new command; the last one is kept
    withdrawn = h.wait_for('contact_wrenches', after=seen)
    withdrawn_at = time.time()
    assert rows(withdrawn) == 0
    stamp_s = stamp.sec + 1e-9 * stamp.nanosec
    kept_for = withdrawn_at - stamp_s
    assert kept_for >= age - 0.05, kept_for
    assert h.count('ranked_grasps') and h.received['ranked_grasps'][-1].poses == []
    status, values = diagnostics_matching(h, lambda s, v: v.get('withdrawn.stale') == '1')
    assert values['contact_wrenches'] == 'withdrawn (stale)' and status.level == ERROR
    record('faults', case='force_infeasible', injected='max_normal_force 0.05 N (live)',
           diagnostics=f'ERROR: {status.message}', outputs='none new; the last target kept '
           f'{kept_for:.2f} s after its input stamp, then withdrawn (max_input_age {age:g} s)')


def test_stale_inputs_withdraw_the_target_also_for_a_late_controller(harness):
    age = 1.0
    h = harness({'max_input_age': age})
    publish_good_inputs(h)
    h.wait_for('contact_wrenches', predicate=lambda m: rows(m) == 3)
    seen = h.count('contact_wrenches')
    assert rows(h.wait_for('contact_wrenches', after=seen)) == 0  # perception went quiet
    late = []
    h.subscribe('contact_wrenches', Float64MultiArray, store=late)
    assert wait_until(lambda: late), 'a late subscriber got nothing latched'
    assert rows(late[-1]) == 0, 'a late controller got a stale target'
    reply = h.call_plan()
    assert not reply.success and 'stale object pose' in reply.message
    record('faults', case='inputs_stop', injected='no input after the first plan',
           diagnostics='WARN: stale object pose', outputs=f'target withdrawn after '
           f'max_input_age {age:g} s; a late subscriber gets the empty 0 x 6 message')


def test_a_plan_past_planning_timeout_publishes_nothing(harness):
    h = harness({'planning_timeout': 0.001})
    publish_good_inputs(h)
    status, values = diagnostics_matching(h, lambda s, v: v.get('last_status') == 'timeout')
    assert status.level == ERROR and 'more than planning_timeout 0.001 s' in status.message
    assert float(values['last_planning_time_s']) > 0.001
    assert int(values['problem.planning_timeout']) >= 1
    assert h.count('contact_wrenches') == 0
    [result] = h.node.set_parameters([Parameter('planning_timeout', value=30.0)])
    assert result.successful
    h.wait_for('contact_wrenches', predicate=lambda m: rows(m) == 3)
    record('faults', case='planning_timeout', injected='planning_timeout 0.001 s',
           diagnostics=f'ERROR: {status.message}', outputs='none; a later plan in time '
           'publishes')


def test_a_core_failure_publishes_nothing(harness, monkeypatch):
    def failing(*args, **kwargs):
        raise GraspPlannerError('qhull: QH6154 initial simplex is flat')
    monkeypatch.setattr(pipeline_module, 'rank_grasps', failing)
    h = harness({})
    publish_good_inputs(h)
    status, values = diagnostics_matching(h, lambda s, v: v.get('last_status') == 'failed')
    assert status.level == ERROR and 'QH6154' in status.message
    assert values['last_reason'] == 'core_error'
    h.settle()
    assert h.count('contact_wrenches') == 0
    record('faults', case='core_failure', injected='rank_grasps raises GraspPlannerError',
           diagnostics=f'ERROR: {status.message}', outputs='none')


def test_a_non_finite_solution_is_never_published(harness, monkeypatch):
    class NanOptimizer(pipeline_module.ForceOptimizer):

        def solve(self, wrench):
            solution = super().solve(wrench)
            return replace(solution, world_forces=np.full_like(solution.world_forces, np.nan))
    monkeypatch.setattr(pipeline_module, 'ForceOptimizer', NanOptimizer)
    h = harness({})
    publish_good_inputs(h)
    status, values = diagnostics_matching(
        h, lambda s, v: v.get('last_reason') == 'non_finite_output')
    assert status.level == ERROR and int(values['problem.non_finite_output']) >= 1
    h.settle()
    for name in ('contact_wrenches', 'ranked_grasps', 'markers', 'grasp_scores'):
        assert h.count(name) == 0, name
    record('faults', case='non_finite_solution', injected='the force solution is NaN',
           diagnostics=f'ERROR: {status.message}', outputs='none (finiteness check before '
           'publish)')


def test_too_many_combinations_are_refused_up_front(harness):
    h = harness({'max_combinations': 3})
    ring = [Contact(0.05 * np.array([np.cos(a), np.sin(a), 0.0]),
                    -np.array([np.cos(a), np.sin(a), 0.0]), tangent=[0.0, 0.0, 1.0])
            for a in np.linspace(0.0, 2.0 * np.pi, 4, endpoint=False)]
    publish_good_inputs(h, contacts=ring)
    status, values = diagnostics_matching(
        h, lambda s, v: v.get('last_status') == 'too_many_combinations')
    assert status.level == ERROR and 'C(4, 3) = 4 combinations' in status.message
    assert values['combinations'] == '4'
    assert h.count('contact_wrenches') == 0
    record('faults', case='too_many_combinations', injected='4 candidates, 3 fingers, '
           'max_combinations 3', diagnostics=f'ERROR: {status.message}',
           outputs='none; nothing searched')

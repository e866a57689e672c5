"""
Controller safety, round 2: time faults, crashes, starvation and deadlines (issue 14).

Clock jumps and stamps in the future, unrepresentable stamps, the planning deadline in the
robust scoring, the ~/plan callers that must not starve the services, the withdrawal of a
stale target while large messages arrive, the mesh file size limit and SIGINT. Rows go to
docs/reliability.md (``python -m grasp_planner.tools.reliability_report``).
"""

import json
import pathlib
import signal
import struct
import threading
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray, WrenchStamped
from grasp_planner.core import Grasp, InvalidInputError, load_force_kernel, SearchCancelled
from grasp_planner.core.mesh import demo_object_path
from grasp_planner.core.robust import robust_quality, robust_rerank, Uncertainty
from grasp_planner.core.search import rank_grasps
from grasp_planner.planning.parameters import from_values
from grasp_planner.planning.planner import build_object_model, ModelSource, PlanStatus
from grasp_planner.ros import node as node_module
from grasp_planner.ros.node import LATCHED_QOS
from mesh_fixtures import write_box_stl
import msg_adapters
import numpy as np
import pytest
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from reliability_record import record
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Header
from std_srvs.srv import Trigger
from test_load_fault import NodeProcess, Peer
from test_node import NodeLog, tripod_contacts, WAIT, wait_until
from test_planner import NOW, planner_with, ring

NOISE = Uncertainty(position_std=0.003, normal_std=0.2, friction_std=0.1)


# --- item 4: planning_timeout stops the robust scoring ------------------------------------

class StopAfter:
    """A should_stop callback that says stop from its n-th call on."""

    def __init__(self, calls):
        self.calls, self.left = 0, calls

    def __call__(self):
        self.calls += 1
        return self.calls > self.left


def test_robust_quality_stops_when_asked_and_is_unchanged_when_not():
    grasp = Grasp(ring(3))
    plain = robust_quality(grasp, NOISE, 50, seed=3)
    watched = robust_quality(grasp, NOISE, 50, seed=3, should_stop=lambda: False)
    np.testing.assert_array_equal(watched.epsilons, plain.epsilons)
    np.testing.assert_array_equal(watched.force_closure, plain.force_closure)
    assert watched.p_force_closure == plain.p_force_closure
    stop = StopAfter(10)
    with pytest.raises(SearchCancelled):
        robust_quality(grasp, NOISE, 50, seed=3, should_stop=stop)
    assert stop.calls == 11  # checked before every sample: the 11th call stopped it


def test_robust_rerank_stops_when_asked_and_is_unchanged_when_not():
    pool = rank_grasps(ring(6), fingers=3, max_grasps=4)
    plain = robust_rerank(pool, NOISE, 20, seed=1)
    watched = robust_rerank(pool, NOISE, 20, seed=1, should_stop=lambda: False)
    assert [g.contact_indices for g in watched] == [g.contact_indices for g in plain]
    assert [g.score for g in watched] == [g.score for g in plain]
    with pytest.raises(SearchCancelled):
        robust_rerank(pool, NOISE, 20, seed=1, should_stop=StopAfter(30))


def test_planning_timeout_stops_robust_scoring():
    # 5 grasps x 2000 samples take tens of seconds; the deadline must stop them.
    timeout = 0.2
    load_force_kernel()  # the first plan of a process waits for it outside its timing
    planner = planner_with(ring(6), quality_metric='p_force_closure', robust_samples=2000,
                           robust_pool=5, planning_timeout=timeout, position_std=0.003,
                           normal_std=0.2)
    start = time.perf_counter()
    result = planner.plan(NOW)
    elapsed = time.perf_counter() - start
    assert result.status is PlanStatus.TIMEOUT, result.message
    assert result.reason == 'planning_timeout'
    # Stopped at the next sample after the deadline (one sample takes milliseconds), far
    # before the tens of seconds the whole scoring takes.
    assert elapsed < timeout + 2.0, elapsed
    record('faults', case='robust_scoring_timeout',
           injected=f'robust_samples 2000, robust_pool 5, planning_timeout {timeout:g} s',
           diagnostics=f'ERROR: {result.message}',
           outputs=f'none; the plan stopped after {elapsed:.2f} s (uninterrupted: tens of s)')


# --- node tests: helpers ------------------------------------------------------------------

class Client:
    """Service clients in a Context and executor of their own (not the node's pool)."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('safety_client', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.plan = self.node.create_client(Trigger, '/grasp_planner/plan')
        self.status = self.node.create_client(Trigger, '/grasp_planner/status')
        self.get_parameters = self.node.create_client(GetParameters,
                                                      '/grasp_planner/get_parameters')
        for client in (self.plan, self.status, self.get_parameters):
            assert client.wait_for_service(timeout_sec=WAIT)
        self.lock = threading.Lock()
        self.wrenches = []  # (wall time received, message), as a controller receives them
        self.node.create_subscription(Float64MultiArray, '/grasp_planner/contact_wrenches',
                                      self._on_wrenches, LATCHED_QOS)

    def _on_wrenches(self, msg):
        with self.lock:
            self.wrenches.append((time.time(), msg))

    def wrenches_after(self, count, predicate):
        """Wait for a contact_wrenches message after the first ``count``; (time, msg)."""
        def ready():
            with self.lock:
                return next((m for m in self.wrenches[count:] if predicate(m[1])), None)
        found = wait_until(ready)
        assert found is not None, 'no such ~/contact_wrenches'
        return found

    def timed(self, client, request, timeout=WAIT):
        """Call a service and wait; return (reply or None, seconds)."""
        start = time.monotonic()
        future = client.call_async(request)
        done = wait_until(future.done, timeout=timeout)
        return (future.result() if done else None), time.monotonic() - start

    def close(self):
        self.executor.shutdown(timeout_sec=WAIT)
        # The spin thread leaves its wait set first (test_node.Harness.close says why).
        self.thread.join(WAIT)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def harness(harness):
    """Conftest's harness factory, with the force kernel loaded first."""
    # The first plan of a process waits for the force kernel (seconds on a loaded machine);
    # loaded here, it does not make the 1 s inputs of these tests stale.
    load_force_kernel()
    return harness


@pytest.fixture
def client():
    made = []

    def make():
        made.append(Client())
        return made[-1]
    yield make
    for item in made:
        item.close()


# --- item 5: waiting ~/plan callers do not starve the services ------------------------------

def test_status_and_parameter_services_answer_while_plan_callers_wait(harness, client):
    h = harness({'planning_timeout': 10.0})
    h.plan_tripod()
    planner = h.node.planner
    plan = planner.plan

    def slow_plan(now_ns):
        time.sleep(2.0)  # a long plan: every ~/plan caller waits for it
        return plan(now_ns)
    planner.plan = slow_plan
    c = client()
    callers = [c.plan.call_async(Trigger.Request()) for _ in range(5)]
    time.sleep(0.5)  # the callers are waiting on the node's side now
    status, status_s = c.timed(c.status, Trigger.Request())
    parameters, parameters_s = c.timed(
        c.get_parameters, GetParameters.Request(names=['planning_timeout']))
    assert status is not None and status.success
    assert parameters is not None and parameters.values[0].double_value == 10.0
    # Answered while every caller still waits for the 2 s plan, not after it.
    assert not all(f.done() for f in callers)
    assert status_s < 1.0 and parameters_s < 1.0, (status_s, parameters_s)
    assert wait_until(lambda: all(f.done() for f in callers), timeout=30.0)
    assert all(f.result().success for f in callers)
    record('faults', case='plan_callers_waiting',
           injected='5 ~/plan calls waiting for a 2 s plan',
           diagnostics='~/status and get_parameters answered',
           outputs=f'~/status in {1000 * status_s:.0f} ms, get_parameters in '
           f'{1000 * parameters_s:.0f} ms; every ~/plan caller answered after the plan')


# --- items 1 and 2: sim-time faults ---------------------------------------------------------

def sim_time(seconds):
    ns = int(round(seconds * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class SimClock:
    """
    A simulator's /clock on the harness peer: it runs at wall rate from where it was set.

    ``move_to`` sets it (a jump) and waits until the node's clock has followed.
    """

    PERIOD = 0.02

    def __init__(self, h):
        self.h = h
        self.pub = h.peer.create_publisher(Clock, '/clock', 10)
        assert wait_until(lambda: self.pub.get_subscription_count() > 0)
        self.lock = threading.Lock()
        self.base_ns, self.base_wall = None, 0.0
        self.stopped = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def stamp(self):
        """
        Return the node's sim time as a stamp: never ahead of its clock.

        The node follows /clock a DDS hop (and, in a busy process, a thread switch) behind
        ``now_ns``; an input stamped from ``now_ns`` can then be ahead of the node's clock by
        more than max_clock_skew and be refused as a future stamp.
        """
        return sim_time(self.h.node.get_clock().now().nanoseconds * 1e-9)

    def now_ns(self):
        with self.lock:
            if self.base_ns is None:
                return None
            return self.base_ns + int((time.monotonic() - self.base_wall) * 1e9)

    def _run(self):
        while not self.stopped.wait(self.PERIOD):
            now = self.now_ns()
            if now is not None:
                self.pub.publish(Clock(clock=sim_time(now * 1e-9)))

    def move_to(self, seconds):
        target = int(round(seconds * 1e9))
        with self.lock:
            self.base_ns, self.base_wall = target, time.monotonic()

        def there():
            now = self.h.node.get_clock().now().nanoseconds
            return target <= now < target + 5_000_000_000
        assert wait_until(there), f'the node clock never read {seconds} s'

    def stop(self):
        self.stopped.set()
        self.thread.join(WAIT)


def rows(msg):
    return msg_adapters.multiarray_to_contact_wrenches(msg).shape[0]


def diagnostics_values(h, predicate):
    def matching(msg):
        return predicate({kv.key: kv.value for kv in msg.status[0].values})
    msg = h.wait_for('diagnostics', predicate=matching)
    return {kv.key: kv.value for kv in msg.status[0].values}


def no_negative_ages(values):
    ages = {k: v for k, v in values.items() if k.endswith('age_s') or k.startswith('age.')}
    assert ages, values
    return all(v == 'none' or float(v) >= 0.0 for v in ages.values())


def publish_inputs(h, stamp):
    h.publish_pose(stamp=stamp)
    h.publish_candidates(tripod_contacts(), stamp=stamp)


def late_controller_gets_empty(h):
    late = []
    h.subscribe('contact_wrenches', Float64MultiArray, store=late)
    assert wait_until(lambda: late), 'a late subscriber got nothing latched'
    return rows(late[-1]) == 0


def plan_then_move_clock(h, clock, stamp, seconds):
    """Plan on inputs stamped ``stamp``, move /clock to ``seconds``; return the next wrenches."""
    publish_inputs(h, stamp)
    h.wait_for('contact_wrenches', predicate=lambda m: rows(m) == 3)
    h.settle()
    seen = h.count('contact_wrenches')
    clock.move_to(seconds)
    moved = time.monotonic()
    withdrawn = h.wait_for('contact_wrenches', after=seen)
    return withdrawn, time.monotonic() - moved


def plan_with_a_new_wrench(h, clock):
    """Publish a wrench stamped by /clock, call ~/plan; return the count before and the reply."""
    seen = h.count('contact_wrenches')
    msg = WrenchStamped(header=Header(frame_id='world', stamp=clock.stamp()))
    msg.wrench.force.z = -3.0
    h.wrench_pub.publish(msg)
    return seen, h.call_plan()


def test_a_backward_clock_jump_drops_the_inputs_and_withdraws_the_target(harness, capfd):
    h = harness({'use_sim_time': True, 'max_input_age': 1.0})
    clock, logs = SimClock(h), NodeLog(capfd)
    clock.move_to(1000.0)
    withdrawn, took = plan_then_move_clock(h, clock, clock.stamp(), 10.0)
    assert rows(withdrawn) == 0
    values = diagnostics_values(h, lambda v: v.get('contact_wrenches') ==
                                'withdrawn (clock_jump)')
    assert no_negative_ages(values), values
    assert values['age.object_pose_s'] == 'none'  # the stored inputs were dropped
    assert late_controller_gets_empty(h)
    # A new wrench (stamped by the new clock) is not solved against the dropped pose.
    seen, reply = plan_with_a_new_wrench(h, clock)
    assert not reply.success and 'object pose' in reply.message, reply.message
    h.settle()
    assert all(rows(m) == 0 for m in h.received['contact_wrenches'][seen:])
    time.sleep(0.5)  # several checks later: one warning for one jump
    assert logs.count('clock jumped back') == 1
    clock.stop()
    record('faults', case='clock_jumps_back',
           injected='use_sim_time, /clock 1000 s, a plan, then /clock 10 s',
           diagnostics='WARN once; contact_wrenches: withdrawn (clock_jump), no negative age',
           outputs=f'inputs dropped, target withdrawn {1000 * took:.0f} ms after the jump; '
           'a late controller gets the empty message; ~/plan waits for a pose')


def test_wall_clock_stamps_before_the_first_clock_do_not_stay_valid(harness):
    h = harness({'use_sim_time': True, 'max_input_age': 1.0})
    clock = SimClock(h)
    assert h.node.get_clock().now().nanoseconds == 0  # no /clock yet: no age checks
    wall = h.peer.get_clock().now().to_msg()  # the peer is on the system clock
    withdrawn, took = plan_then_move_clock(h, clock, wall, 100.0)
    assert rows(withdrawn) == 0
    values = diagnostics_values(h, lambda v: v.get('contact_wrenches', '').startswith(
        'withdrawn'))
    assert values['contact_wrenches'] == 'withdrawn (future_stamp)'
    assert no_negative_ages(values), values
    # New wrenches are not solved against the pose of the other clock; ~/plan refuses.
    seen, reply = plan_with_a_new_wrench(h, clock)
    assert not reply.success and 'future' in reply.message, reply.message
    h.settle()
    assert all(rows(m) == 0 for m in h.received['contact_wrenches'][seen:])
    assert late_controller_gets_empty(h)
    clock.stop()
    record('faults', case='wall_clock_stamps_then_clock',
           injected='use_sim_time, inputs stamped with wall-clock time before the first '
           '/clock, then /clock 100 s',
           diagnostics='WARN; contact_wrenches: withdrawn (future_stamp), no negative age',
           outputs=f'target withdrawn {1000 * took:.0f} ms after /clock started; wrenches '
           'not solved, ~/plan refuses (future object pose)')


def call_status(h):
    client = h.peer.create_client(Trigger, '/grasp_planner/status')
    assert client.wait_for_service(timeout_sec=WAIT)
    future = client.call_async(Trigger.Request())
    assert wait_until(future.done), 'no reply from ~/status'
    return future.result()


# --- item 3: stamps no clock can give, and exceptions that must not reach the executor -------

@pytest.fixture
def check_fields(monkeypatch):
    """Make rclpy check field ranges of new Time messages, as ROS_PYTHON_CHECK_FIELDS=1."""
    from builtin_interfaces.msg import _time
    monkeypatch.setattr(_time, 'ros_python_check_fields', '1')


def test_valid_stamp_ns_refuses_stamps_no_clock_gives():
    assert node_module.valid_stamp_ns(Time(sec=2 ** 31 - 1, nanosec=999_999_999)) == \
        node_module.MAX_STAMP_NS
    for sec, nanosec in ((2 ** 31 - 1, 2 ** 32 - 1), (5, 1_000_000_000), (-1, 0)):
        stamp = Time(check_fields=False)
        stamp._sec, stamp._nanosec = sec, nanosec  # as a peer without field checks sends it
        with pytest.raises(msg_adapters.RejectedInput) as caught:
            node_module.valid_stamp_ns(stamp)
        assert caught.value.reason_code == 'invalid_stamp'
    with pytest.raises(ValueError):
        node_module.ns_to_time(node_module.MAX_STAMP_NS + 1)
    with pytest.raises(ValueError):
        node_module.ns_to_time(-1)


@pytest.mark.parametrize('overrides', [{'max_input_age': 0.0}, {'use_sim_time': True}],
                         ids=['no_age_checks', 'sim_time_before_clock'])
def test_an_unnormalized_stamp_is_rejected_and_the_node_keeps_running(harness, check_fields,
                                                                      overrides):
    h = harness(overrides)
    h.plan_tripod()
    bad = Time(sec=2 ** 31 - 1, nanosec=2 ** 32 - 1)  # both in their field ranges
    before = h.node.rejections.snapshot().get('invalid_stamp', 0)
    h.publish_pose(stamp=bad)
    assert wait_until(lambda: h.node.rejections.snapshot().get('invalid_stamp', 0) > before)
    reply = h.call_plan()
    assert reply.success, reply.message
    assert h.thread.is_alive(), 'an exception reached the executor'
    stamp = h.received['contact_wrenches'][-1]  # every output stamp stays representable
    assert 0 <= h.received['ranked_grasps'][-1].header.stamp.sec < 2 ** 31
    assert rows(stamp) == 3
    sim = bool(overrides.get('use_sim_time'))
    record('bad_inputs', case=f'pose_unnormalized_stamp_{"sim_time" if sim else "no_age"}',
           topic='~/object_pose', input='sec 2^31 - 1, nanosec 2^32 - 1 (field checks on; '
           f'{"sim time before /clock" if sim else "max_input_age 0"})',
           reason='invalid_stamp', result='rejected, counted; ~/plan answers, the node runs',
           warned=True)


def test_an_exception_while_publishing_reaches_no_executor(harness, monkeypatch):
    h = harness()
    h.plan_tripod()

    def broken(*args, **kwargs):
        raise RuntimeError('a bug in the marker builder')
    monkeypatch.setattr(msg_adapters, 'grasp_markers', broken)
    h.publish_candidates(tripod_contacts(radius=0.06))
    reply = h.call_plan()
    assert not reply.success and 'a bug in the marker builder' in reply.message
    assert h.thread.is_alive(), 'an exception reached the executor'
    assert h.node.last_result.reason == 'internal_error'
    assert json.loads(call_status(h).message)['published']['contact_wrenches'] >= 1
    record('faults', case='publish_raises', injected='building an output raises RuntimeError',
           diagnostics='ERROR: not published: RuntimeError: ...',
           outputs='none new; ~/plan answers the reason, the executor runs on')


# --- item 7: the object_mesh file size is checked before reading -----------------------------

def sparse_file(path, size):
    with open(path, 'wb') as stream:
        stream.truncate(size)  # no disk blocks: only the size says it is large
    return str(path)


def test_a_mesh_file_over_the_size_limit_is_refused_before_it_is_read(tmp_path, monkeypatch):
    huge = sparse_file(tmp_path / 'huge.stl', 100_000_000)  # 100 MB > 64 MB default
    reads = []
    real_open = open

    def watching_open(file, *args, **kwargs):
        if str(file) == huge:
            reads.append(file)
        return real_open(file, *args, **kwargs)
    monkeypatch.setattr('builtins.open', watching_open)
    monkeypatch.setattr(pathlib.Path, 'read_bytes', lambda self: reads.append(self) or b'')
    with pytest.raises(InvalidInputError, match='more than the limit of 64000000 bytes'):
        build_object_model(ModelSource('file', huge), from_values({}))
    assert reads == []  # refused on its size, not opened
    # Under the limit it is read as before.
    box = write_box_stl(tmp_path / 'box.stl')
    monkeypatch.undo()
    model, _ = build_object_model(ModelSource('file', box), from_values({}))
    assert len(model.faces) == 12
    bottle = str(demo_object_path())  # 121 684 bytes
    with pytest.raises(InvalidInputError, match='121684 bytes, more than the limit'):
        build_object_model(ModelSource('file', bottle),
                           from_values({'max_mesh_file_size': 0.1}))
    model, _ = build_object_model(ModelSource('file', bottle),
                                  from_values({'max_mesh_file_size': 0.2}))
    assert len(model.faces) == 2432


def test_the_node_refuses_an_oversized_object_mesh_and_keeps_answering(harness, client,
                                                                       tmp_path):
    h = harness()
    c = client()
    huge = sparse_file(tmp_path / 'huge.stl', 2_000_000_000)  # the 2 GB of the report
    start = time.monotonic()
    [result] = h.node.set_parameters([Parameter('object_mesh', value=huge)])
    took = time.monotonic() - start
    assert not result.successful and 'more than the limit' in result.reason, result.reason
    assert h.node.planner.object_model is None
    status, status_s = c.timed(c.status, Trigger.Request())
    assert status is not None and status.success
    record('bad_inputs', case='mesh_file_over_size_limit', topic='object_mesh (parameter)',
           input='a 2 GB sparse .stl file (max_mesh_file_size 64 MB)', reason='-',
           result=f'set refused in {1000 * took:.0f} ms with the size in the reason, nothing '
           f'read; ~/status answered in {1000 * status_s:.0f} ms', warned=False)


# --- items 6 and 9: large messages --------------------------------------------------------

def huge_pose_array(count, frame='object'):
    """Return the CDR bytes of a PoseArray of ``count`` identity poses (serialized once)."""
    msg = PoseArray(header=Header(frame_id=frame), poses=[Pose() for _ in range(count)])
    for pose in msg.poses:
        pose.orientation.w = 1.0
    return serialize_message(msg)


class Flood:
    """Publish the same serialized message on a topic back to back until stopped."""

    def __init__(self, node, topic, raw, pause=0.02):
        self.publisher = node.create_publisher(PoseArray, topic, 10)
        self.raw, self.pause, self.sent = raw, pause, 0
        self.stopped = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        assert wait_until(lambda: self.publisher.get_subscription_count() > 0)
        self.thread.start()
        return self

    def _run(self):
        while not self.stopped.wait(self.pause):
            self.publisher.publish(self.raw)
            self.sent += 1

    def stop(self):
        self.stopped.set()
        self.thread.join(WAIT)


#: Poses per message of the flood: far over max_candidates (seconds to deserialize).
FLOOD_POSES = 100_000


def test_a_stale_target_is_withdrawn_on_time_while_the_spinning_thread_is_blocked(
        harness, client, monkeypatch):
    age = 1.0
    h = harness({'max_input_age': age})
    controller = client()
    stamp = h.stamp()
    publish_inputs(h, stamp)
    controller.wrenches_after(0, lambda m: rows(m) == 3)
    seen = len(controller.wrenches)
    blocking = threading.Event()

    def slow_parser(*args, **kwargs):  # a callback that holds the spinning thread for 3 s
        blocking.set()
        time.sleep(3.0)
        raise msg_adapters.RejectedInput('non_finite', 'blocked on purpose')
    monkeypatch.setattr(msg_adapters, 'pose_stamped_to_transform', slow_parser)
    h.publish_pose()
    assert wait_until(blocking.is_set)
    withdrawn_at, _ = controller.wrenches_after(seen, lambda m: rows(m) == 0)
    kept_for = withdrawn_at - (stamp.sec + 1e-9 * stamp.nanosec)
    assert age <= kept_for < age + 0.5, kept_for
    record('faults', case='spinning_thread_blocked',
           injected='an input callback holds the spinning thread for 3 s; perception quiet',
           diagnostics='-', outputs=f'the target withdrawn {kept_for:.2f} s after its stamp '
           f'(max_input_age {age:g} s), by the watchdog thread')


@pytest.mark.parametrize('frame', ['', 'a', 'ab', 'abc', 'object', 'x' * 101])
@pytest.mark.parametrize('count', [0, 1, 7, 1000])
def test_pose_array_length_reads_the_count_of_serialized_pose_arrays(frame, count):
    msg = PoseArray(header=Header(frame_id=frame), poses=[Pose() for _ in range(count)])
    assert msg_adapters.pose_array_length(serialize_message(msg)) == count


def test_pose_array_length_reads_big_endian_and_refuses_to_guess():
    body = struct.pack('>iII', 5, 6, 2) + b'a\x00' + b'\x00\x00' + struct.pack('>I', 123456)
    assert msg_adapters.pose_array_length(b'\x00\x00\x00\x00' + body) == 123456
    assert msg_adapters.pose_array_length(b'\x00\x01\x00\x00' + b'\x00' * 5) is None
    assert msg_adapters.pose_array_length(b'\x00\x07\x00\x00' + body) is None  # XCDR2
    truncated = b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 1000) + b'x' * 8
    assert msg_adapters.pose_array_length(truncated) is None


def test_pose_arrays_over_max_candidates_are_rejected_before_deserializing(harness, client):
    age = 1.0
    h = harness({'max_input_age': age})
    controller = client()
    h.plan_tripod()
    raw = huge_pose_array(FLOOD_POSES)
    flood = Flood(h.peer, '/grasp_planner/contact_candidates', raw).start()
    start = time.time()  # the controller's clock
    try:
        seen = len(controller.wrenches)
        pushes = 0
        while time.time() - start < 4.0:  # a controller's wrench stream, at 10 Hz
            h.publish_pose()
            h.push(-2.0 - 0.01 * (pushes % 50))
            pushes += 1
            time.sleep(0.1)
        rejected = h.node.rejections.snapshot()
    finally:
        flood.stop()
    with controller.lock:
        times = [t for t, m in controller.wrenches[seen:] if rows(m) == 3]
    gaps = np.diff([start] + times)
    assert rejected.get('too_many_points', 0) >= 1, 'the flood never reached the node'
    # The inputs were taken on time: none went stale waiting behind a huge message, and the
    # wrench stream was answered throughout; the huge messages were rejected as they came.
    assert rejected.get('stale_stamp', 0) == 0, rejected
    assert len(times) >= 10 and gaps.max() < age, (len(times), gaps.max())
    assert rejected['too_many_points'] >= 3, rejected
    record('faults', case='huge_pose_arrays_and_an_input_stream',
           injected=f'PoseArrays of {FLOOD_POSES} poses ({len(raw) / 1e6:.1f} MB) back to '
           'back, with poses and wrenches at 10 Hz',
           diagnostics=f'rejected.too_many_points {rejected.get("too_many_points", 0)} (read '
           'from the serialized size), rejected.stale_stamp 0',
           outputs=f'{len(times)} targets re-solved, largest gap {1000 * gaps.max():.0f} ms')


def test_sigint_while_large_messages_arrive_exits_cleanly(tmp_path):
    # The largest PoseArrays the node deserializes (max_candidates 1024), back to back: the
    # spinning thread spends most of its time converting them when SIGINT lands.
    raw = huge_pose_array(1024)
    codes = []
    for attempt in range(4):
        node = NodeProcess(f'/sigint_{attempt}', tmp_path / f'node{attempt}.log',
                           {'max_input_age': 1.0, 'max_candidates': 1024})
        peer = Peer(node.namespace)
        try:
            peer.wait_ready()
            flood = Flood(peer.node, node.topic('contact_candidates'), raw, pause=0.0).start()
            try:
                time.sleep(1.5)  # the spinning thread deserializes one message after another
                node.process.send_signal(signal.SIGINT)
                codes.append(node.process.wait(timeout=30.0))
            finally:
                flood.stop()
        finally:
            node.kill()
            peer.close()
    log = '\n'.join((tmp_path / f'node{i}.log').read_text() for i in range(len(codes)))
    assert codes == [0] * len(codes), f'exit codes {codes}:\n{log[-3000:]}'
    assert 'Traceback' not in log, log[-3000:]
    record('faults', case='sigint_under_large_messages',
           injected=f'SIGINT while PoseArrays of 1024 poses (max_candidates) arrive back to '
           f'back ({len(codes)} runs)', diagnostics='-',
           outputs='exit code 0 each time, no traceback')

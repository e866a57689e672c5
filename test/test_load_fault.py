"""
Bounded load and fault tests of the node running as its own process (issue 7).

- Load: poses and candidate sets at 100 Hz for a fixed duration while each plan takes far
  longer than 10 ms. Only the newest inputs are planned (the one-slot mailbox), memory stays
  flat, parameter and status services answer during planning, and once the inputs stop the
  last output is the plan of the newest input. Measured: latency of the newest input, output
  age, RSS, messages dropped by the transport and superseded in the mailbox.
- Fault: the node is killed with SIGKILL while a controller holds its target, and restarted.
  With no fresh inputs it publishes nothing (a late-joining controller gets no stale target);
  once perception publishes again it plans, and the late controller gets the same target,
  freshly stamped (transient local).

Both are sized to finish in well under two minutes together; the numbers go to
docs/reliability.md (``python -m grasp_planner.tools.reliability_report``).
"""

import json
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseArray, PoseStamped
from grasp_planner.core import Contact
from grasp_planner.ros.node import INPUT_QOS, LATCHED_QOS
import msg_adapters
import numpy as np
import pytest
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.executors import MultiThreadedExecutor
from reliability_record import record
from std_msgs.msg import Float64MultiArray, Header
from std_srvs.srv import Trigger
from test_node import tripod_contacts, wait_until

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: Generous bounds: other test runs share the two cores.
START_TIMEOUT = 30.0
REPLY_TIMEOUT = 10.0
RATE = 100.0
LOAD_SECONDS = 8.0
#: Candidates per set in the load test: each plan ranks C(8, 3) = 56 combinations anew.
LOAD_CANDIDATES = 8


def rss_mb(pid):
    """Return the resident set size of a process [MB] (Linux /proc)."""
    for line in pathlib.Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError('no VmRSS')


class NodeProcess:
    """``python -m grasp_planner.ros.node`` in a namespace of its own, as a subprocess."""

    def __init__(self, namespace, log_path, parameters):
        self.namespace = namespace
        args = [sys.executable, '-m', 'grasp_planner.ros.node', '--ros-args',
                '-r', f'__ns:={namespace}', '--log-level', 'warn']
        for name, value in parameters.items():
            args += ['-p', f'{name}:={value}']
        env = dict(os.environ)
        env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT),
                                                          env.get('PYTHONPATH', '')]))
        self.log = open(log_path, 'ab')
        self.started = time.monotonic()
        self.process = subprocess.Popen(args, cwd=str(ROOT), env=env, stdout=self.log,
                                        stderr=subprocess.STDOUT)

    @property
    def pid(self):
        return self.process.pid

    def topic(self, name):
        return f'{self.namespace}/grasp_planner/{name}'

    def kill(self, sig=signal.SIGKILL):
        if self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10.0)
        self.log.close()


class Peer:
    """Perception, controllers and service clients in this process, on their own executor."""

    def __init__(self, namespace):
        self.namespace = namespace
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('load_fault_peer', context=self.context)
        self.lock = threading.Lock()
        base = f'{namespace}/grasp_planner'
        self.pose_pub = self.node.create_publisher(PoseStamped, f'{base}/object_pose',
                                                   INPUT_QOS)
        self.candidates_pub = self.node.create_publisher(
            PoseArray, f'{base}/contact_candidates', INPUT_QOS)
        self.status = self.node.create_client(Trigger, f'{base}/status')
        self.parameters = self.node.create_client(GetParameters, f'{base}/get_parameters')
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def controller(self, name='contact_wrenches', kind=Float64MultiArray):
        """Subscribe as a controller does (reliable, transient local); return its messages."""
        store = []

        def callback(msg):
            with self.lock:
                store.append((time.time(), msg))
        self.node.create_subscription(kind, f'{self.namespace}/grasp_planner/{name}',
                                      callback, LATCHED_QOS)
        return store

    def call(self, client, request, timeout=REPLY_TIMEOUT):
        """Call a service; return (response or None, seconds)."""
        start = time.monotonic()
        future = client.call_async(request)
        done = wait_until(future.done, timeout=timeout)
        elapsed = time.monotonic() - start
        if not done:
            client.remove_pending_request(future)
            return None, elapsed
        return future.result(), elapsed

    def node_status(self):
        reply, _ = self.call(self.status, Trigger.Request())
        return None if reply is None else json.loads(reply.message)

    def wait_ready(self):
        """
        Wait until a node answers ~/status.

        Discovery may still list a killed node's service and subscriptions for a while, so
        only an answer proves the new process is up. A client once matched with a killed
        server may never get an answer from its restarted successor (Fast DDS; reported as
        ros2/ros2#502, a fresh-clone run here waited 30 s in vain), so an unanswered call
        replaces the client with a new one.
        """
        deadline = time.monotonic() + START_TIMEOUT
        while time.monotonic() < deadline:
            if self.status.wait_for_service(timeout_sec=1.0):
                reply, _ = self.call(self.status, Trigger.Request(), timeout=1.0)
                if reply is not None:
                    break
                # The old client is left to the node (destroyed with it), not destroyed while
                # the executor may be waiting on it.
                self.status = self.node.create_client(Trigger, self.status.srv_name)
        else:
            raise AssertionError('the node never answered ~/status')
        assert wait_until(lambda: self.pose_pub.get_subscription_count() > 0
                          and self.candidates_pub.get_subscription_count() > 0,
                          timeout=START_TIMEOUT)

    def publish(self, stamp_ns, contacts):
        header = Header(frame_id='world', stamp=_time(stamp_ns))
        pose = PoseStamped(header=header)
        pose.pose.orientation.w = 1.0
        self.pose_pub.publish(pose)
        self.candidates_pub.publish(msg_adapters.contacts_to_pose_array(
            contacts, Header(frame_id='object', stamp=_time(stamp_ns))))

    def close(self):
        self.executor.shutdown(timeout_sec=5.0)
        # The spin thread leaves its wait set first (test_node.Harness.close says why).
        self.thread.join(5.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _time(stamp_ns):
    return Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)


def perturbed_ring(rng, count=LOAD_CANDIDATES):
    """Return a new candidate set: a ring of inward contacts with jittered angles."""
    contacts = []
    for angle in 2 * np.pi * np.arange(count) / count + rng.normal(0.0, 0.05, count):
        outward = np.array([np.cos(angle), np.sin(angle), rng.normal(0.0, 0.1)])
        outward /= np.linalg.norm(outward)
        contacts.append(Contact(0.05 * outward, -outward))
    return contacts


@pytest.fixture
def processes():
    started = []
    yield started
    for item in started:
        item.kill()


def stamp_of(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_load_newest_inputs_are_planned_with_flat_memory(tmp_path, processes):
    namespace = '/load_test'
    node = NodeProcess(namespace, tmp_path / 'node.log',
                       {'max_input_age': 10.0, 'planning_timeout': 60.0, 'max_grasps': 3})
    processes.append(node)
    peer = Peer(namespace)
    try:
        peer.wait_ready()
        # The force kernel (numba, about 60 MB with LLVM) loads on a thread of its own at
        # start, while the first plans use Clarabel: memory is measured once it is in.
        assert wait_until(lambda: (peer.node_status() or {}).get('force_kernel') == 'loaded',
                          timeout=120.0), 'the force kernel never loaded'
        ranked = peer.controller('ranked_grasps', PoseArray)
        rng = np.random.default_rng(7)
        sent, samples, replies = 0, [], []
        rss_start = None
        start = time.monotonic()
        next_sample = start + 1.0
        period = 1.0 / RATE
        stop_at = start + LOAD_SECONDS
        last_stamp = 0
        while time.monotonic() < stop_at:
            tick = start + sent * period
            delay = tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            last_stamp = time.time_ns()
            peer.publish(last_stamp, perturbed_ring(rng))
            sent += 1
            now = time.monotonic()
            if now >= next_sample:
                samples.append((now - start, rss_mb(node.pid)))
                # From the first sample after a plan was published.
                if rss_start is None and ranked:
                    rss_start = samples[-1][1]
                # The executor answers while the worker plans: a parameter get and ~/status.
                request = GetParameters.Request(names=['fingers'])
                reply, seconds = peer.call(peer.parameters, request)
                assert reply is not None and reply.values[0].integer_value == 3
                replies.append(seconds)
                next_sample = now + 1.0
        sent_at = time.time()
        assert rss_start is not None, 'no plan was published during the load'
        # The last output must be the plan of the newest input.
        assert wait_until(lambda: ranked and stamp_of(ranked[-1][1]) == last_stamp,
                          timeout=60.0), 'the newest input was never planned'
        newest_latency = ranked[-1][0] - sent_at
        rss_end = rss_mb(node.pid)
        status = peer.node_status()
        assert status is not None
        received = status['received']['contact_candidates']
        planned = status['published']['ranked_grasps']
        worker = status['planning']
        ages = [t - stamp_of(m) * 1e-9 for t, m in ranked]
    finally:
        peer.close()
    dropped = sent - received
    growth = rss_end - rss_start
    print(f'load: sent {sent} candidate sets at {RATE:g} Hz for {LOAD_SECONDS:g} s, node '
          f'received {received}, planned {planned}; newest input -> output '
          f'{newest_latency * 1000:.0f} ms; RSS {rss_start:.1f} -> {rss_end:.1f} MB')
    # Loose bounds: behaviour, not speed. The peer's own send rate depends on the machine's
    # load (374 of 800 sets on a loaded 2-core run); the test needs inputs that outpace
    # planning, which the next two lines check.
    assert sent >= 100, f'the peer sent only {sent} candidate sets: no load was applied'
    assert 0 < planned < received, 'planning was not slower than the inputs, or nothing ran'
    assert worker['superseded'] > 0 and worker['jobs'] < worker['requests']
    assert growth < 40.0, f'RSS grew by {growth:.1f} MB'
    assert max(replies) < REPLY_TIMEOUT
    record('load', rate_hz=RATE, seconds=LOAD_SECONDS, candidates_per_set=LOAD_CANDIDATES,
           sent=sent, received=received, dropped_by_transport=dropped,
           planned=planned, requests=worker['requests'], jobs=worker['jobs'],
           superseded=worker['superseded'],
           newest_input_latency_s=newest_latency,
           output_age_median_s=float(np.median(ages)), output_age_max_s=float(np.max(ages)),
           rss_start_mb=rss_start, rss_end_mb=rss_end, rss_growth_mb=growth,
           service_reply_max_s=max(replies), service_reply_median_s=float(np.median(replies)))


def test_sigkill_and_restart_republish_no_stale_target(tmp_path, processes):
    namespace = '/fault_test'
    parameters = {'max_input_age': 2.0, 'planning_timeout': 30.0}
    first = NodeProcess(namespace, tmp_path / 'first.log', parameters)
    processes.append(first)
    peer = Peer(namespace)
    perceiving = threading.Event()
    stop = threading.Event()

    def perception():
        while not stop.is_set():
            if perceiving.is_set():
                peer.publish(time.time_ns(), tripod_contacts())
            time.sleep(0.1)
    thread = threading.Thread(target=perception, daemon=True)
    try:
        peer.wait_ready()
        early = peer.controller()
        thread.start()
        perceiving.set()
        assert wait_until(lambda: any(len(m.data) for _, m in early), timeout=START_TIMEOUT)
        target = msg_adapters.multiarray_to_contact_wrenches(
            next(m for _, m in early if len(m.data)))
        perceiving.clear()
        time.sleep(0.3)
        first.kill(signal.SIGKILL)
        killed_at = time.time()
        assert first.process.returncode == -signal.SIGKILL
        seen_by_early = len(early)

        second = NodeProcess(namespace, tmp_path / 'second.log', parameters)
        processes.append(second)
        peer.wait_ready()
        ready_after = time.monotonic() - second.started
        late = peer.controller()
        # No fresh inputs: nothing is published, so nothing stale reaches anyone.
        time.sleep(2.0)
        assert late == [], f'a stale target was republished after the restart: {late}'
        assert len(early) == seen_by_early
        status = peer.node_status()
        assert status['published']['contact_wrenches'] == 0

        resumed = time.time()
        perceiving.set()
        assert wait_until(lambda: any(len(m.data) for _, m in late), timeout=START_TIMEOUT), \
            'the late controller never got the target after the restart'
        arrived, msg = next((t, m) for t, m in late if len(m.data))
        np.testing.assert_allclose(msg_adapters.multiarray_to_contact_wrenches(msg), target,
                                   atol=1e-6)
        perceiving.clear()
        # And once perception is quiet again the target is withdrawn, latched for newcomers.
        assert wait_until(lambda: len(late[-1][1].data) == 0, timeout=START_TIMEOUT)
        newcomer = peer.controller()
        assert wait_until(lambda: newcomer, timeout=REPLY_TIMEOUT)
        assert len(newcomer[-1][1].data) == 0, 'a newcomer got a stale target'
        ranked = peer.controller('ranked_grasps', PoseArray)
        assert wait_until(lambda: ranked, timeout=REPLY_TIMEOUT)
        assert stamp_of(ranked[-1][1]) * 1e-9 > killed_at  # everything is from the new run
    finally:
        stop.set()
        if thread.is_alive():
            thread.join(5.0)
        peer.close()
    record('restart', signal='SIGKILL', restart_ready_s=ready_after,
           quiet_after_restart_s=2.0, republished_before_inputs=0,
           target_after_inputs_s=arrived - resumed, same_target=True,
           withdrawn_when_quiet=True)

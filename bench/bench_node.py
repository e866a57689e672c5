"""
Benchmark of the grasp_planner node as deployed (issue 6, target 3).

The node runs as its console script does, in a process of its own (``python -m
grasp_planner.ros.node --ros-args -p ...``, on the executor of
``grasp_planner.ros.node.spin``); this process is the peer, a controller and a perception
stand-in on a SingleThreadedExecutor, in a DDS domain of their own with localhost-only
discovery. Three measurements:

- ``~/external_wrench`` streamed at 200 Hz for a few seconds after one plan: every wrench
  carries a sequence number in its force x component (1 mN per message), which the target
  wrenches on ``~/contact_wrenches`` give back (their forces sum to minus the external force),
  so each output is matched to its input exactly. Latency is from the publish call to the
  arrival of the matched output here: the node's receipt-to-publish time plus two DDS hops.
  Queue growth would show as outputs lagging further behind: the table gives the p50 of the
  first and of the last second. The node's ``~/status`` gives how many wrenches it received
  and how many jobs its planning worker ran.
- The same stream while candidate sets arrive at 10 Hz, so that the worker searches all the
  time (not part of the target: it shows what the search thread costs the wrench callback).
- ``~/contact_candidates`` at 10 Hz with N = 40 candidates and fingers = 3: the node's
  planning time (``~/status`` ``last_planning_time_s``: ranking and force optimization) and
  the end-to-end time (publish to the arrival of ``~/ranked_grasps``: conversion, planning,
  messages, two DDS hops), against ``rank_grasps`` called here on the same candidates with the
  node's arguments while the node is idle.

Run it through ``make bench`` (bench/run.py) or alone: ``python -m bench.bench_node``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Optional

from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
from grasp_planner.core import Contact, rank_grasps
from grasp_planner.core._fast_hull import KERNELS
from grasp_planner.planning.parameters import GraspPlannerParameters
from grasp_planner.planning.planner import automatic_torque_scale, contacts_with_parameters
from grasp_planner.ros.node import INPUT_QOS
import msg_adapters
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, Header
from std_srvs.srv import Trigger

WRENCH_RATE = 200.0
CANDIDATE_RATE = 10.0
CANDIDATES = 40
FINGERS = 3
MASS = 0.5
GRAVITY = 9.80665
#: Force x per sequence number of a streamed wrench [N].
SEQUENCE_FORCE = 1e-3
#: Target 3: p99 latency of the wrench stream and the node's overhead over the core search.
TARGET_P99 = 0.010
TARGET_OVERHEAD = 0.20
#: Issue 18, target 4: median end to end of a plan at N = 40 [s].
TARGET_END_TO_END = 0.100
#: The benchmark's DDS domain (make test uses 1 to 100).
DOMAIN_ID = 101 + os.getpid() % 100
#: The node's parameters: 3 fingers, a 0.5 kg object, inputs that do not age during the run.
NODE_PARAMETERS = {'fingers': FINGERS, 'object_mass': MASS, 'max_input_age': 60.0,
                   'planning_timeout': 30.0}
#: Deep enough to keep every output the node publishes (its publishers keep the last one).
COLLECT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def sphere_candidates(count: int, radius: float = 0.05) -> list[Contact]:
    """
    Return candidates on a sphere (Fibonacci lattice), normals inward.

    Parameters
    ----------
    count : int
        Number of candidates N.
    radius : float [m]
        Sphere radius.

    Returns
    -------
    list of Contact

    """
    golden = math.pi * (3.0 - math.sqrt(5.0))
    contacts = []
    for index in range(count):
        z = 1.0 - 2.0 * (index + 0.5) / count
        ring = math.sqrt(1.0 - z * z)
        outward = np.array([ring * math.cos(golden * index), ring * math.sin(golden * index),
                            z])
        contacts.append(Contact(radius * outward, -outward))
    return contacts


def percentile(values: list[float], fraction: float) -> float:
    """Return the nearest-rank percentile of values (0 < fraction <= 1), nan when empty."""
    if not values:
        return math.nan
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(fraction * len(ordered)) - 1))]


def wait_until(condition: Any, timeout: float = 30.0, poll: float = 0.002) -> Any:
    """Poll condition until it is true or timeout [s] passes; return its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(poll)
    return condition()


def sleep_until(deadline: float) -> None:
    """Sleep until perf_counter reaches deadline."""
    remaining = deadline - time.perf_counter()
    if remaining > 0.0:
        time.sleep(remaining)


class NodeProcess:
    """
    The grasp_planner node in a process of its own, as ``ros2 run`` would start it.

    Parameters
    ----------
    parameters : dict
        ``-p name:=value`` arguments.
    log : Path
        File for the node's output.

    """

    def __init__(self, parameters: dict[str, Any], log: Path) -> None:
        arguments = [sys.executable, '-m', 'grasp_planner.ros.node', '--ros-args']
        for name, value in parameters.items():
            arguments += ['-p', f'{name}:={value}']
        env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        self._log = open(log, 'wb')  # noqa: SIM115 - closed in stop()
        self.process = subprocess.Popen(arguments, env=env, stdout=self._log,
                                        stderr=subprocess.STDOUT)

    def stop(self) -> None:
        """Stop the node with SIGINT (a clean shutdown), killing it if it hangs."""
        if self.process.poll() is None:
            self.process.send_signal(2)
            try:
                self.process.wait(10.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()


class Peer:
    """A controller and perception stand-in: publishes the node's inputs, collects outputs."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.node = rclpy.create_node('bench_peer', context=self.context)
        self.lock = threading.Lock()
        self.wrenches: list[tuple[float, Any]] = []
        self.ranked: list[tuple[float, Any]] = []
        self.node.create_subscription(Float64MultiArray, '/grasp_planner/contact_wrenches',
                                      self._collect(self.wrenches), COLLECT_QOS)
        self.node.create_subscription(PoseArray, '/grasp_planner/ranked_grasps',
                                      self._collect(self.ranked), COLLECT_QOS)
        self.pose_pub = self.node.create_publisher(PoseStamped, '/grasp_planner/object_pose',
                                                   INPUT_QOS)
        self.candidates_pub = self.node.create_publisher(
            PoseArray, '/grasp_planner/contact_candidates', 10)
        self.wrench_pub = self.node.create_publisher(
            WrenchStamped, '/grasp_planner/external_wrench', 10)
        self.status_client = self.node.create_client(Trigger, '/grasp_planner/status')
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _collect(self, store: list[tuple[float, Any]]) -> Any:
        def collect(msg: Any) -> None:
            now = time.perf_counter()
            with self.lock:
                store.append((now, msg))
        return collect

    def connect(self, timeout: float = 120.0) -> None:
        """Wait for the node's status service and for its input subscriptions."""
        if not self.status_client.wait_for_service(timeout_sec=timeout):
            raise RuntimeError(f'the node did not start within {timeout:g} s')
        for publisher in (self.pose_pub, self.candidates_pub, self.wrench_pub):
            if not wait_until(lambda p=publisher: p.get_subscription_count() > 0, timeout):
                raise RuntimeError(f'the node does not subscribe to {publisher.topic_name}')

    def give_pose(self) -> None:
        """Publish the object pose until the node has it (the pose topic is best effort)."""
        while not wait_until(lambda: self.status()['received']['object_pose'] > 0, 0.5, 0.05):
            self.publish_pose()

    def status(self) -> dict[str, Any]:
        """Return the node's ``~/status`` reply."""
        future = self.status_client.call_async(Trigger.Request())
        if not wait_until(future.done, 10.0, 0.0005):
            raise RuntimeError('no ~/status reply within 10 s')
        return json.loads(future.result().message)

    def idle(self) -> bool:
        """Return True when the node's planning worker neither runs nor waits for a job."""
        return not self.status()['busy']

    def stamp(self) -> Any:
        """Return this node's clock as a message stamp."""
        return self.node.get_clock().now().to_msg()

    def publish_pose(self) -> None:
        """Publish the identity pose of the object in the world frame."""
        msg = PoseStamped(header=Header(frame_id='world', stamp=self.stamp()))
        msg.pose.orientation.w = 1.0
        self.pose_pub.publish(msg)

    def publish_candidates(self, contacts: list[Contact]) -> float:
        """Publish candidates in the object frame; return the perf_counter time."""
        msg = msg_adapters.contacts_to_pose_array(
            contacts, Header(frame_id='object', stamp=self.stamp()))
        sent = time.perf_counter()
        self.candidates_pub.publish(msg)
        return sent

    def publish_wrench(self, sequence: int, elapsed: float) -> float:
        """Publish an external wrench carrying its sequence number; return the send time."""
        msg = WrenchStamped(header=Header(frame_id='world', stamp=self.stamp()))
        msg.wrench.force.x = SEQUENCE_FORCE * sequence
        msg.wrench.force.z = -MASS * GRAVITY * (1.0 + 0.2 * math.sin(2.0 * math.pi * elapsed))
        msg.wrench.torque.y = 0.01 * math.cos(2.0 * math.pi * elapsed)
        sent = time.perf_counter()
        self.wrench_pub.publish(msg)
        return sent

    def close(self) -> None:
        """Shut the executor, the node and the context down."""
        self.executor.shutdown(timeout_sec=5.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        self.thread.join(5.0)


def stream_wrenches(peer: Peer, duration: float,
                    candidates: Optional[list[Contact]] = None) -> dict[str, Any]:
    """
    Stream external wrenches at WRENCH_RATE; return the latency and rate figures.

    With ``candidates``, the candidate set is published again at CANDIDATE_RATE meanwhile, so
    that the node plans during the stream.
    """
    with peer.lock:
        seen = len(peer.wrenches)
    before = peer.status()
    sent: list[float] = []
    start = time.perf_counter()
    period = 1.0 / WRENCH_RATE
    next_candidates = start
    while len(sent) < int(duration * WRENCH_RATE):
        sleep_until(start + len(sent) * period)
        sent.append(peer.publish_wrench(len(sent), time.perf_counter() - start))
        if candidates is not None and time.perf_counter() >= next_candidates:
            peer.publish_candidates(candidates)
            next_candidates += 1.0 / CANDIDATE_RATE
    end = time.perf_counter()
    wait_until(peer.idle, 30.0, 0.01)
    time.sleep(0.3)
    after = peer.status()
    with peer.lock:
        outputs = peer.wrenches[seen:]
    latencies: dict[int, float] = {}
    for received, msg in outputs:
        rows = msg_adapters.multiarray_to_contact_wrenches(msg)
        if rows.shape[0] == 0:
            continue
        sequence = round(-float(rows[:, 0].sum()) / SEQUENCE_FORCE)
        if 0 <= sequence < len(sent) and sequence not in latencies:
            latencies[sequence] = received - sent[sequence]
    values = list(latencies.values())
    first = [latencies[i] for i in latencies if sent[i] - start < 1.0]
    last = [latencies[i] for i in latencies if sent[i] - start >= duration - 1.0]

    def grown(key: str, inner: Optional[str] = None) -> int:
        if inner is None:
            return after[key] - before[key]
        return after[key][inner] - before[key][inner]
    return {
        'sent': len(sent), 'input_rate': len(sent) / (end - start),
        'received': grown('received', 'external_wrench'),
        'outputs': len(latencies), 'output_rate': len(latencies) / (end - start),
        'p50': percentile(values, 0.5), 'p99': percentile(values, 0.99),
        'max': max(values) if values else math.nan,
        'first_p50': percentile(first, 0.5), 'last_p50': percentile(last, 0.5),
        'jobs': grown('planning', 'jobs'),
    }


def stream_candidates(peer: Peer, contacts: list[Contact], count: int) -> dict[str, Any]:
    """
    Publish candidate sets at CANDIDATE_RATE, timing rank_grasps here in between.

    A set is published on its tick of the 10 Hz clock, or once the previous one is planned and
    the core search has been timed, whichever is later.
    """
    params = GraspPlannerParameters(fingers=FINGERS)
    core_contacts = contacts_with_parameters(contacts, params)
    center = np.zeros(3)
    scale = automatic_torque_scale(core_contacts, center)

    def core_search() -> list[Any]:
        return rank_grasps(core_contacts, fingers=params.fingers, center_of_mass=center,
                           torque_scale=scale, cone_edges=params.cone_edges,
                           metric=params.quality_metric, max_grasps=params.max_grasps)

    core_search()
    with peer.lock:
        seen = len(peer.ranked)
    sent: list[float] = []
    direct: list[float] = []
    planning: list[float] = []
    period = 1.0 / CANDIDATE_RATE
    start = time.perf_counter()
    for index in range(count):
        sleep_until(start + index * period)
        sent.append(peer.publish_candidates(contacts))
        wait_until(lambda: len(peer.ranked) > seen + index, 10.0)
        wait_until(peer.idle, 10.0, 0.005)
        planning.append(peer.status()['last_planning_time_s'])
        # The core search alone, here, while the node is idle.
        begin = time.perf_counter()
        grasps = core_search()
        direct.append(time.perf_counter() - begin)
    with peer.lock:
        ranked = peer.ranked[seen:]
    end_to_end = [received - s for (received, _), s in zip(ranked, sent)]
    return {
        'plans': count, 'outputs': len(ranked), 'grasps': len(grasps),
        'direct': statistics.median(direct), 'planning': statistics.median(planning),
        'end_to_end': statistics.median(end_to_end) if end_to_end else math.nan,
    }


def run(quick: bool = False) -> str:
    """
    Run the node benchmark; return its markdown section, as bench/run.py expects.

    ``quick``: shorter streams (a smoke test, not a measurement).
    """
    wrench_seconds = 1.5 if quick else 5.0
    candidate_sets = 3 if quick else 10
    contacts = sphere_candidates(CANDIDATES)
    # The core search alone, before the node starts, once its compiled kernels are loaded
    # (the node loads them at start-up too, and is timed only after its first plan).
    KERNELS.wait()
    KERNELS.wait_search()
    alone_contacts = contacts_with_parameters(contacts, GraspPlannerParameters(fingers=FINGERS))
    alone = []
    for _ in range(2 if quick else 3):
        begin = time.perf_counter()
        rank_grasps(alone_contacts, fingers=FINGERS, center_of_mass=np.zeros(3),
                    torque_scale=automatic_torque_scale(alone_contacts, np.zeros(3)))
        alone.append(time.perf_counter() - begin)
    with tempfile.TemporaryDirectory(prefix='bench_node_') as scratch:
        node = NodeProcess(NODE_PARAMETERS, Path(scratch) / 'node.log')
        peer = Peer()
        try:
            peer.connect()
            peer.give_pose()
            peer.publish_candidates(contacts)
            if not wait_until(lambda: peer.wrenches and len(peer.wrenches[-1][1].data) > 0,
                              60.0):
                raise RuntimeError('the node published no contact wrenches')
            wait_until(peer.idle, 30.0, 0.01)
            time.sleep(0.5)
            alone_wrench = stream_wrenches(peer, wrench_seconds)
            planning_wrench = stream_wrenches(peer, wrench_seconds, contacts)
            search = stream_candidates(peer, contacts, candidate_sets)
        finally:
            peer.close()
            node.stop()
            log = (Path(scratch) / 'node.log').read_text(errors='replace')
    ms = 1e3
    planning_overhead = search['planning'] / search['direct'] - 1.0
    end_overhead = search['end_to_end'] / search['direct'] - 1.0

    def met(wrench: dict[str, Any]) -> bool:
        return bool(wrench['p99'] < TARGET_P99 and wrench['outputs'] >= 0.99 * wrench['sent'])

    def row(name: str, wrench: dict[str, Any]) -> str:
        return (f'| {name} | {wrench["sent"]} | {wrench["input_rate"]:.1f} | '
                f'{wrench["received"]} | {wrench["outputs"]} | {wrench["output_rate"]:.1f} | '
                f'{wrench["p50"] * ms:.2f} | {wrench["p99"] * ms:.2f} | '
                f'{wrench["max"] * ms:.2f} | {wrench["first_p50"] * ms:.2f} / '
                f'{wrench["last_p50"] * ms:.2f} | {wrench["jobs"]} |')

    verdict = ('met' if met(alone_wrench) and end_overhead < TARGET_OVERHEAD else 'NOT met')
    errors = [line for line in log.splitlines() if '[ERROR]' in line or 'Traceback' in line]
    return '\n'.join([
        '## Node: streamed external wrenches and candidates',
        '',
        'The node as `grasp_planner_node` runs it, in a process of its own (`.venv/bin/python -m '
        'grasp_planner.ros.node --ros-args '
        + ' '.join(f'-p {k}:={v}' for k, v in NODE_PARAMETERS.items())
        + '`), and a peer process (this one, a SingleThreadedExecutor) publishing its inputs and '
        f'receiving its outputs, on localhost. {CANDIDATES} candidates on a 5 cm sphere, '
        f'fingers = {FINGERS}, object mass {MASS} kg.',
        '',
        f'### `~/external_wrench` at {WRENCH_RATE:.0f} Hz for {wrench_seconds:g} s',
        '',
        'Latency: publish to the arrival of the matched `~/contact_wrenches` here (each wrench '
        'carries its sequence number), so two DDS hops included. Received: wrench callbacks '
        'the node ran (its `~/status`). Worker jobs: re-optimizations handed to the planning '
        'thread, and plans; the wrench callback re-solves the published best grasp itself.',
        '',
        '| stream | sent | input rate [Hz] | received by the node | matched outputs | '
        'output rate [Hz] | p50 [ms] | p99 [ms] | max [ms] | p50 first / last second [ms] | '
        'worker jobs |',
        '|---|---|---|---|---|---|---|---|---|---|---|',
        row('wrenches, after one plan', alone_wrench),
        row(f'wrenches, candidates at {CANDIDATE_RATE:.0f} Hz meanwhile (node planning)',
            planning_wrench),
        '',
        'The second row is not part of the target: the planning worker searches throughout, '
        "a Python thread that competes with the wrench callback for the interpreter's lock, "
        'and each finished plan publishes every output. The compiled search releases the lock, '
        'but the rest of a plan (the force targets of every ranked grasp, the outputs) holds '
        'it, and the faster the plans, the more of them per second: wrenches are answered '
        'between plans, and some are dropped while one is finished (the worker jobs column '
        'counts the plans).',
        '',
        f'### `~/contact_candidates` at {CANDIDATE_RATE:.0f} Hz (N = {CANDIDATES}, fingers = '
        f'{FINGERS})',
        '',
        f'{candidate_sets} candidate sets, each on its 10 Hz tick or once the previous one is '
        'planned and the core search timed, whichever is later. Node planning: '
        '`last_planning_time_s` of `~/status` (ranking and the force optimization of the '
        'ranked grasps). End to end: publish to the arrival of `~/ranked_grasps` here. Core: '
        "`rank_grasps` on the same candidates with the node's arguments, called here while "
        'the node is idle. Overhead: node / core - 1.',
        '',
        '| candidate sets | outputs | grasps | core alone [ms] | core between plans [ms] | '
        'node planning [ms] | overhead | end to end [ms] | overhead end to end |',
        '|---|---|---|---|---|---|---|---|---|',
        f'| {search["plans"]} | {search["outputs"]} | {search["grasps"]} | '
        f'{statistics.median(alone) * ms:.1f} | {search["direct"] * ms:.1f} | '
        f'{search["planning"] * ms:.1f} | {100 * planning_overhead:.1f} % | '
        f'{search["end_to_end"] * ms:.1f} | {100 * end_overhead:.1f} % |',
        '',
        'Core alone: the search before the node starts. Overheads are against the core search '
        'between the plans. A plan takes longer than the 10 Hz period: the node plans on the '
        'newest set and drops the ones that arrive meanwhile (its one-slot mailbox).',
        '',
        f'Issue 18, target 4 at N = {CANDIDATES} (end to end at most '
        f'{TARGET_END_TO_END * ms:.0f} ms median): {search["end_to_end"] * ms:.0f} ms: '
        f'**{"met" if search["end_to_end"] <= TARGET_END_TO_END else "NOT met"}**. Its N = 200 '
        "part is the search section's scaling table (the core search alone, on the bottle).",
        '',
        f'Target 3 (wrenches after a plan: p99 under {TARGET_P99 * ms:.0f} ms and every wrench '
        f'answered at the input rate; candidates: end-to-end overhead under '
        f'{100 * TARGET_OVERHEAD:.0f} %): **{verdict}**.'
        + (f' The node logged {len(errors)} error lines.' if errors else ''),
        '',
    ])


if __name__ == '__main__':
    print(run())

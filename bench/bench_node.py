"""
Benchmark of the grasp_planner node in-process with real rclpy (issue 6, target 3).

The node runs in a Context of its own on a MultiThreadedExecutor, with a peer node that
publishes its inputs and receives its outputs on another executor thread, as a controller
would. Two measurements:

- ``~/external_wrench`` streamed at 200 Hz for a few seconds after one plan: every wrench
  carries a sequence number in its force x component (1 mN per message), which the target
  wrenches on ``~/contact_wrenches`` give back (their forces sum to minus the external force),
  so each output is matched to its input exactly. Latency is from the publish call to the
  arrival of the matched output at the peer: the node's receipt-to-publish time plus two DDS
  hops. Queue growth shows as outputs that lag further and further behind; the table gives
  the latency of the first and the last second, and the planning worker's counts of requests,
  jobs and superseded (coalesced) requests.
- ``~/contact_candidates`` at 10 Hz with N = 40 candidates and fingers = 3: the node's time
  per plan (its planning job: ranking, force optimization, message building and publishing,
  timed around the worker's job) and the end-to-end time (publish to the arrival of
  ``~/ranked_grasps``), against ``rank_grasps`` called directly on the same candidates with
  the node's arguments, timed in the same process between the plans.

Run it through ``make bench`` (bench/run.py) or alone: ``python -m bench.bench_node``.
"""

from __future__ import annotations

import functools
import math
import os
import statistics
import threading
import time
from typing import Any

from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
from grasp_planner import planner as planner_module
from grasp_planner.core import Contact, ForceOptimizer, Grasp, rank_grasps
from grasp_planner.node import GraspPlannerNode, INPUT_QOS
from grasp_planner.parameters import GraspPlannerParameters
from grasp_planner.planner import automatic_torque_scale, contacts_with_parameters, PlanKind
import msg_adapters
from msg_adapters import Transform
import numpy as np
import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, Header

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
#: The benchmark's DDS domain (make test uses 1 to 100).
DOMAIN_ID = 101 + os.getpid() % 100
#: Deep enough to keep every output the node publishes (its publishers keep the last one).
COLLECT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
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


class NodeHarness:
    """
    A grasp_planner node and a peer node, each on an executor thread, in a Context of their own.

    Parameters
    ----------
    overrides : dict
        Parameter overrides of the node.

    """

    def __init__(self, overrides: dict[str, Any]) -> None:
        self.context = rclpy.Context()
        # A DDS domain of its own: other ROS processes on the machine (tests, demos) publish
        # on the same topic names.
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.node = GraspPlannerNode(
            context=self.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.peer = rclpy.create_node('bench_peer', context=self.context)
        self.lock = threading.Lock()
        self.wrenches: list[tuple[float, Any]] = []
        self.ranked: list[tuple[float, Any]] = []
        self.peer.create_subscription(Float64MultiArray, '/grasp_planner/contact_wrenches',
                                      self._collect(self.wrenches), COLLECT_QOS)
        self.peer.create_subscription(PoseArray, '/grasp_planner/ranked_grasps',
                                      self._collect(self.ranked), COLLECT_QOS)
        self.pose_pub = self.peer.create_publisher(PoseStamped, '/grasp_planner/object_pose',
                                                   INPUT_QOS)
        self.candidates_pub = self.peer.create_publisher(
            PoseArray, '/grasp_planner/contact_candidates', 10)
        self.wrench_pub = self.peer.create_publisher(
            WrenchStamped, '/grasp_planner/external_wrench', 10)
        # The node on an executor of its own, as in a process of its own; the peer on another.
        self.node_executor = MultiThreadedExecutor(num_threads=3, context=self.context)
        self.node_executor.add_node(self.node)
        self.peer_executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.peer_executor.add_node(self.peer)
        self.threads = [threading.Thread(target=e.spin, daemon=True)
                        for e in (self.node_executor, self.peer_executor)]
        for thread in self.threads:
            thread.start()
        self.job_times: list[float] = []
        self._wrap_jobs()
        for publisher in (self.pose_pub, self.candidates_pub, self.wrench_pub):
            wait_until(lambda p=publisher: p.get_subscription_count() > 0)

    def _collect(self, store: list[tuple[float, Any]]) -> Any:
        def collect(msg: Any) -> None:
            now = time.perf_counter()
            with self.lock:
                store.append((now, msg))
        return collect

    def _wrap_jobs(self) -> None:
        # Times the worker's job (plan or re-optimization, then building and publishing the
        # messages), without editing the node: the worker calls this attribute.
        worker = self.node._worker
        job = worker._job

        def timed(kind: Any) -> Any:
            start = time.perf_counter()
            result = job(kind)
            self.job_times.append(time.perf_counter() - start)
            return result
        worker._job = timed

    def publish_wrenches_only_on_reoptimization(self) -> None:
        """
        Apply the proposed node change in this process: re-optimizations publish only wrenches.

        The node builds and publishes ``~/markers`` (a MarkerArray of every ranked grasp) on
        every re-optimization; this replaces its message list, for REOPTIMIZE results only,
        with the ``~/contact_wrenches`` message built as the node builds it. It measures what
        the change would give; the node itself is not edited.
        """
        node = self.node
        messages = node._messages

        def wrenches_only(result: Any) -> list[tuple[Any, Any]]:
            if result.kind is not PlanKind.REOPTIMIZE or not result.has_contact_wrenches:
                return messages(result)
            pose = Transform(result.object_pose.rotation, result.object_pose.translation)
            wrenches = msg_adapters.force_solution_to_wrenches(
                result.grasps[0].force, result.grasps[0].ranked, pose)
            return [(node._wrenches_pub, msg_adapters.contact_wrenches_to_multiarray(wrenches))]
        node._messages = wrenches_only

    def reoptimize_in_the_callback(self) -> None:
        """
        Apply the second proposed change here: the wrench callback re-optimizes inline.

        Instead of a request to the planning worker (a thread hand-off), a REOPTIMIZE runs in
        the subscription callback when the worker is idle, under a lock so that two callbacks
        do not solve at once; while the worker plans, the request goes to it as before.
        """
        node = self.node
        request = node._request
        lock = threading.Lock()

        def inline(kind: Any) -> None:
            if kind is PlanKind.REOPTIMIZE and node.planning_idle and lock.acquire(False):
                try:
                    node._run_job(kind)
                finally:
                    lock.release()
                return
            request(kind)
        node._request = inline

    def stamp(self) -> Any:
        """Return the peer clock's now as a message stamp."""
        return self.peer.get_clock().now().to_msg()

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
        """Shut the executors, nodes and context down."""
        for executor in (self.node_executor, self.peer_executor):
            executor.shutdown(timeout_sec=5.0)
        self.node.destroy_node()
        self.peer.destroy_node()
        rclpy.shutdown(context=self.context)
        for thread in self.threads:
            thread.join(5.0)


def wait_until(condition: Any, timeout: float = 30.0) -> Any:
    """Poll condition until it is true or timeout [s] passes; return its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.002)
    return condition()


def sleep_until(deadline: float) -> None:
    """Sleep until perf_counter reaches deadline."""
    remaining = deadline - time.perf_counter()
    if remaining > 0.0:
        time.sleep(remaining)


def stream_wrenches(h: NodeHarness, duration: float) -> dict[str, Any]:
    """Stream external wrenches at WRENCH_RATE; return the latency and rate figures."""
    with h.lock:
        seen = len(h.wrenches)
    stats_before = h.node._worker.stats()
    sent: list[float] = []
    start = time.perf_counter()
    period = 1.0 / WRENCH_RATE
    while len(sent) < int(duration * WRENCH_RATE):
        sleep_until(start + len(sent) * period)
        sent.append(h.publish_wrench(len(sent), time.perf_counter() - start))
    end = time.perf_counter()
    wait_until(lambda: h.node.planning_idle, 10.0)
    time.sleep(0.2)
    stats_after = h.node._worker.stats()
    with h.lock:
        outputs = h.wrenches[seen:]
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
    return {
        'sent': len(sent), 'input_rate': len(sent) / (end - start),
        'outputs': len(latencies), 'output_rate': len(latencies) / (end - start),
        'p50': percentile(values, 0.5), 'p99': percentile(values, 0.99),
        'max': max(values) if values else math.nan,
        'first_p50': percentile(first, 0.5), 'last_p50': percentile(last, 0.5),
        'requests': stats_after['requests'] - stats_before['requests'],
        'jobs': stats_after['jobs'] - stats_before['jobs'],
        'superseded': stats_after.get('superseded', 0) - stats_before.get('superseded', 0),
    }


def stream_candidates(h: NodeHarness, contacts: list[Contact], count: int) -> dict[str, Any]:
    """
    Publish candidate sets at CANDIDATE_RATE, timing rank_grasps directly in between.

    A set is published on its tick of the 10 Hz clock, or once the previous one is planned and
    the core search has been timed, whichever is later.
    """
    params = h.node.params
    core_contacts = contacts_with_parameters(contacts, params)
    center = np.zeros(3)
    scale = automatic_torque_scale(core_contacts, center)

    def core_search() -> list[Any]:
        return rank_grasps(core_contacts, fingers=params.fingers, center_of_mass=center,
                           torque_scale=scale, cone_edges=params.cone_edges,
                           metric=params.quality_metric, max_grasps=params.max_grasps)

    core_search()
    with h.lock:
        seen = len(h.ranked)
    jobs_seen = len(h.job_times)
    sent: list[float] = []
    direct: list[float] = []
    period = 1.0 / CANDIDATE_RATE
    start = time.perf_counter()
    for index in range(count):
        sleep_until(start + index * period)
        sent.append(h.publish_candidates(contacts))
        wait_until(lambda: len(h.ranked) > seen + index, 5.0)
        wait_until(lambda: h.node.planning_idle, 5.0)
        # The core search alone, in the same process while the node is idle.
        begin = time.perf_counter()
        grasps = core_search()
        direct.append(time.perf_counter() - begin)
    with h.lock:
        ranked = h.ranked[seen:]
    end_to_end = [received - s for (received, _), s in zip(ranked, sent)]
    jobs = h.job_times[jobs_seen:]
    return {
        'plans': count, 'outputs': len(ranked), 'grasps': len(grasps),
        'direct': statistics.median(direct), 'job': statistics.median(jobs) if jobs else math.nan,
        'end_to_end': statistics.median(end_to_end) if end_to_end else math.nan,
        'jobs': len(jobs),
    }


def run(quick: bool = False) -> str:
    """
    Run the node benchmark and return its markdown section.

    Parameters
    ----------
    quick : bool
        Shorter streams (a smoke test, not a measurement).

    Returns
    -------
    str
        Markdown, starting with a level-2 heading.

    """
    wrench_seconds = 1.5 if quick else 5.0
    candidate_sets = 3 if quick else 10
    # The force optimizer's compiled kernel, loaded before the node needs it.
    ForceOptimizer(Grasp(sphere_candidates(3)), solver='interior_point')
    contacts = sphere_candidates(CANDIDATES)
    overrides = {'fingers': FINGERS, 'object_mass': MASS, 'max_input_age': 60.0,
                 'planning_timeout': 30.0}
    # The core search alone, before any node thread exists (the node's default parameters).
    alone_contacts = contacts_with_parameters(contacts, GraspPlannerParameters(fingers=FINGERS))
    alone = []
    for _ in range(2 if quick else 3):
        begin = time.perf_counter()
        rank_grasps(alone_contacts, fingers=FINGERS, center_of_mass=np.zeros(3),
                    torque_scale=automatic_torque_scale(alone_contacts, np.zeros(3)))
        alone.append(time.perf_counter() - begin)
    runs: dict[str, Any] = {}
    solver = 'none'
    # A fresh node for each measurement, so that none inherits another's backlog.
    names = ('candidates', 'as committed', 'interior point', 'wrenches only',
             'wrenches only, inline')
    committed = planner_module.ForceOptimizer
    for name in names:
        if name not in ('candidates', 'as committed'):
            # The proposed planner change: ForceOptimizer(..., solver='interior_point').
            planner_module.ForceOptimizer = functools.partial(committed, solver='interior_point')
        h = NodeHarness(overrides)
        try:
            h.publish_pose()
            time.sleep(0.1)
            h.publish_candidates(contacts)
            wait_until(lambda: h.wrenches and len(h.wrenches[-1][1].data) > 0)
            wait_until(lambda: h.node.planning_idle)
            result = h.node.last_result
            if result is not None and result.grasps:
                solver = result.grasps[0].force.solver
            time.sleep(0.5)
            if name == 'candidates':
                runs[name] = stream_candidates(h, contacts, candidate_sets)
                continue
            if name.startswith('wrenches only'):
                h.publish_wrenches_only_on_reoptimization()
            if name.endswith('inline'):
                h.reoptimize_in_the_callback()
            runs[name] = stream_wrenches(h, wrench_seconds)
            runs[name]['solver'] = solver
        finally:
            h.close()
            planner_module.ForceOptimizer = committed
    search = runs['candidates']
    as_is = runs['as committed']
    proposed = runs['wrenches only, inline']
    overhead = search['job'] / search['direct'] - 1.0
    end_overhead = search['end_to_end'] / search['direct'] - 1.0

    def met(wrench: dict[str, Any]) -> bool:
        return bool(wrench['p99'] < TARGET_P99 and wrench['outputs'] >= 0.99 * wrench['sent'])

    def row(name: str, wrench: dict[str, Any]) -> str:
        return (f'| {name} | {wrench["solver"]} | {wrench["sent"]} | '
                f'{wrench["input_rate"]:.1f} | '
                f'{wrench["outputs"]} | {wrench["output_rate"]:.1f} | '
                f'{wrench["p50"] * ms:.2f} | {wrench["p99"] * ms:.2f} | '
                f'{wrench["max"] * ms:.2f} | {wrench["first_p50"] * ms:.2f} / '
                f'{wrench["last_p50"] * ms:.2f} | {wrench["requests"]} / {wrench["jobs"]} / '
                f'{wrench["superseded"]} |')

    ms = 1e3
    verdict = ('met' if met(as_is) and overhead < TARGET_OVERHEAD else 'NOT met')
    proposed_verdict = 'met' if met(proposed) else 'NOT met'
    return '\n'.join([
        '## Node: streamed external wrenches and candidates',
        '',
        'A `GraspPlannerNode` in its own Context on a MultiThreadedExecutor (3 threads), a peer '
        'node publishing its inputs and receiving its outputs on another executor thread, in '
        f'one process. {CANDIDATES} candidates on a 5 cm sphere, fingers = {FINGERS}, object '
        f"mass {MASS} kg; the best grasp's contact wrenches come from `ForceOptimizer` (last "
        f"answered by '{solver}').",
        '',
        f'### `~/external_wrench` at {WRENCH_RATE:.0f} Hz for {wrench_seconds:g} s',
        '',
        'Latency: publish to the arrival of the matched `~/contact_wrenches` (each wrench '
        'carries its sequence number). Worker: requests made by the wrench callback, jobs '
        'run, requests superseded by a newer one while waiting (the one-slot mailbox).',
        '',
        'The rows after the first apply, in the benchmark process only, the changes proposed '
        "for target 3, one after the other: (1) the planner's optimizers use the interior "
        "point method (`ForceOptimizer(..., solver='interior_point')`; committed, they use "
        'Clarabel); (2) a re-optimization publishes `~/contact_wrenches` alone, without '
        'rebuilding and publishing the `~/markers` MarkerArray of all ranked grasps; (3) the '
        'wrench callback re-optimizes inline while the worker is idle instead of handing the '
        'job to the worker thread. A fresh node for each row.',
        '',
        '| node | forces by | sent | input rate [Hz] | matched outputs | output rate [Hz] | '
        'p50 [ms] | p99 [ms] | max [ms] | p50 first / last second [ms] | worker requests / '
        'jobs / superseded |',
        '|---|---|---|---|---|---|---|---|---|---|---|',
        row('as committed', as_is),
        row('1: interior point', runs['interior point']),
        row('1 + 2: and wrenches only on re-optimization', runs['wrenches only']),
        row('1 + 2 + 3: and re-optimized in the callback', proposed),
        '',
        f'### `~/contact_candidates` at {CANDIDATE_RATE:.0f} Hz (N = {CANDIDATES}, fingers = '
        f'{FINGERS})',
        '',
        f'{candidate_sets} candidate sets, each on its 10 Hz tick or once the previous one is '
        'planned and the core search timed, whichever is later. '
        "Node job: the planning worker's job per candidate set (ranking, force optimization "
        'of the ranked grasps, messages, publishing). End to end: publish to the arrival of '
        "`~/ranked_grasps`. Core: `rank_grasps` on the same candidates with the node's "
        'arguments, called directly between the plans. Overhead: node / core - 1.',
        '',
        '| candidate sets | outputs | grasps | core alone [ms] | core between plans [ms] | '
        'node job [ms] | overhead | end to end [ms] | overhead end to end |',
        '|---|---|---|---|---|---|---|---|---|',
        f'| {search["plans"]} | {search["outputs"]} | {search["grasps"]} | '
        f'{statistics.median(alone) * ms:.1f} | {search["direct"] * ms:.1f} | '
        f'{search["job"] * ms:.1f} | {100 * overhead:.1f} % | '
        f'{search["end_to_end"] * ms:.1f} | {100 * end_overhead:.1f} % |',
        '',
        'Core alone: the same search before the first node starts, no other thread running. '
        'Overheads are against the core search between the plans (the same process state).',
        '',
        f'Target 3 (p99 under {TARGET_P99 * ms:.0f} ms, every wrench answered at the input '
        f'rate, node overhead under {100 * TARGET_OVERHEAD:.0f} %): **{verdict}** for the node '
        f'as committed; the wrench stream with the three proposed changes: '
        f'**{proposed_verdict}**.',
        '',
    ])


if __name__ == '__main__':
    print(run())

"""
The grasp_planner node: ranked force-closure grasps and target contact wrenches.

A thin rclpy node (DESIGN.md section 4, docs/node.md): callbacks convert messages with
:mod:`msg_adapters` and store them in a ROS-free :class:`~grasp_planner.planner.GraspPlanner`;
planning runs on a :class:`~grasp_planner.planner.PlanningWorker` thread, which also
publishes, so the executor never waits for a plan. Parameters come from the one table in
:mod:`grasp_planner.parameters` and are read through a frozen snapshot.
"""

from __future__ import annotations

from concurrent.futures import CancelledError
from contextlib import contextmanager
from typing import Any, Iterator, Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
import msg_adapters
from msg_adapters import RejectedInput, Transform
import numpy as np
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    qos_profile_sensor_data,
    QoSProfile,
    ReliabilityPolicy,
)
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Bool, Float64MultiArray, Header
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from grasp_planner.bandit import BanditStateError
from grasp_planner.parameters import (
    descriptors,
    from_values,
    GraspPlannerParameters,
    InvalidParameterError,
    PARAMETERS,
    SPECS,
    updated,
)
from grasp_planner.planner import (
    EventCounter,
    GraspPlanner,
    PlanKind,
    PlanningWorker,
    PlanResult,
    PlanStatus,
)

#: Inputs: best effort matches both best-effort (sensor) and reliable publishers.
INPUT_QOS = qos_profile_sensor_data
#: Plan outputs: reliable and latched, so a controller that starts late gets the last target.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: /diagnostics as diagnostic_updater publishes it: reliable, volatile.
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
#: ~/grasp_outcome: reliable, a few deep, so that no outcome of an executed grasp is lost.
OUTCOME_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
#: Period of /diagnostics [s].
DIAGNOSTICS_PERIOD = 1.0
#: Identity transform: keeps an external wrench in the frame it came in (the planner rotates a
#: world-frame wrench with the pose current at planning time).
_IDENTITY = Transform.identity()


def ns_to_time(stamp_ns: int) -> Time:
    """Return integer nanoseconds as a builtin_interfaces/Time."""
    return Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)


class GraspPlannerNode(Node):
    """
    Plan force-closure grasps of an object and the contact wrenches that hold it.

    Parameters
    ----------
    node_name : the node's name (remappable with ``--ros-args -r __node:=...``)
    diagnostics_period : period of /diagnostics [s]
    **kwargs : passed to rclpy.node.Node (``context``, ``namespace``, ``cli_args``,
        ``parameter_overrides``, ...), so tests build the node in a Context of their own and a
        lifecycle variant can share the class

    Raises
    ------
    InvalidParameterError
        when the initial parameters (overrides, params files) break a rule of the table.
    BanditStateError
        when bandit_enabled is set and bandit_state_file is corrupt or foreign (it is never
        replaced silently).

    """

    def __init__(self, node_name: str = 'grasp_planner', *,
                 diagnostics_period: float = DIAGNOSTICS_PERIOD, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        table = descriptors()
        for spec in PARAMETERS:
            self.declare_parameter(spec.name, spec.default, table[spec.name])
        try:
            self._params = from_values({s.name: self.get_parameter(s.name).value
                                        for s in PARAMETERS})
        except InvalidParameterError:
            self.destroy_node()
            raise
        self.rejections = EventCounter()
        self.problems = EventCounter()
        self._last_result: Optional[PlanResult] = None
        self._pending_world_candidates: Optional[int] = None
        self._planner = GraspPlanner(self._params)
        if self._params.bandit_enabled:
            try:
                self._planner.bandit()
            except BanditStateError:
                self.destroy_node()
                raise
        self._sync: msg_adapters.ApproximateSync[Transform, Any] = msg_adapters.ApproximateSync(
            msg_adapters.seconds_to_ns(self._params.sync_slop))

        self._ranked_pub = self.create_publisher(PoseArray, '~/ranked_grasps', LATCHED_QOS)
        self._contacts_pub = self.create_publisher(PoseArray, '~/grasp_contacts', LATCHED_QOS)
        self._scores_pub = self.create_publisher(Float64MultiArray, '~/grasp_scores',
                                                 LATCHED_QOS)
        self._wrenches_pub = self.create_publisher(Float64MultiArray, '~/contact_wrenches',
                                                   LATCHED_QOS)
        self._markers_pub = self.create_publisher(MarkerArray, '~/markers', LATCHED_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                      DIAGNOSTICS_QOS)
        self.create_subscription(PoseStamped, '~/object_pose', self._on_object_pose, INPUT_QOS)
        self.create_subscription(PoseArray, '~/contact_candidates', self._on_candidates,
                                 INPUT_QOS)
        self.create_subscription(PointCloud2, '~/contact_candidates_cloud',
                                 self._on_candidate_cloud, INPUT_QOS)
        self.create_subscription(WrenchStamped, '~/external_wrench', self._on_external_wrench,
                                 INPUT_QOS)
        self.create_subscription(Bool, '~/grasp_outcome', self._on_grasp_outcome, OUTCOME_QOS)
        # Its own group: on a MultiThreadedExecutor the service waits for the worker while
        # subscriptions and parameter services keep running.
        self.create_service(Trigger, '~/plan', self._on_plan,
                            callback_group=ReentrantCallbackGroup())
        self.create_timer(diagnostics_period, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)

        self._worker: PlanningWorker[PlanResult] = PlanningWorker(self._run_job)
        self._worker.start()

    @property
    def params(self) -> GraspPlannerParameters:
        """The current parameter snapshot."""
        return self._params

    @property
    def planner(self) -> GraspPlanner:
        """The ROS-free planner holding the latest inputs."""
        return self._planner

    @property
    def planning_idle(self) -> bool:
        """True when no plan runs or waits (every received input has been planned on)."""
        return self._worker.idle

    @property
    def last_result(self) -> Optional[PlanResult]:
        """The last planning result (published or not)."""
        return self._last_result

    def destroy_node(self) -> None:
        """Stop the planning worker, then destroy the node."""
        worker = getattr(self, '_worker', None)
        if worker is not None and not worker.stop(timeout=2.0 * self._params.planning_timeout
                                                  + 1.0):
            self.get_logger().warning('the planning worker did not stop in time')
        super().destroy_node()

    # Callbacks: convert with msg_adapters, store, ask the worker for a plan.

    def _on_object_pose(self, msg: PoseStamped) -> None:
        with self._rejecting('object_pose'):
            transform = msg_adapters.pose_stamped_to_transform(msg, self._params.world_frame)
            stamp = msg_adapters.stamp_to_ns(msg.header.stamp)
            self._planner.set_object_pose(transform.rotation, transform.translation, stamp)
            pair = self._sync.add_pose(stamp, transform)
            if pair is not None:
                self._store_candidates(pair.candidates, pair.pose)
            elif (self._pending_world_candidates is not None
                  and stamp - self._pending_world_candidates > self._sync.slop_ns):
                self._pending_world_candidates = None
                self.rejections.count('no_synchronized_pose')
            self._worker.request(PlanKind.PLAN)

    def _on_candidates(self, msg: PoseArray) -> None:
        self._receive_candidates(msg, msg_adapters.pose_array_to_contacts)

    def _on_candidate_cloud(self, msg: PointCloud2) -> None:
        self._receive_candidates(msg, msg_adapters.cloud_to_contacts)

    def _on_external_wrench(self, msg: WrenchStamped) -> None:
        with self._rejecting('external_wrench'):
            p = self._params
            wrench = msg_adapters.wrench_stamped_to_array(
                msg, world_frame=p.world_frame, object_frame=p.object_frame,
                object_transform=_IDENTITY)
            self._planner.set_external_wrench(wrench, msg_adapters.stamp_to_ns(msg.header.stamp),
                                              msg.header.frame_id == p.world_frame)
            self._worker.request(PlanKind.REOPTIMIZE)

    def _on_grasp_outcome(self, msg: Bool) -> None:
        try:
            status = self._planner.record_outcome(bool(msg.data))
        except BanditStateError as error:
            self.problems.count('bandit_state_write')
            self.get_logger().error(f'grasp outcome kept in memory only: {error}')
            status = 'recorded'
        if status == 'recorded':
            self._worker.request(PlanKind.PLAN)  # the bandit chooses anew
        else:
            self.rejections.count(f'grasp_outcome_{status}')

    def _on_plan(self, request: Trigger.Request,
                 response: Trigger.Response) -> Trigger.Response:
        wait = 2.0 * self._params.planning_timeout + 1.0
        try:
            result = self._worker.request(PlanKind.PLAN).result(timeout=wait)
        except TimeoutError:
            response.success, response.message = False, f'no plan within {wait:g} s'
            return response
        except CancelledError:
            response.success, response.message = False, 'the node is shutting down'
            return response
        response.success = result.status is PlanStatus.PLANNED
        response.message = result.message
        return response

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters if p.name in SPECS}
        try:
            updated(self._params, changes)
        except InvalidParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, parameters: list[Parameter]) -> None:
        changes = {p.name: p.value for p in parameters if p.name in SPECS}
        if not changes:
            return
        self._params = updated(self._params, changes)
        self._planner.set_parameters(self._params)
        self._sync.set_slop(msg_adapters.seconds_to_ns(self._params.sync_slop))
        self._worker.request(PlanKind.PLAN)

    # Helpers of the callbacks.

    @contextmanager
    def _rejecting(self, topic: str) -> Iterator[None]:
        """Count and log a RejectedInput raised by an adapter instead of propagating it."""
        try:
            yield
        except RejectedInput as error:
            text = f'rejected ~/{topic}: {error}'
            if self.rejections.count(error.reason_code) == 1:
                self.get_logger().warning(text)  # the first of each reason, always
            else:
                self.get_logger().warning(text, throttle_duration_sec=5.0)

    def _receive_candidates(self, msg: Any, convert: Any) -> None:
        with self._rejecting('contact_candidates'):
            if msg.header.frame_id != self._params.world_frame:
                self._store_candidates((msg, convert), None)
                return
            stamp = msg_adapters.stamp_to_ns(msg.header.stamp)
            pair = self._sync.add_candidates(stamp, (msg, convert))
            if pair is None:  # kept by the sync until a pose within sync_slop arrives
                self._pending_world_candidates = stamp
                return
            self._store_candidates(pair.candidates, pair.pose)

    def _store_candidates(self, item: tuple[Any, Any], pose: Optional[Transform]) -> None:
        msg, convert = item
        p = self._params
        self._pending_world_candidates = None
        with self._rejecting('contact_candidates'):
            contacts = convert(msg, world_frame=p.world_frame, object_frame=p.object_frame,
                               object_transform=pose, friction=p.friction_coefficient,
                               model=p.contact_model, torsional_friction=p.torsional_friction,
                               max_points=p.max_candidates)
            self._planner.set_candidates(contacts, msg_adapters.stamp_to_ns(msg.header.stamp),
                                         pose is not None)
            self._worker.request(PlanKind.PLAN)

    # The worker thread: plan, then publish.

    def _run_job(self, kind: PlanKind) -> PlanResult:
        now = self.get_clock().now().nanoseconds
        if kind is PlanKind.REOPTIMIZE:
            result = self._planner.reoptimize(now)
        else:
            result = self._planner.plan(now)
        if result.status is PlanStatus.PLANNED:
            self._publish(result)
        elif result.reason not in ('no_object_pose', 'no_candidates'):
            self.problems.count(result.reason)
            self.get_logger().warning(f'not planned: {result.message}',
                                      throttle_duration_sec=5.0)
        self._last_result = result
        return result

    def _publish(self, result: PlanResult) -> None:
        """Build every output of a result, then publish them; nothing if one is not finite."""
        try:
            messages = self._messages(result)
        except ValueError as error:
            self.problems.count('non_finite_output')
            self.get_logger().error(f'not published: {error}', throttle_duration_sec=5.0)
            return
        for publisher, message in messages:
            publisher.publish(message)

    def _messages(self, result: PlanResult) -> list[tuple[Any, Any]]:
        assert result.object_pose is not None
        pose = Transform(result.object_pose.rotation, result.object_pose.translation)
        header = Header(stamp=ns_to_time(result.stamp_ns), frame_id=self._params.world_frame)
        grasps = [g.ranked for g in result.grasps]
        if result.has_contact_wrenches:
            wrenches = msg_adapters.force_solution_to_wrenches(result.grasps[0].force,
                                                               grasps[0], pose)
        else:
            wrenches = np.zeros((0, 6))
        wrench_msg = msg_adapters.contact_wrenches_to_multiarray(wrenches)
        markers = msg_adapters.grasp_markers(
            grasps, header, object_transform=pose,
            contact_forces=(None if not result.has_contact_wrenches else wrenches[:, :3]))
        messages: list[tuple[Any, Any]] = []
        if result.kind is PlanKind.PLAN:
            frames = [(g.frame_rotation, g.frame_origin) for g in result.grasps]
            messages += [
                (self._ranked_pub,
                 msg_adapters.ranked_grasps_to_pose_array(grasps, frames, header, pose)),
                (self._contacts_pub,
                 msg_adapters.grasp_contacts_to_pose_array(grasps, header, pose)),
                (self._scores_pub,
                 msg_adapters.scores_to_multiarray(grasps, result.max_contact_forces(),
                                                   result.score_extra_columns())),
            ]
        messages += [(self._markers_pub, markers), (self._wrenches_pub, wrench_msg)]
        return messages

    def _publish_diagnostics(self) -> None:
        now = self.get_clock().now().nanoseconds
        header = Header(stamp=ns_to_time(now), frame_id='')
        self._diagnostics_pub.publish(msg_adapters.diagnostic_array(self._status(now), header))

    def _status(self, now_ns: int) -> dict[str, Any]:
        result = self._last_result
        values: dict[str, Any] = {}
        if result is None:
            level, message = 'warn', 'waiting for inputs'
        else:
            level, message = _level(result), result.message
            values.update({'last_status': result.status.value,
                           'last_planning_time_s': result.planning_time,
                           'grasps': len(result.grasps),
                           'torque_scale': result.torque_scale})
        for name, age in self._planner.input_ages(now_ns).items():
            values[f'age.{name}_s'] = 'none' if age is None else age
        values['rejected_total'] = self.rejections.total()
        values.update({f'rejected.{k}': v for k, v in self.rejections.snapshot().items()})
        values.update({f'problem.{k}': v for k, v in self.problems.snapshot().items()})
        return {'name': f'{self.get_name()}: planning', 'hardware_id': self.get_name(),
                'level': level, 'message': message, 'values': values}


def _level(result: PlanResult) -> str:
    if result.status in (PlanStatus.FAILED, PlanStatus.TIMEOUT):
        return 'error'
    if result.status is PlanStatus.PLANNED and result.has_contact_wrenches:
        return 'ok'
    return 'warn'


def main(args: Optional[list[str]] = None) -> None:
    """Run the grasp_planner node on a multi-threaded executor until shut down."""
    rclpy.init(args=args)
    node = None
    try:
        node = GraspPlannerNode()
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()

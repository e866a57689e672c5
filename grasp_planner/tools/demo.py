"""
The demo: plan grasps for an object through the real node, print them and draw them.

``grasp_planner_demo [--mesh FILE] [--fingers N] [--friction MU] [--out DIR]`` loads the mesh
(the embedded bottle by default), samples candidate contacts on its surface, starts the
grasp_planner node in this process, sends it the object pose and the candidates over ROS
topics, waits for the ranked grasps and the contact wrenches, prints a table of the best
grasps and writes two figures: the object with the best grasps' contacts, friction cones and
optimized forces, and projections of the best grasp's wrench hull with its epsilon ball.

The object frame of the demo has its origin at the mesh's centre of mass, so the node's
centre of mass (the object-frame origin) is the mesh's.

``--max-combinations`` and ``--planning-timeout`` are the node's bounds on the search. When the
node does not plan (it refused too many combinations, stopped a search at its timeout, found
no feasible forces), it publishes nothing and says why on ``/diagnostics``: the demo reads that
and fails at once with the node's reason (:class:`NodeRefused`) instead of waiting.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
import os
from pathlib import Path
import sys
import threading
import time
from typing import Any, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray, PoseStamped
from grasp_planner.core import (
    check_object_size,
    Contact,
    ContactModel,
    evaluate_grasp,
    Grasp,
    load_object_model,
    ObjectModel,
)
from grasp_planner.core.mesh import DEMO_OBJECT_DENSITY, demo_object_path
from grasp_planner.planning import pipeline
from grasp_planner.planning.parameters import GraspPlannerParameters
from grasp_planner.ros.executor import GraspPlannerExecutor
from grasp_planner.ros.node import DIAGNOSTICS_QOS, FAULTS, GraspPlannerNode
from grasp_planner.tools import cli
from grasp_planner.tools.figures import plot_object_grasps, plot_wrench_hull_projections
import msg_adapters
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, Header

#: Where the demo places the object in the world: 0.6 m ahead, on a 0.1 m high table,
#: turned 30 degrees about the vertical, so world and object frames differ.
OBJECT_POSITION = (0.6, 0.0, 0.1)
OBJECT_YAW = math.radians(30.0)

#: The outputs the demo waits for; all are latched by the node.
OUTPUT_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Plan statuses with which the node publishes nothing: the demo stops waiting at once.
REFUSED_STATUSES = frozenset(status.value for status in FAULTS)
#: What to change on the demo's command line, per reason the node gives for not planning.
REFUSAL_HINTS = {
    'too_many_combinations': 'raise --max-combinations or lower --candidates',
    'planning_timeout': 'raise --planning-timeout or lower --candidates',
}
#: Seconds the demo waits beyond --planning-timeout, so that the node's own timeout is reported.
NODE_REPORT_GRACE = 5.0


@dataclass(frozen=True)
class DemoSettings:
    """What to plan for, from the command line."""

    mesh: Optional[Path]
    fingers: int
    friction: float
    out: Path
    candidates: int
    seed: int
    contact_model: str
    torsional_friction: float
    cone_edges: int
    max_grasps: int
    timeout: float
    max_combinations: int = GraspPlannerParameters.max_combinations
    planning_timeout: Optional[float] = None
    mesh_scale: float = 1.0

    @property
    def node_planning_timeout(self) -> float:
        """The node's planning_timeout [s]: --planning-timeout, else --timeout."""
        return self.timeout if self.planning_timeout is None else self.planning_timeout

    @property
    def wait(self) -> float:
        """Seconds to wait for the node's answer."""
        return max(self.timeout, self.node_planning_timeout + NODE_REPORT_GRACE)


class NodeRefused(RuntimeError):
    """The node reported that it did not plan the demo's inputs, and why."""


@dataclass(frozen=True, eq=False)
class DemoResult:
    """The node's answer, converted back to the object frame."""

    model: ObjectModel
    candidates: list[Contact]
    grasps: list[Grasp]
    scores: Any
    contact_wrenches: np.ndarray
    object_forces: np.ndarray
    planning_seconds: float
    figures: list[Path]


def parse_args(argv: Optional[Sequence[str]] = None) -> DemoSettings:
    """Read the demo's command line."""
    parser = argparse.ArgumentParser(
        prog='grasp_planner_demo',
        description='Plan grasps for a mesh through the grasp_planner node; print a table of '
                    'the best grasps and write figures.')
    parser.add_argument('--mesh', type=Path, default=None,
                        help='STL/OBJ/PLY file in meters (default: the embedded bottle)')
    parser.add_argument('--mesh-scale', type=float, default=1.0, metavar='FACTOR',
                        help='factor taking the mesh coordinates to meters: 0.001 for a mesh '
                             'in millimetres (default: 1)')
    parser.add_argument('--fingers', type=int, default=3, help='contacts per grasp (2-5)')
    parser.add_argument('--friction', type=float, default=0.5, help='friction coefficient mu')
    parser.add_argument('--out', type=Path, default=Path('demo_output'),
                        help='folder for the figures (created)')
    parser.add_argument('--candidates', type=int, default=None,
                        help='candidate contacts sampled on the surface (default 30; for two '
                             'fingers, antipodal pairs giving this many contacts)')
    parser.add_argument('--seed', type=int, default=0, help='sampling seed')
    parser.add_argument('--contact-model', default=None,
                        choices=[m.value for m in ContactModel],
                        help='default: soft_finger for two fingers, else hard_finger')
    parser.add_argument('--torsional-friction', type=float, default=0.005,
                        help='gamma [m] for soft fingers')
    parser.add_argument('--cone-edges', type=int, default=8, help='edges of linearized cones')
    parser.add_argument('--max-grasps', type=int, default=5, help='grasps to rank and print')
    parser.add_argument('--timeout', type=float, default=120.0,
                        help='seconds to wait for the answer of the node (default 120)')
    parser.add_argument('--max-combinations', type=int,
                        default=GraspPlannerParameters.max_combinations,
                        help='max_combinations of the node: largest C(candidates, fingers) it '
                             'searches (default %(default)s)')
    parser.add_argument('--planning-timeout', type=float, default=None,
                        help='planning_timeout of the node [s]: a longer search is stopped '
                             '(default: --timeout)')
    args = parser.parse_args(argv)
    problems = [('max_combinations', cli.integer_problem(args.max_combinations, 1))]
    problems += [(name, cli.number_problem(getattr(args, name), 0.0, strict=True))
                 for name in ('timeout', 'planning_timeout') if getattr(args, name) is not None]
    problems += [('fingers', '' if 2 <= args.fingers <= 5 else 'must be between 2 and 5'),
                 ('friction', cli.number_problem(args.friction, 0.0)),
                 ('mesh_scale', cli.number_problem(args.mesh_scale, 0.0, strict=True))]
    for name, problem in problems:
        if problem:
            parser.error(f'--{name.replace("_", "-")} {problem}')
    model = args.contact_model or ('soft_finger' if args.fingers == 2 else 'hard_finger')
    return DemoSettings(args.mesh, args.fingers, args.friction, args.out,
                        args.candidates if args.candidates is not None else 30, args.seed,
                        model, args.torsional_friction, args.cone_edges, args.max_grasps,
                        args.timeout, args.max_combinations, args.planning_timeout,
                        args.mesh_scale)


def centred_model(settings: DemoSettings) -> ObjectModel:
    """
    Load the mesh and move it so that its centre of mass is the object-frame origin.

    Raises InvalidInputError (a ValueError) for a bad mesh, and for one larger than a
    graspable object, which names ``--mesh-scale``.
    """
    path = settings.mesh if settings.mesh is not None else demo_object_path()
    model = load_object_model(path, density=DEMO_OBJECT_DENSITY, scale=settings.mesh_scale)
    check_object_size(model, scale_hint='pass --mesh-scale 0.001')
    return model.moved(np.eye(3), -model.center_of_mass)


def sample_candidates(model: ObjectModel, settings: DemoSettings) -> list[Contact]:
    """Sample candidates as the node does: antipodal pairs for two fingers, else surface points."""
    torsion = settings.torsional_friction if settings.contact_model == 'soft_finger' else 0.0
    count = max(2, settings.candidates) if settings.fingers == 2 else settings.candidates
    return list(pipeline.sample_candidates(model, settings.fingers, count, settings.seed,
                                           settings.friction, settings.contact_model, torsion))


def object_pose() -> msg_adapters.Transform:
    """Return the pose of the object frame in the world frame used by the demo."""
    c, s = math.cos(OBJECT_YAW), math.sin(OBJECT_YAW)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return msg_adapters.Transform(rotation, np.array(OBJECT_POSITION))


class DemoClient(Node):
    """Plays perception and controller: sends the inputs, collects the latched outputs."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('grasp_planner_demo_client', **kwargs)
        self.received: dict[str, Any] = {}
        self.refusal: Optional[str] = None
        self.event = threading.Event()
        self.pose_pub = self.create_publisher(PoseStamped, '/grasp_planner/object_pose', 10)
        self.candidates_pub = self.create_publisher(
            PoseArray, '/grasp_planner/contact_candidates', 10)
        for topic, kind in (('ranked_grasps', PoseArray), ('grasp_contacts', PoseArray),
                            ('grasp_scores', Float64MultiArray),
                            ('contact_wrenches', Float64MultiArray)):
            self.create_subscription(kind, f'/grasp_planner/{topic}',
                                     lambda msg, name=topic: self._store(name, msg), OUTPUT_QOS)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                 DIAGNOSTICS_QOS)

    def _store(self, name: str, msg: Any) -> None:
        self.received[name] = msg
        if len(self.received) == 4:
            self.event.set()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            refusal = refusal_of(status)
            if refusal is not None and self.refusal is None:
                self.refusal = refusal
                self.event.set()


def refusal_of(status: DiagnosticStatus) -> Optional[str]:
    """
    Return why the node did not plan, from its /diagnostics status, or None.

    The node publishes nothing after a refused or failed plan (too many combinations, a
    timeout, infeasible forces, a failure); its status then has level ERROR and the plan's
    status and reason among its values. The message says what to change on the command line.
    """
    if status.hardware_id != 'grasp_planner' or status.level != DiagnosticStatus.ERROR:
        return None
    values = {item.key: item.value for item in status.values}
    if values.get('last_status') not in REFUSED_STATUSES:
        return None
    reason = values.get('last_reason', 'none')
    hint = REFUSAL_HINTS.get(reason)
    return (f'the node did not plan ({reason}): {status.message}'
            + (f'; {hint}' if hint else ''))


def _progress(message: str, final: bool = False) -> None:
    end = '\n' if final or not sys.stderr.isatty() else '\r'
    print(message.ljust(72), end=end, file=sys.stderr, flush=True)


def _progress_due(last: float, now: float) -> bool:
    # A terminal gets a live line; a log (CI, a pipe) a line every few seconds.
    return now - last >= (0.2 if sys.stderr.isatty() else 5.0)


def plan_through_node(model: ObjectModel, candidates: list[Contact],
                      settings: DemoSettings) -> tuple[dict[str, Any], float]:
    """Start the node and a client in one process, send the inputs, wait for the outputs."""
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    overrides = [
        Parameter('fingers', value=settings.fingers),
        Parameter('contact_model', value=settings.contact_model),
        Parameter('friction_coefficient', value=settings.friction),
        Parameter('torsional_friction', value=(settings.torsional_friction
                                               if settings.contact_model == 'soft_finger'
                                               else 0.0)),
        Parameter('cone_edges', value=settings.cone_edges),
        Parameter('torque_scale', value=model.auto_torque_scale),
        Parameter('object_mass', value=model.mass),
        Parameter('max_grasps', value=settings.max_grasps),
        # Raised only when the demo sends more candidates than the node's default bound.
        Parameter('max_candidates', value=max(len(candidates), 64)),
        Parameter('max_combinations', value=settings.max_combinations),
        Parameter('planning_timeout', value=settings.node_planning_timeout),
        Parameter('max_input_age', value=settings.wait + 10.0),
        # The demo shows the quality ranking: its table and figures are in ranked order
        # (the node's default publishes grasps whose targets are stable first, simulation.md 9).
        Parameter('fingertip_stiffness', value=0.0),
    ]
    executor = GraspPlannerExecutor(context=context)
    node = GraspPlannerNode(context=context, parameter_overrides=overrides)
    client = DemoClient(context=context)
    executor.add_node(node)
    executor.add_node(client)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        pose = object_pose()
        header = Header(stamp=node.get_clock().now().to_msg(), frame_id='world')
        pose_msg = PoseStamped(header=header, pose=msg_adapters.transform_to_pose(pose))
        candidates_msg = msg_adapters.contacts_to_pose_array(candidates, header, pose)
        start = time.monotonic()
        # Publish until the node has matched both publishers, then once more for safety.
        while (client.pose_pub.get_subscription_count() == 0
               or client.candidates_pub.get_subscription_count() == 0):
            if time.monotonic() - start > 10.0:
                raise RuntimeError('the node did not subscribe to the demo inputs')
            time.sleep(0.02)
        client.pose_pub.publish(pose_msg)
        time.sleep(0.05)
        client.candidates_pub.publish(candidates_msg)
        combinations = math.comb(len(candidates), settings.fingers)
        shown = start
        while not client.event.wait(0.2):
            now = time.monotonic()
            elapsed = now - start
            if _progress_due(shown, now):
                shown = now
                _progress(f'planning: {combinations} combinations of {len(candidates)} '
                          f'candidates, {elapsed:5.1f} s')
            if elapsed > settings.wait:
                raise RuntimeError(f'no answer from the node within {settings.wait:.0f} s')
        elapsed = time.monotonic() - start
        if client.refusal is not None:
            _progress(f'not planned: answer after {elapsed:.2f} s', final=True)
            raise NodeRefused(client.refusal)
        _progress(f'planned {combinations} combinations in {elapsed:.2f} s', final=True)
        return dict(client.received), elapsed
    finally:
        executor.shutdown()
        client.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        spinner.join(timeout=5.0)


def grasps_from_contacts(msg: PoseArray, settings: DemoSettings, model: ObjectModel,
                         reference: Sequence[Contact]) -> list[Grasp]:
    """Rebuild the ranked grasps (object frame) from the node's ~/grasp_contacts."""
    contacts = msg_adapters.pose_array_to_contacts(
        msg, world_frame='world', object_frame='object', object_transform=object_pose(),
        friction=settings.friction, model=settings.contact_model,
        torsional_friction=reference[0].torsional_friction if reference else 0.0,
        max_points=len(msg.poses) + 1)
    return [Grasp(contacts[i:i + settings.fingers], torque_scale=model.auto_torque_scale)
            for i in range(0, len(contacts), settings.fingers)]


def format_table(scores: Any, contact_wrenches: np.ndarray) -> str:
    """Return the table of ranked grasps and the best grasp's contact wrenches."""
    lines = [f'{"rank":>4} {"score":>9} {"epsilon":>9} {"volume":>11} {"max force [N]":>14}']
    for rank in range(len(scores.score)):
        lines.append(f'{rank + 1:>4} {scores.score[rank]:9.4f} {scores.epsilon[rank]:9.4f} '
                     f'{scores.volume[rank]:11.3e} {scores.max_contact_force[rank]:14.3f}')
    if len(contact_wrenches):
        lines.append('')
        lines.append('target contact wrenches of the best grasp (world frame, N and N m):')
        lines.append(f'{"finger":>6} ' + ' '.join(f'{c:>8}' for c in msg_adapters.WRENCH_COLUMNS))
        for finger, row in enumerate(contact_wrenches):
            lines.append(f'{finger + 1:>6} ' + ' '.join(f'{v:8.3f}' for v in row))
        total = contact_wrenches[:, :3].sum(axis=0)
        lines.append(f'{"sum":>6} ' + ' '.join(f'{v:8.3f}' for v in total)
                     + '   (holds the weight: sum of forces = m g up)')
    return '\n'.join(lines)


def run(settings: DemoSettings) -> DemoResult:
    """Run the whole demo; return what the node answered and the figures written."""
    model = centred_model(settings)
    candidates = sample_candidates(model, settings)
    if len(candidates) < settings.fingers:
        raise RuntimeError(f'only {len(candidates)} candidates could be sampled')
    received, elapsed = plan_through_node(model, candidates, settings)
    scores = msg_adapters.multiarray_to_scores(received['grasp_scores'])
    wrenches = msg_adapters.multiarray_to_contact_wrenches(received['contact_wrenches'])
    grasps = grasps_from_contacts(received['grasp_contacts'], settings, model, candidates)
    rotation = object_pose().rotation
    object_forces = wrenches[:, :3] @ rotation if len(wrenches) else np.zeros((0, 3))
    settings.out.mkdir(parents=True, exist_ok=True)
    figures: list[Path] = []
    name = (settings.mesh.stem if settings.mesh is not None else 'bottle')
    if grasps:
        figures.append(plot_object_grasps(
            model.vertices, model.faces, grasps, settings.out / 'grasps.png',
            forces=object_forces if len(object_forces) else None,
            candidates=np.array([c.position for c in candidates]),
            title=f'{name}: best {min(3, len(grasps))} of {len(grasps)} ranked grasps '
                  f'({settings.fingers} {settings.contact_model} contacts, '
                  f'mu = {settings.friction:g})'))
        quality = evaluate_grasp(grasps[0], settings.cone_edges)
        figures.append(plot_wrench_hull_projections(
            grasps[0], quality.epsilon, settings.out / 'wrench_hull.png',
            cone_edges=settings.cone_edges, weakest_direction=quality.weakest_direction,
            title=f'{name}, best grasp'))
    return DemoResult(model, candidates, grasps, scores, wrenches, object_forces, elapsed,
                      figures)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the demo from the command line; return the exit status."""
    settings = parse_args(argv)  # a usage error exits with status 2, as argparse does
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return cli.run_main(lambda: _report(settings, run(settings)),
                        failures=(((RuntimeError, ValueError, OSError), 1),),
                        prefix='grasp_planner_demo: ', interrupted=None)


def _report(settings: DemoSettings, result: DemoResult) -> int:
    """Print what the node answered and the figures written; return the exit status."""
    model = result.model
    print(f'object: {settings.mesh or "embedded bottle"}, mass {model.mass:.3f} kg, '
          f'radius {model.radius * 1000:.0f} mm, torque scale {model.auto_torque_scale:.2f} 1/m')
    print(f'{len(result.candidates)} candidates, {settings.fingers} '
          f'{settings.contact_model} fingers, mu = {settings.friction:g}, '
          f'{len(result.grasps)} force-closure grasps ranked by epsilon '
          f'(answer after {result.planning_seconds:.2f} s)\n')
    if not result.grasps:
        print('no candidate grasp is in force closure: try more candidates or more friction')
        return 0
    print(format_table(result.scores, result.contact_wrenches))
    print('\nfigures:')
    for path in result.figures:
        print(f'  {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

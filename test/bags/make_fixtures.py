#!/usr/bin/env python3
"""
Write the replay fixture bags of test/bags/ and, with --goldens, their golden outputs.

What it writes (all small: a few KB each)::

    test/bags/scenario_sqlite3/      sqlite3, metadata version 8 (QoS as a YAML string)
    test/bags/scenario_mcap/         mcap, metadata version 9 (QoS as a list): same messages
    test/bags/perception_topics/     sqlite3, version 9: the same scenario recorded under other
                                     topic names (/perception/...), plus a best-effort
                                     /perception/status topic; replayed with --remap
    test/bags/replay_params.yaml     the node parameters every replay of a fixture uses
    test/bags/golden/scenario/       with --goldens: the mcap output bag of an
                                     --as-fast-as-possible replay of scenario_sqlite3

The three fixtures record one scenario, so one golden serves them all: a replay of any of
them must give the same outputs, whatever the storage, metadata version or topic names
(``--goldens`` replays the other two as well and checks that they agree with the golden).

The scenario (2 s, stamps equal to log times from 1700000000 s): the object pose at 2 Hz,
moving slowly; four contact candidate sets (PoseArray, contact frames with z along the inward
normal) at 2 Hz, each 1 ms after a pose and stamped like it: a six-contact ring around a
cylinder (force closure), three contacts on one side (no closure), a ring expressed in the
world frame (paired with the pose by stamp), and four contacts at 90 degrees; an external
wrench (reliable, transient local, depth 1, as a latched topic) at 0.25 s and 1.25 s.

Usage (from the repository root, in an environment with rclpy and rosbags)::

    python test/bags/make_fixtures.py              # rewrite the input bags and params file
    python test/bags/make_fixtures.py --goldens    # regenerate the golden from them

Regenerate the goldens only when a change of the planner's output is intended, and say so in
the commit: ``git diff --stat test/bags/golden`` shows which outputs moved, and
``grasp_planner_replay compare OLD NEW`` shows how. Rewriting the input bags gives the same
messages every time (the storage files' bytes may differ), so they need rewriting only when
the scenario below changes.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
import shutil
import sys
import tempfile
from typing import Optional, Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion, Vector3
from geometry_msgs.msg import Wrench, WrenchStamped
import numpy as np
from rclpy.serialization import serialize_message
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness
from rosbags.interfaces import QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from std_msgs.msg import Header, String

HERE = Path(__file__).resolve().parent
#: First log time and stamp of every fixture [ns].
START_NS = 1_700_000_000 * 1_000_000_000
#: Parameters of the node for every fixture replay (written to replay_params.yaml).
PARAMS_FILE = HERE / 'replay_params.yaml'
GOLDEN_DIR = HERE / 'golden'
WORLD_FRAME = 'world'
OBJECT_FRAME = 'object'
CYLINDER_RADIUS = 0.04  # [m]

_INFINITE = QosTime(2147483647, 4294967295)


def recorded_qos(reliable: bool = True, transient_local: bool = False, depth: int = 10) -> Qos:
    """Return an offered QoS profile as rosbag2 records it."""
    return Qos(QosHistory.KEEP_LAST, depth,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


@dataclass(frozen=True)
class Fixture:
    """One fixture bag: where, how it is stored, its topic names and the replay's remaps."""

    name: str
    storage: str
    version: int
    topics: dict[str, str]  # role -> topic name
    remaps: tuple[str, ...] = ()
    extra_status_topic: Optional[str] = None
    qos: dict[str, Qos] = field(default_factory=dict)

    @property
    def path(self) -> Path:
        """The input bag directory."""
        return HERE / self.name

    @property
    def golden(self) -> Path:
        """The golden output bag directory (one scenario, one golden)."""
        return GOLDEN_DIR / 'scenario'

    def replay_args(self, out: Path) -> list[str]:
        """Return the arguments of grasp_planner_replay for a fast replay into ``out``."""
        args = [str(self.path), '--out', str(out), '--overwrite', '--as-fast-as-possible',
                '--params-file', str(PARAMS_FILE)]
        for remap in self.remaps:
            args += ['--remap', remap]
        return args


NODE_TOPICS = {
    'object_pose': '/grasp_planner/object_pose',
    'contact_candidates': '/grasp_planner/contact_candidates',
    'external_wrench': '/grasp_planner/external_wrench',
}
PERCEPTION_TOPICS = {
    'object_pose': '/perception/object_pose',
    'contact_candidates': '/perception/grasp_candidates',
    'external_wrench': '/perception/external_wrench',
}
#: QoS the fixtures were "recorded" with: the wrench as a latched topic, the rest default.
ROLE_QOS = {
    'object_pose': recorded_qos(),
    'contact_candidates': recorded_qos(),
    'external_wrench': recorded_qos(transient_local=True, depth=1),
}
#: A topic the node does not read, recorded best-effort (as sensor data is).
STATUS_QOS = recorded_qos(reliable=False, depth=5)

FIXTURES = (
    Fixture('scenario_sqlite3', 'sqlite3', 8, NODE_TOPICS),
    Fixture('scenario_mcap', 'mcap', 9, NODE_TOPICS),
    Fixture('perception_topics', 'sqlite3', 9, PERCEPTION_TOPICS,
            remaps=tuple(f'{PERCEPTION_TOPICS[r]}:={NODE_TOPICS[r]}' for r in NODE_TOPICS),
            extra_status_topic='/perception/status'),
)


def stamp(t_ns: int) -> Time:
    """Return nanoseconds as builtin_interfaces/Time."""
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def quaternion_from_matrix(rotation: np.ndarray) -> Quaternion:
    """Return the (x, y, z, w) quaternion of a rotation matrix (w >= 0)."""
    m = rotation
    w = np.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2.0
    x = np.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2.0
    y = np.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2.0
    z = np.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2.0
    x = np.copysign(x, m[2, 1] - m[1, 2])
    y = np.copysign(y, m[0, 2] - m[2, 0])
    z = np.copysign(z, m[1, 0] - m[0, 1])
    q = np.array([x, y, z, w]) / np.linalg.norm([x, y, z, w])
    return Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def yaw_matrix(yaw: float) -> np.ndarray:
    """Return the rotation about z by yaw [rad]."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def object_pose_at(t: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the object's rotation (3, 3) and position (3,) [m] in the world at t [s]."""
    return yaw_matrix(0.1 * t), np.array([0.5 + 0.01 * t, 0.0, 0.1])


def ring_contacts(angles_deg: Sequence[float], heights: Sequence[float]) -> list[np.ndarray]:
    """Return contact frames (4, 4) on the cylinder: z along the inward normal, x along +z."""
    frames = []
    for angle, height in zip(angles_deg, heights):
        a = np.radians(angle)
        outward = np.array([np.cos(a), np.sin(a), 0.0])
        normal = -outward
        t1 = np.array([0.0, 0.0, 1.0])
        frame = np.eye(4)
        frame[:3, :3] = np.column_stack([t1, np.cross(normal, t1), normal])
        frame[:3, 3] = CYLINDER_RADIUS * outward + np.array([0.0, 0.0, height])
        frames.append(frame)
    return frames


def pose_of(frame: np.ndarray) -> Pose:
    """Return a 4x4 transform as geometry_msgs/Pose."""
    p = frame[:3, 3]
    return Pose(position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                orientation=quaternion_from_matrix(frame[:3, :3]))


def candidate_sets() -> list[tuple[float, str, list[np.ndarray]]]:
    """Return the candidate sets: (pose time [s] they are stamped with, frame, frames)."""
    ring = ring_contacts([0, 60, 120, 180, 240, 300], [0.01, -0.01] * 3)
    one_side = ring_contacts([0, 30, 60], [0.0, 0.005, -0.005])
    world_ring = ring_contacts([15, 75, 135, 195, 255, 315], [0.0] * 6)
    rotation, position = object_pose_at(1.0)
    world = np.eye(4)
    world[:3, :3], world[:3, 3] = rotation, position
    world_ring = [world @ frame for frame in world_ring]
    cross = ring_contacts([0, 90, 180, 270], [0.0, 0.01, 0.0, -0.01])
    return [(0.0, OBJECT_FRAME, ring), (0.5, OBJECT_FRAME, one_side),
            (1.0, WORLD_FRAME, world_ring), (1.5, OBJECT_FRAME, cross)]


def scenario(duration: float = 2.0, pose_rate: float = 2.0,
             candidates: bool = True) -> list[tuple[int, str, object]]:
    """Return the scenario as (log time [ns], role, rclpy message), sorted by time."""
    events: list[tuple[int, str, object]] = []
    count = int(round(duration * pose_rate))
    for k in range(count):
        t_ns = START_NS + int(round(k * 1e9 / pose_rate))
        rotation, position = object_pose_at((t_ns - START_NS) * 1e-9)
        frame = np.eye(4)
        frame[:3, :3], frame[:3, 3] = rotation, position
        events.append((t_ns, 'object_pose', PoseStamped(
            header=Header(stamp=stamp(t_ns), frame_id=WORLD_FRAME), pose=pose_of(frame))))
    for t, force, torque in ((0.25, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0)),
                             (1.25, (0.5, 0.0, -2.0), (0.0, 0.02, 0.0))):
        if t >= duration:
            continue
        t_ns = START_NS + int(round(t * 1e9))
        events.append((t_ns, 'external_wrench', WrenchStamped(
            header=Header(stamp=stamp(t_ns), frame_id=WORLD_FRAME),
            wrench=Wrench(force=Vector3(x=force[0], y=force[1], z=force[2]),
                          torque=Vector3(x=torque[0], y=torque[1], z=torque[2])))))
    if candidates:
        for t, frame_id, frames in candidate_sets():
            if t >= duration:
                continue
            stamp_ns = START_NS + int(round(t * 1e9))
            events.append((stamp_ns + 1_000_000, 'contact_candidates', PoseArray(
                header=Header(stamp=stamp(stamp_ns), frame_id=frame_id),
                poses=[pose_of(f) for f in frames])))
    events.sort(key=lambda e: e[0])
    return events


def write_bag(path: Path, events: Sequence[tuple[int, str, object]], topics: dict[str, str],
              storage: str = 'sqlite3', version: int = 9,
              qos: Optional[dict[str, Qos]] = None,
              extra: Sequence[tuple[str, str, Qos, Sequence[tuple[int, object]]]] = ()) -> None:
    """
    Write events to a new bag directory (replacing it).

    Parameters
    ----------
    path : Path
        Bag directory.
    events : sequence of (int, str, message)
        Log time [ns], role (a key of ``topics``) and rclpy message.
    topics : dict
        Role -> topic name.
    storage : str
        'sqlite3' or 'mcap'.
    version : int
        Metadata version, 8 or 9.
    qos : dict or None
        Role -> recorded offered profile (default :data:`ROLE_QOS`).
    extra : sequence
        More topics: (name, msgtype, qos, [(log time [ns], rclpy message)]).

    """
    if path.exists():
        shutil.rmtree(path)
    qos = dict(ROLE_QOS if qos is None else qos)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=version, storage_plugin=plugin)
    writer.open()
    try:
        connections = {}
        for role, topic in topics.items():
            if not any(r == role for _, r, _ in events):
                continue
            msg = next(m for _, r, m in events if r == role)
            msgtype = type(msg).__module__.split('.')[0] + '/msg/' + type(msg).__name__
            connections[role] = writer.add_connection(
                topic, msgtype, typestore=typestore,
                offered_qos_profiles=[qos.get(role, recorded_qos())])
        records = [(t, connections[role], serialize_message(msg)) for t, role, msg in events]
        for name, msgtype, profile, messages in extra:
            conn = writer.add_connection(name, msgtype, typestore=typestore,
                                         offered_qos_profiles=[profile])
            records.extend((t, conn, serialize_message(m)) for t, m in messages)
        records.sort(key=lambda r: r[0])
        for t_ns, conn, data in records:
            writer.write(conn, t_ns, data)
    finally:
        writer.close()


def write_fixture(fixture: Fixture) -> None:
    """Write one fixture input bag."""
    extra = []
    if fixture.extra_status_topic:
        messages = [(START_NS + k * 500_000_000 + 2_000_000, String(data=f'tracking {k}'))
                    for k in range(4)]
        extra.append((fixture.extra_status_topic, 'std_msgs/msg/String', STATUS_QOS,
                      messages))
    write_bag(fixture.path, scenario(), fixture.topics, fixture.storage, fixture.version,
              extra=extra)


def write_rate_bag(path: Path, duration: float = 3.0, rate: float = 30.0,
                   storage: str = 'sqlite3') -> None:
    """Write the scenario with object poses at ``rate`` Hz for ``duration`` s (real-time test)."""
    events = scenario(duration=duration, pose_rate=rate)
    write_bag(path, events, NODE_TOPICS, storage)


PARAMS_YAML = f"""\
# Node parameters of every replay of the fixture bags, written by test/bags/make_fixtures.py.
# Pinned, so that a change of a default does not move the golden outputs unannounced;
# planning_timeout is generous, so that a slow or busy machine never discards a plan.
grasp_planner:
  ros__parameters:
    world_frame: {WORLD_FRAME}
    object_frame: {OBJECT_FRAME}
    fingers: 3
    contact_model: hard_finger
    friction_coefficient: 0.5
    torsional_friction: 0.0
    cone_edges: 8
    torque_scale: 0.0
    quality_metric: epsilon
    force_objective: min_max_force
    max_normal_force: 0.0
    friction_margin: 0.3
    min_normal_force: 1.0
    force_optimum_tolerance: 0.05
    fingertip_stiffness: 300.0
    object_mass: 0.5
    max_candidates: 64
    max_grasps: 3
    sync_slop: 0.1
    max_input_age: 1.0
    planning_timeout: 60.0
    bandit_enabled: false
"""


def write_goldens() -> int:
    """
    Replay the first fixture into the golden, check the others agree; return an exit status.

    The replays run ``grasp_planner_replay`` in this process, with --as-fast-as-possible.
    """
    sys.path.insert(0, str(HERE.parent.parent))
    from grasp_planner.tools.replay import main as replay
    GOLDEN_DIR.mkdir(exist_ok=True)
    first, *others = FIXTURES
    print(f'golden from {first.name}', flush=True)
    status = replay(first.replay_args(first.golden))
    if status != 0:
        print(f'error: the replay of {first.name} failed ({status})', file=sys.stderr)
        return status
    with tempfile.TemporaryDirectory() as tmp:
        for fixture in others:
            out = Path(tmp) / fixture.name
            print(f'checking {fixture.name} against the golden', flush=True)
            status = replay(fixture.replay_args(out) + ['--compare', str(fixture.golden)])
            if status != 0:
                print(f'error: the replay of {fixture.name} does not give the golden '
                      f'outputs ({status})', file=sys.stderr)
                return status
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Write the fixtures (and, with --goldens, the goldens); return an exit status."""
    parser = argparse.ArgumentParser(
        description='Write the replay fixture bags and params file in test/bags/ or, with '
                    '--goldens, the golden output bag (see the docstring at the top of this '
                    'file).')
    parser.add_argument('--goldens', action='store_true',
                        help='regenerate test/bags/golden/scenario by replaying the fixtures '
                             'with --as-fast-as-possible (only for an intended change of the '
                             'outputs); the input bags are left as they are')
    args = parser.parse_args(argv)
    if args.goldens:
        return write_goldens()
    PARAMS_FILE.write_text(PARAMS_YAML)
    for fixture in FIXTURES:
        write_fixture(fixture)
        print(f'wrote {fixture.path.relative_to(HERE.parent.parent)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
A set of objects no one tuned for, planned as the node plans them and executed in MuJoCo.

:func:`object_set` builds 22 centred object models: trimesh primitives at several aspect ratios
and a cone, convex hulls of random point sets, non-convex solids of revolution (a mug with its
cavity, a bowl), a torus, and the demo bottle. :func:`plan_object` plans one of them with the
ROS-free planner (:class:`grasp_planner.planning.planner.GraspPlanner`) and the node's
parameters (its defaults unless overridden): candidates sampled on the model, the best grasp
and its targets against the weight, in the object frame (the object pose is the identity).
:func:`run_object` simulates those targets (:mod:`grasp_planner.sim.run`) at several friction
scales. ``scripts/object_set_study.py`` prints the tables and the figure of docs/simulation.md.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Mapping, Optional, Sequence

from grasp_planner.core import load_demo_object, object_model_from_arrays, ObjectModel
from grasp_planner.core._typing import FloatArray
from grasp_planner.core.force_stiffness import critical_stiffness
from grasp_planner.planning.parameters import from_values
from grasp_planner.planning.planner import GraspPlanner
from grasp_planner.sim.plan import primitive_model
from grasp_planner.sim.run import SceneRunner
from grasp_planner.sim.scene import build_scene, SimulationSettings
import numpy as np

#: The parameter overrides of the plain exact optimum (the node's targets before issue 16),
#: best grasp by quality alone.
EXACT_OPTIMUM = {'friction_margin': 0.0, 'min_normal_force': 0.0,
                 'force_optimum_tolerance': 0.0, 'fingertip_stiffness': 0.0}
#: The default targets with the best grasp by quality alone (no stability check).
RANKED_ONLY = {'fingertip_stiffness': 0.0}
#: Primitives at several aspect ratios (``NAME:SIZES`` of :func:`primitive_model`) [m].
PRIMITIVE_SPECS = (
    'sphere:0.03', 'sphere:0.045', 'box:0.06,0.06,0.06', 'box:0.04,0.06,0.12',
    'box:0.03,0.08,0.08', 'box:0.05,0.05,0.15', 'cylinder:0.02,0.15', 'cylinder:0.04,0.08',
    'cylinder:0.06,0.04', 'capsule:0.02,0.1', 'capsule:0.035,0.05')
#: Seeds of the convex hulls of random point sets.
HULL_SEEDS = (0, 1, 2, 3, 4, 5)
#: The held-out set (:func:`held_out_set`): the primitives of ``scripts/sim_study.py``, six
#: other aspect ratios, other hull seeds, two other tori (major, minor radius) [m].
HELD_OUT_PRIMITIVES = (
    'sphere:0.04', 'box:0.05,0.07,0.1', 'box:0.04,0.04,0.12', 'cylinder:0.03,0.12',
    'cylinder:0.05,0.06', 'capsule:0.025,0.08', 'sphere:0.025', 'box:0.02,0.06,0.1',
    'box:0.07,0.07,0.03', 'cylinder:0.025,0.1', 'cylinder:0.05,0.03', 'capsule:0.03,0.12')
HELD_OUT_SEEDS = (6, 7, 8, 9, 10, 11, 12, 13)
HELD_OUT_TORI = ((0.035, 0.012), (0.05, 0.02))
#: A contact deeper than this inside the convex hull [m] is not on the simulated surface.
HULL_TOLERANCE = 0.001
#: Sectors of the solids of revolution (their meshes and their convex pieces).
SECTIONS = 48
#: The mug: outer and inner radius, height, bottom thickness [m].
MUG_SIZES = (0.04, 0.035, 0.09, 0.005)
MUG_PROFILE = ((0.0, 0.0), (0.04, 0.0), (0.04, 0.09), (0.035, 0.09), (0.035, 0.005),
               (0.0, 0.005))
#: The torus: major and minor radius [m].
TORUS_SIZES = (0.04, 0.015)
_NOW_NS = 1_000_000_000


def _centred(vertices: Any, faces: Any, source: str) -> ObjectModel:
    model = object_model_from_arrays(np.asarray(vertices), np.asarray(faces), density=1000.0,
                                     source=source)
    return model.moved(np.eye(3), -model.center_of_mass)


def _revolved(profile: Sequence[tuple[float, float]], source: str) -> ObjectModel:
    """Return a watertight solid of revolution about z of a closed (radius, height) profile."""
    return _centred(*_revolved_mesh(profile), source)


def _revolved_mesh(profile: Sequence[tuple[float, float]]) -> tuple[FloatArray, Any]:
    import trimesh

    mesh = trimesh.creation.revolve(np.asarray(profile, dtype=np.float64), sections=SECTIONS)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def _revolved_parts(polygons: Sequence[Sequence[tuple[float, float]]],
                    shift: FloatArray) -> list[FloatArray]:
    """Convex pieces of a solid of revolution: each convex (r, z) polygon over each sector."""
    angles = 2.0 * np.pi * np.arange(SECTIONS + 1) / SECTIONS
    parts = []
    for polygon in polygons:
        r, z = np.asarray(polygon, dtype=np.float64).T
        for a, b in zip(angles[:-1], angles[1:]):
            points = [np.column_stack([r * math.cos(t), r * math.sin(t), z]) for t in (a, b)]
            parts.append(np.unique(np.vstack(points), axis=0) + shift)
    return parts


def collision_parts(name: str) -> Optional[list[FloatArray]]:
    """
    Return a convex decomposition of a non-convex object of the set (centred), or None.

    MuJoCo collides a mesh as its convex hull; the mug, the bowl and the torus are simulated
    as the union of these pieces instead (each the hull of a sector of a convex cross-section,
    on the vertices of the mesh), so that a contact in the cavity or the hole is on the
    simulated surface.
    """
    if name == 'mug':
        vertices, faces = _revolved_mesh(MUG_PROFILE)
        shift = -object_model_from_arrays(vertices, faces, density=1000.0).center_of_mass
        outer, inner, height, bottom = MUG_SIZES
        return _revolved_parts([[(0.0, 0.0), (outer, 0.0), (outer, bottom), (0.0, bottom)],
                                [(inner, bottom), (outer, bottom), (outer, height),
                                 (inner, height)]], shift)
    if name == 'bowl':
        profile = _bowl_profile()
        vertices, faces = _revolved_mesh(profile)
        shift = -object_model_from_arrays(vertices, faces, density=1000.0).center_of_mass
        count = (len(profile) - 2) // 2   # outer arc points after the axis point, then inner
        outer = profile[:count + 1]
        inner = profile[count + 1:][::-1]
        quads = [[outer[i], outer[i + 1], inner[i + 1], inner[i]] for i in range(count)]
        return _revolved_parts(quads, shift)
    if name == 'torus' or name.startswith('torus:'):
        major, minor = _torus_sizes(name)
        circle = 2.0 * np.pi * np.arange(24) / 24
        polygon = [(major + minor * math.cos(t), minor * math.sin(t)) for t in circle]
        return _revolved_parts([polygon], np.zeros(3))
    return None


def random_hull(seed: int) -> ObjectModel:
    """Return the convex hull of 40 points of an anisotropic Gaussian (axes 2 to 4 cm)."""
    import trimesh

    rng = np.random.default_rng([16, seed])
    axes = rng.uniform(0.02, 0.04, size=3)
    hull = trimesh.convex.convex_hull(rng.normal(size=(40, 3)) * axes)
    return _centred(hull.vertices, hull.faces, f'hull:{seed}')


def cone() -> ObjectModel:
    """Return a cone: base radius 3.5 cm, height 8 cm."""
    import trimesh

    mesh = trimesh.creation.cone(0.035, 0.08, sections=48)
    return _centred(mesh.vertices, mesh.faces, 'cone')


def mug() -> ObjectModel:
    """Return a mug without handle: radius 4 cm, 9 cm tall, 5 mm walls and bottom."""
    return _revolved(MUG_PROFILE, 'mug')


def bowl() -> ObjectModel:
    """Return a bowl: a spherical shell segment, outer radius 6 cm, 4 mm wall."""
    return _revolved(_bowl_profile(), 'bowl')


def _bowl_profile() -> list[tuple[float, float]]:
    outer, wall = 0.06, 0.004
    angles = np.linspace(0.0, 0.45 * math.pi, 12)
    profile = [(0.0, 0.0)] + [(outer * math.sin(a), outer * (1.0 - math.cos(a)))
                              for a in angles[1:]]
    rim = outer * (1.0 - math.cos(angles[-1]))
    inner = outer - wall
    profile += [((outer - wall) * math.sin(a), rim - inner * (math.cos(a) - math.cos(angles[-1])))
                for a in angles[::-1][:-1]]
    profile.append((0.0, rim - inner * (1.0 - math.cos(angles[-1]))))
    return profile


def torus(name: str = 'torus') -> ObjectModel:
    """Return a torus: ``torus`` (major radius 4 cm, minor 1.5 cm) or ``torus:MAJOR,MINOR``."""
    import trimesh

    mesh = trimesh.creation.torus(*_torus_sizes(name), major_sections=SECTIONS,
                                  minor_sections=24)
    return _centred(mesh.vertices, mesh.faces, name)


def _torus_sizes(name: str) -> tuple[float, float]:
    if name == 'torus':
        return TORUS_SIZES
    major, minor = (float(v) for v in name.partition(':')[2].split(','))
    return major, minor


def demo_bottle() -> ObjectModel:
    """Return the demo bottle of the package data (a full bottle of water), centred."""
    model = load_demo_object()
    return model.moved(np.eye(3), -model.center_of_mass)


def object_set() -> dict[str, Callable[[], ObjectModel]]:
    """Return the builders of the 22 objects by name (each builds a centred ObjectModel)."""
    builders: dict[str, Callable[[], ObjectModel]] = {}
    for spec in PRIMITIVE_SPECS:
        builders[spec] = (lambda s=spec: primitive_model(s))
    for seed in HULL_SEEDS:
        builders[f'hull:{seed}'] = (lambda s=seed: random_hull(s))
    builders.update({'cone': cone, 'mug': mug, 'bowl': bowl, 'torus': torus,
                     'demo_bottle': demo_bottle})
    return builders


def held_out_set() -> dict[str, Callable[[], ObjectModel]]:
    """
    Return 22 other objects, for checking a change measured on :func:`object_set`.

    The six primitives of ``scripts/sim_study.py`` (where the target defaults were chosen),
    six primitives at aspect ratios the set does not have, random hulls of seeds 6 to 13 and
    two tori of other sizes.
    """
    builders: dict[str, Callable[[], ObjectModel]] = {}
    for spec in HELD_OUT_PRIMITIVES:
        builders[spec] = (lambda s=spec: primitive_model(s))
    for seed in HELD_OUT_SEEDS:
        builders[f'hull:{seed}'] = (lambda s=seed: random_hull(s))
    for sizes in HELD_OUT_TORI:
        name = 'torus:' + ','.join(f'{v:g}' for v in sizes)
        builders[name] = (lambda n=name: torus(n))
    return builders


@dataclass(frozen=True, eq=False)
class PlannedObject:
    """The best grasp the planner found for an object and its published targets."""

    name: str
    model: ObjectModel
    grasps: int                 # force-closure grasps ranked (0: none)
    grasp: Any                  # the best Grasp, None without one
    forces: Optional[FloatArray]  # (k, 3) world = object-frame targets, None when unpublished
    max_force: float            # [N] the largest target force (0 when unpublished)
    off_hull: float = 0.0       # [m] the largest depth of a contact inside the simulated solid
    parts: Optional[list[FloatArray]] = None   # convex decomposition (None: the mesh's hull)
    stiffness: float = math.inf  # [N/m] critical stiffness of the targets (inf: none)
    rank: int = 0               # the published grasp's place in the quality ranking


def plan_object(name: str, model: ObjectModel,
                overrides: Optional[Mapping[str, Any]] = None) -> PlannedObject:
    """
    Plan as the node does with its default parameters (and ``overrides``).

    Two defaults that are about the clock, not the grasp, are lifted: ``max_input_age`` (the
    inputs carry a fixed stamp) and ``planning_timeout`` (60 s: a loaded machine can take
    longer than the default 1 s, and a timed-out plan publishes nothing).
    """
    values: dict[str, Any] = {'max_input_age': 0.0, 'planning_timeout': 60.0}
    values.update(overrides or {})
    planner = GraspPlanner(from_values(values))
    planner.set_object_model(model)
    planner.set_object_pose(np.eye(3), np.zeros(3), _NOW_NS)
    result = planner.plan(_NOW_NS)
    best = result.best
    if best is None:
        return PlannedObject(name, model, 0, None, None, 0.0)
    if not best.force_feasible:
        return PlannedObject(name, model, len(result.grasps), best.grasp, None, 0.0)
    forces = np.array(best.force.world_forces)
    parts = collision_parts(name)
    rank = sorted(result.grasps, key=lambda g: -g.ranked.score).index(best)
    return PlannedObject(name, model, len(result.grasps), best.grasp, forces,
                         float(best.force.max_contact_force),
                         hull_depth(model, best.grasp.positions, parts), parts,
                         critical_stiffness(best.grasp.positions, forces, model.center_of_mass),
                         rank)


def hull_depth(model: ObjectModel, points: FloatArray,
               parts: Optional[Sequence[FloatArray]] = None) -> float:
    """
    Return the largest depth [m] of points inside the simulated solid (0 on its surface).

    MuJoCo collides a mesh as its convex hull (or, with ``parts``, as the union of their
    hulls): a contact deeper inside than the fingertip's reach is not on the simulated surface
    (a cavity, the hole of a torus). With ``parts`` it is the largest depth inside one piece,
    0 on the simulated surface and at most the half-width of a piece elsewhere (the pieces are
    thin sectors), so it tells a surface point from an inner one, not how deep the latter is.
    """
    from scipy.spatial import ConvexHull

    depth = np.zeros(len(points))
    for hull in (model.vertices,) if parts is None else parts:
        equations = ConvexHull(hull).equations
        signed = points @ equations[:, :3].T + equations[:, 3]
        depth = np.maximum(depth, -np.max(signed, axis=1))
    return float(np.max(depth))


@dataclass(frozen=True, eq=False)
class ObjectRun:
    """Simulated outcome of one planned object at one friction scale."""

    held: bool
    drift: float   # [m] largest drift of the centre of mass
    tilt: float    # [rad] largest tilt
    outcome: str   # 'held', 'slipped', 'dropped' or 'no targets'


def run_object(planned: PlannedObject, friction_scale: float = 1.0,
               duration: float = 2.0) -> ObjectRun:
    """Simulate the published targets of an object's best grasp (none: not held)."""
    if planned.forces is None:
        return ObjectRun(False, math.inf, math.inf, 'no targets')
    settings = SimulationSettings(duration=duration, friction_scale=friction_scale)
    result = SceneRunner(build_scene(planned.model, planned.grasp, planned.forces,
                                     settings=settings,
                                     collision_parts=planned.parts)).run()
    return ObjectRun(bool(result.held), float(result.max_drift), float(result.max_tilt),
                     result.outcome.value)


@dataclass(frozen=True, eq=False)
class Diagnosis:
    """Why a planned object's run fails: its targets, and two runs that change one cause each."""

    weight_ratio: float       # largest target force / the weight
    stiffness: float          # [N/m] critical stiffness of the targets
    tangential: float         # [N] largest tangential target force (the creep grows with it)
    cone_use: float           # largest |f_t| / (simulated mu f_n) of the targets
    no_creep: ObjectRun       # the same run with MuJoCo's noslip solver (no friction creep)
    stiffer: ObjectRun        # the same run with twice the controller stiffness


def diagnose(planned: PlannedObject, friction_scale: float = 1.0,
             duration: float = 2.0) -> Optional[Diagnosis]:
    """
    Return what :func:`run_object` depends on for one object, None without targets.

    The two extra runs are diagnostics, not settings: ``no_creep`` removes the creep of
    MuJoCo's soft friction (its noslip solver, 20 iterations: Coulomb's sticking without the
    slow slide of docs/simulation.md, section 2), ``stiffer`` doubles ``stiffness`` (and
    ``damping``, the same damping ratio), a controller stiff enough for a larger squeeze.
    """
    if planned.forces is None:
        return None
    forces = planned.forces
    normals = planned.grasp.normals
    normal = np.einsum('ij,ij->i', forces, normals)
    tangential = np.linalg.norm(forces - normal[:, None] * normals, axis=1)
    mu = np.array([c.friction for c in planned.grasp.contacts]) * friction_scale
    weight = planned.model.mass * 9.80665
    base = SimulationSettings(duration=duration, friction_scale=friction_scale)
    runs = []
    for settings, noslip in ((base, 20), (SimulationSettings(
            duration=duration, friction_scale=friction_scale, stiffness=2.0 * base.stiffness,
            damping=math.sqrt(2.0) * base.damping), 0)):
        runner = SceneRunner(build_scene(planned.model, planned.grasp, forces,
                                         settings=settings, collision_parts=planned.parts))
        runner.model.opt.noslip_iterations = noslip
        result = runner.run()
        runs.append(ObjectRun(bool(result.held), float(result.max_drift),
                              float(result.max_tilt), result.outcome.value))
    use = tangential / np.maximum(mu * normal, 1e-12)
    return Diagnosis(planned.max_force / weight, planned.stiffness, float(np.max(tangential)),
                     float(np.max(use)), runs[0], runs[1])

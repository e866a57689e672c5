"""
The parameters of the grasp_planner node: one table, pure validators, a frozen snapshot.

In the manner of generate_parameter_library, every parameter is declared once, as a field of
:class:`GraspPlannerParameters` with its type (the annotation), default, description,
read-only flag, range or choices and validators (the field's metadata). Everything else is
generated from that table (:mod:`grasp_planner.planning.parameter_views`): the ROS parameter
descriptors (so ``ros2 param describe`` documents the node), the Markdown table of docs/node.md
and the default YAML file (``python -m grasp_planner.planning.parameters --markdown`` or
``--yaml``).

Validators are pure functions of a whole candidate snapshot returning an error string, or ''
when the value is acceptable; cross-field rules are validators too
(:mod:`grasp_planner.planning.parameter_rules`). The node validates every
set with :func:`validate` and reads the frozen snapshot (``params.friction_coefficient``),
never dict keys.

This module imports no ROS package, so the ROS-free planner and its tests can use the
snapshot.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field, fields, replace
import math
import sys
import typing
from typing import Any, Mapping, Optional, Sequence, Union

from grasp_planner.core import ContactModel, ForceObjective, ROBUST_METRICS
from grasp_planner.core.forces import ForceSolver
from grasp_planner.core.hands import HAND_TYPES
from grasp_planner.core.metrics import METRICS
from grasp_planner.planning.parameter_rules import (
    fingers_match_hand,
    fingers_within_max_candidates,
    frame_name,
    frames_differ,
    hand_is_valid,
    linearized_needs_sum_squares,
    mesh_candidates_within_max_candidates,
    soft_finger_needs_torsion,
    sync_slop_within_max_input_age,
    Validator,
    viewpoint_is_valid,
)

ParameterValue = Union[bool, int, float, str]

# The choices come from the core's enums and registries (one table per fact).
CONTACT_MODELS = tuple(model.value for model in ContactModel)
QUALITY_METRICS = tuple(METRICS) + ROBUST_METRICS
FORCE_OBJECTIVES = tuple(objective.value for objective in ForceObjective)
FORCE_SOLVERS = tuple(solver.value for solver in ForceSolver)
HAND_CHOICES = tuple(HAND_TYPES)

# What a change of a parameter invalidates in the planner (ParameterSpec.invalidates): the
# object model is rebuilt, the candidates are ranked anew, the force optimizers are rebuilt.
# Every other parameter is read afresh by each plan and invalidates nothing.
OBJECT_MODEL = 'object_model'
RANKING = 'ranking'
FORCES = 'forces'
CACHES = (OBJECT_MODEL, RANKING, FORCES)


class InvalidParameterError(ValueError):
    """A parameter value or combination is refused; the message starts with the name."""


@dataclass(frozen=True)
class ParameterSpec:
    """
    One row of the parameter table.

    name : the ROS parameter name; the snapshot attribute is the name with every '.' as '_'
        (``hand.max_aperture`` is ``params.hand_max_aperture``)
    value_type : bool, int, float or str
    default : the default value, of ``type``
    description : one sentence with the unit in brackets where there is one
    read_only : True when the value is fixed once the node is constructed
    bounds : inclusive (low, high) for int and float parameters, else None
    choices : the accepted values of a str parameter, empty when free
    validators : pure rules over the whole snapshot, each returning an error string or ''
    invalidates : what its change invalidates in the planner, one of :data:`CACHES` or ''
    """

    name: str
    value_type: type
    default: ParameterValue
    description: str
    read_only: bool = False
    bounds: Optional[tuple[float, float]] = None
    choices: tuple[str, ...] = ()
    validators: tuple[Validator, ...] = ()
    invalidates: str = ''

    def check(self, value: Any) -> str:
        """Return an error for a value of the wrong type, out of range or not a choice."""
        if self.value_type is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f'{self.name}: expected a double, got {value!r}'
            if not math.isfinite(value):
                return f'{self.name}: must be finite, got {value!r}'
        elif (isinstance(value, bool) != (self.value_type is bool)
              or not isinstance(value, self.value_type)):
            return f'{self.name}: expected {self.value_type.__name__}, got {value!r}'
        if self.bounds is not None and not self.bounds[0] <= value <= self.bounds[1]:
            return (f'{self.name}: must be in [{_number(self.bounds[0])}, '
                    f'{_number(self.bounds[1])}], got {value!r}')
        if self.choices and value not in self.choices:
            return f'{self.name}: must be one of {", ".join(self.choices)}, got {value!r}'
        return ''

    @property
    def attribute(self) -> str:
        """The snapshot attribute holding the value (the name with '.' as '_')."""
        return attribute_of(self.name)


def attribute_of(name: str) -> str:
    """Return the snapshot attribute of a parameter name ('.' becomes '_')."""
    return name.replace('.', '_')


def _number(value: float) -> str:
    if not isinstance(value, float):
        return str(value)
    mantissa, _, exponent = f'{value:g}'.partition('e')
    return f'{mantissa}e{int(exponent)}' if exponent else mantissa


def parameter(default: ParameterValue, description: str, *, read_only: bool = False,
              bounds: Optional[tuple[float, float]] = None,
              choices: Sequence[str] = (), validators: Sequence[Validator] = (),
              invalidates: str = '', name: str = '') -> Any:
    """
    Declare one row of the parameter table as a dataclass field with its metadata.

    ``name`` is the ROS name of a namespaced parameter (``hand.type`` for the field
    ``hand_type``); by default the field's name.
    """
    if invalidates and invalidates not in CACHES:
        raise TypeError(f'invalidates must be one of {CACHES}, got {invalidates!r}')
    return field(default=default, metadata={'parameter': {
        'description': description, 'read_only': read_only, 'bounds': bounds,
        'choices': tuple(choices), 'validators': tuple(validators),
        'invalidates': invalidates, 'name': name}})


@dataclass(frozen=True)
class GraspPlannerParameters:
    """
    The parameter table of the grasp_planner node, and its frozen typed snapshot.

    Each field is a parameter; its metadata holds the description, read-only flag, range or
    choices and validators (see :func:`parameter`). Build snapshots with :func:`from_values`
    or :func:`updated`, which validate; the default constructor gives the defaults.
    """

    world_frame: str = parameter(
        'world', 'Fixed frame of object poses and of every output; world-frame candidates '
        'and external wrenches are accepted in it.', read_only=True,
        validators=[frame_name('world_frame')])
    object_frame: str = parameter(
        'object', 'Body frame of the object (the pose on ~/object_pose places it in '
        'world_frame); candidates and external wrenches are also accepted in it.',
        read_only=True, validators=[frame_name('object_frame'), frames_differ])
    fingers: int = parameter(
        3, 'Contacts per grasp: the grasps are the force-closure combinations of this many '
        'distinct candidates.', bounds=(1, 8), validators=[fingers_within_max_candidates],
        invalidates=RANKING)
    contact_model: str = parameter(
        ContactModel.HARD_FINGER.value,
        'Contact model of every candidate: frictionless point, point contact '
        'with friction (hard finger) or soft finger (adds torsion about the normal).',
        choices=CONTACT_MODELS, validators=[soft_finger_needs_torsion], invalidates=RANKING)
    friction_coefficient: float = parameter(
        0.5, 'Coulomb friction coefficient mu of every contact (unused by frictionless).',
        bounds=(0.0, 10.0), invalidates=RANKING)
    torsional_friction: float = parameter(
        0.0, 'Soft-finger torsion coefficient gamma [m], |tau_n| <= gamma f_n (soft_finger '
        'only, where it must be > 0).', bounds=(0.0, 1.0), invalidates=RANKING)
    cone_edges: int = parameter(
        8, 'Edges of the pyramidal friction cone in the quality metrics (force optimization '
        'uses the exact cones).', bounds=(3, 64), invalidates=RANKING)
    torque_scale: float = parameter(
        0.0, 'lambda [1/m] multiplying torques in the quality metrics; 0 = 1 / the object '
        'model radius, or without a model 1 / (largest distance of a candidate to the centre '
        'of mass).', bounds=(0.0, 1.0e6), invalidates=RANKING)
    quality_metric: str = parameter(
        'epsilon', 'Ranking metric: epsilon (largest ball in the wrench hull), volume (of '
        'the hull), min_singular_value or isotropy_index (sigma_min and sigma_min / sigma_max '
        'of the torque-scaled grasp map; searched exhaustively), or under the noise model: '
        'p_force_closure (probability of force closure) or robust_epsilon (its 10% epsilon '
        'quantile), docs/robust.md.',
        choices=QUALITY_METRICS, invalidates=RANKING)
    force_objective: str = parameter(
        ForceObjective.MIN_MAX_FORCE.value,
        'Objective of the contact force optimization: the largest contact '
        'force, the sum of squared forces, or feasibility only.', choices=FORCE_OBJECTIVES,
        invalidates=FORCES)
    max_normal_force: float = parameter(
        0.0, 'Upper bound on every contact normal force [N]; 0 = unbounded.',
        bounds=(0.0, 1.0e6), invalidates=FORCES)
    object_mass: float = parameter(
        0.0, 'Object mass [kg]; 0 = from the object model (object_density x the volume of '
        'its watertight mesh), or 0.5 kg without a model. Its weight (g = 9.80665 m/s^2 '
        'along -z of world_frame) is the external wrench until one arrives on '
        '~/external_wrench.', bounds=(0.0, 1.0e4), invalidates=OBJECT_MODEL)
    max_candidates: int = parameter(
        64, 'Largest accepted number of candidates in one message; a larger message is '
        'rejected (counted as too_many_points).', bounds=(1, 1024))
    max_grasps: int = parameter(
        10, 'Largest number of ranked grasps published.', bounds=(1, 1000), invalidates=RANKING)
    cloud_normals_inward: bool = parameter(
        True, 'Normals in ~/contact_candidates_cloud point into the object (the package '
        'convention); false for outward normals, as PCL orients them toward the sensor.')
    sync_slop: float = parameter(
        0.1, 'Largest stamp difference [s] between world-frame candidates and the object '
        'pose used to bring them to the object frame.', bounds=(0.0, 10.0),
        validators=[sync_slop_within_max_input_age])
    max_input_age: float = parameter(
        1.0, 'Largest age [s] of the object pose, world-frame candidates and external wrench '
        'on arrival and when planning (stamps as far in the future are refused too), and of '
        'the last contact wrenches, withdrawn once older; 0 = no check (also skipped while '
        'the clock is zero).', bounds=(0.0, 3600.0))
    planning_timeout: float = parameter(
        1.0, 'Largest planning time [s]; a slower plan is discarded (no new outputs, '
        'diagnostics ERROR with the timing), and the plan service reports the timeout.',
        bounds=(0.001, 3600.0))
    object_mesh: str = parameter(
        '', 'Path of the object mesh (STL, OBJ or PLY; meters, object frame), loaded at start '
        'and on a change: it gives the centre of mass, the mass and the size, and candidates '
        'until some arrive; empty = no mesh file.', invalidates=OBJECT_MODEL)
    object_density: float = parameter(
        1000.0, 'Density [kg/m^3] of the object model; its mass is object_density x the mesh '
        'volume when object_mass is 0.', bounds=(0.001, 1.0e5), invalidates=OBJECT_MODEL)
    mesh_scale: float = parameter(
        1.0, 'Factor taking the coordinates of the object_mesh file to meters: 0.001 for a '
        'mesh in millimetres. A model more than 2 m across is refused as a unit mistake.',
        bounds=(1.0e-6, 1.0e3), invalidates=OBJECT_MODEL)
    surface_tolerance: float = parameter(
        0.01, 'With an object model: largest distance [m] of a topic candidate from its '
        'surface (farther ones are dropped, counted as off_surface), and candidates whose '
        'normal points out of the surface are dropped (normal_outward); 0 = no check.',
        bounds=(0.0, 1.0))
    mesh_candidates: int = parameter(
        24, 'Candidates sampled on the object model while none arrived on a topic (antipodal '
        'pairs for two fingers, area-uniform points otherwise); 0 = none.', bounds=(0, 1024),
        validators=[mesh_candidates_within_max_candidates])
    mesh_seed: int = parameter(
        0, 'Seed of the candidate sampling on the object model (same seed, same '
        'candidates).', bounds=(0, 2 ** 31 - 1))
    max_combinations: int = parameter(
        50000, 'Largest number of candidate combinations C(candidates, fingers) a plan may '
        'search; a larger candidate set is not planned (counted as too_many_combinations).',
        bounds=(1, 10 ** 9))
    position_std: float = parameter(
        0.002, 'Noise model: standard deviation [m] of each contact position, per axis '
        '(robust metrics and bandit priors).', bounds=(0.0, 1.0), invalidates=RANKING)
    normal_std: float = parameter(
        0.05, 'Noise model: standard deviation [rad] of each contact normal along each of its '
        'tangents.', bounds=(0.0, 3.2), invalidates=RANKING)
    friction_std: float = parameter(
        0.1, 'Noise model: standard deviation of each friction coefficient (clipped at 0).',
        bounds=(0.0, 10.0), invalidates=RANKING)
    pose_translation_std: float = parameter(
        0.0, 'Noise model: standard deviation [m] of one translation of all contacts per '
        'sample, per axis.', bounds=(0.0, 1.0), invalidates=RANKING)
    pose_rotation_std: float = parameter(
        0.0, 'Noise model: standard deviation [rad] of one rotation vector of all contacts '
        'about the centre of mass per sample, per axis.', bounds=(0.0, 3.2), invalidates=RANKING)
    robust_samples: int = parameter(
        20, 'Samples of the noise model per grasp for the robust metrics and bandit priors; '
        'about 5 to 10 ms each for three fingers.', bounds=(1, 100000), invalidates=RANKING)
    robust_pool: int = parameter(
        5, 'Nominal grasps (best by epsilon) evaluated under the noise model; at most this '
        'many are published with a robust metric or the bandit.', bounds=(1, 1000),
        invalidates=RANKING)
    bandit_enabled: bool = parameter(
        False, 'Publish first the grasp a Thompson-sampling bandit chooses, and learn from '
        'outcomes on ~/grasp_outcome.', invalidates=RANKING)
    bandit_state_file: str = parameter(
        '', 'JSON file of the bandit evidence for this object, loaded at start and rewritten '
        'atomically on each outcome; empty = no persistence.', read_only=True)
    bandit_prior_strength: float = parameter(
        10.0, 'Outcomes the noise-model prior P(force closure) of a grasp is worth in the '
        'bandit (0 = uniform priors).', bounds=(0.0, 1.0e6))
    max_clock_skew: float = parameter(
        0.05, 'Largest time [s] an input stamp may be ahead of the node clock (clock offsets '
        'between machines, /clock arriving after a message stamped with it): a stamp further '
        'ahead is refused, a stored input or target that is, is never fresh, and a backward '
        'clock jump larger than this drops every stored input and withdraws the target '
        '(the stamp checks are skipped with max_input_age 0, the jump check never).',
        bounds=(0.0, 10.0))
    max_mesh_file_size: float = parameter(
        64.0, 'Largest object_mesh file [MB] (checked before the file is read; a larger one '
        'is refused, like a mesh of more than 200 000 triangles).', bounds=(0.001, 4096.0))
    force_solver: str = parameter(
        ForceSolver.AUTO.value,
        'Solver of the contact forces: auto (the compiled interior point method once '
        'its kernel is loaded, the exact Clarabel until then), interior_point (the first plan '
        'waits for the kernel, docs/core.md), clarabel, or linearized (the '
        'min_sum_squares QP over cone_edges-sided pyramids, on OSQP; an approximation). With '
        "min_normal_force or force_optimum_tolerance above 0 the exact solves are Clarabel's.",
        choices=FORCE_SOLVERS, validators=[linearized_needs_sum_squares], invalidates=FORCES)
    friction_margin: float = parameter(
        0.3, 'Plan the contact forces inside friction cones of (1 - friction_margin) x '
        'friction_coefficient (and torsional limits alike), so that a target survives less '
        'friction than planned; 0 = the exact cone. Chosen in simulation, docs/simulation.md.',
        bounds=(0.0, 0.9), invalidates=FORCES)
    min_normal_force: float = parameter(
        1.0, 'Least normal force of every contact [N] (an internal squeeze where the wrench '
        'needs less), so that no finger is left nearly unloaded; 0 = none. Above a nonzero '
        'max_normal_force every plan is force_infeasible.',
        bounds=(0.0, 1.0e6), invalidates=FORCES)
    force_optimum_tolerance: float = parameter(
        0.05, 'With force_objective min_max_force: publish the unique target, the least '
        'squared forces among those within (1 + this) x the smallest largest force, which is '
        'continuous in the wrench; 0 = the exact optimum (not unique). docs/core.md.',
        bounds=(0.0, 1.0), invalidates=FORCES)
    fingertip_stiffness: float = parameter(
        300.0, 'Stiffness [N/m] of the fingertip controller executing the targets: grasps whose '
        'targets need over half of it to hold stably go after the others (docs/simulation.md, '
        'section 9); 0 = ranked order only.', bounds=(0.0, 1.0e6))
    hand_type: str = parameter(
        'point_contacts', 'Hand model (docs/hands.md): point_contacts (any combination of '
        'fingers candidates), parallel_jaw (two pads: aperture range, normals near the closing '
        'line, a collision-free approach, TCP poses) or multi_finger (hand.fingertips tips '
        'within a span and apart); the grasps the hand cannot form are removed before the '
        'exact evaluation, counted in /diagnostics.', choices=HAND_CHOICES,
        validators=[hand_is_valid, fingers_match_hand], name='hand.type')
    hand_min_aperture: float = parameter(
        0.0, 'parallel_jaw: smallest distance [m] between the pad faces.', bounds=(0.0, 1.0),
        name='hand.min_aperture')
    hand_max_aperture: float = parameter(
        0.085, 'parallel_jaw: largest distance [m] between the pad faces (the stroke).',
        bounds=(0.001, 1.0), name='hand.max_aperture')
    hand_pad_width: float = parameter(
        0.02, 'parallel_jaw: pad extent [m] along the TCP x.', bounds=(0.001, 1.0),
        name='hand.pad_width')
    hand_pad_depth: float = parameter(
        0.04, 'parallel_jaw: pad extent [m] along the approach z; the TCP is at its middle.',
        bounds=(0.001, 1.0), name='hand.pad_depth')
    hand_pad_thickness: float = parameter(
        0.01, 'parallel_jaw: finger extent [m] along the closing line, outside the pad face.',
        bounds=(0.001, 1.0), name='hand.pad_thickness')
    hand_tcp_offset: float = parameter(
        0.06, 'parallel_jaw: palm face to TCP [m] along z (at least hand.pad_depth / 2).',
        bounds=(0.001, 1.0), name='hand.tcp_offset')
    hand_palm_width: float = parameter(
        0.06, 'parallel_jaw: palm box extent [m] along x.', bounds=(0.001, 2.0),
        name='hand.palm_width')
    hand_palm_length: float = parameter(
        0.14, 'parallel_jaw: palm box extent [m] along the closing line y.',
        bounds=(0.001, 2.0), name='hand.palm_length')
    hand_palm_height: float = parameter(
        0.08, 'parallel_jaw: palm box extent [m] along z, behind the palm face.',
        bounds=(0.001, 2.0), name='hand.palm_height')
    hand_pregrasp_distance: float = parameter(
        0.08, 'Back-off [m] of the pre-grasp pose along -z of the TCP (~/pregrasp_poses); '
        'multi_finger: along each outward normal.', bounds=(0.0, 1.0),
        name='hand.pregrasp_distance')
    hand_max_normal_angle: float = parameter(
        0.3490658503988659, 'parallel_jaw: largest angle [rad] between a contact normal and '
        'the direction its pad pushes.', bounds=(0.0, 1.5), name='hand.max_normal_angle')
    hand_closing_clearance: float = parameter(
        0.001, 'parallel_jaw: the closing pads are collision-checked up to this distance [m] '
        'short of the contacts (pad compliance).', bounds=(0.0, 0.1),
        name='hand.closing_clearance')
    hand_fingertips: int = parameter(
        3, 'multi_finger: fingertips, the contacts per grasp (fingers must equal it).',
        bounds=(2, 8), name='hand.fingertips')
    hand_max_span: float = parameter(
        0.15, 'multi_finger: largest distance [m] between two fingertips.', bounds=(0.001, 2.0),
        name='hand.max_span')
    hand_min_separation: float = parameter(
        0.02, 'multi_finger: smallest distance [m] between two fingertips.',
        bounds=(0.0, 1.0), name='hand.min_separation')
    support_plane_enabled: bool = parameter(
        False, 'A table under the object: parallel_jaw approaches through the half-space '
        'below support_plane.height along world_frame z are removed (no_free_approach).',
        name='support_plane.enabled')
    support_plane_height: float = parameter(
        0.0, 'Height [m] of the table surface along world_frame z.', bounds=(-1.0e3, 1.0e3),
        name='support_plane.height')
    object_cloud_neighbours: int = parameter(
        16, 'Points per k-nearest-neighbour PCA of the normals of ~/object_cloud.',
        bounds=(3, 200), name='object_cloud.neighbours')
    object_cloud_viewpoint: str = parameter(
        '', 'Sensor position "x, y, z" [m] in the frame of ~/object_cloud: normals face it; '
        "empty = away from the cloud's centroid (a closed, roughly convex cloud).",
        validators=[viewpoint_is_valid], name='object_cloud.viewpoint')


def _specs() -> tuple[ParameterSpec, ...]:
    hints = typing.get_type_hints(GraspPlannerParameters)
    specs = []
    for item in fields(GraspPlannerParameters):
        meta = item.metadata['parameter']
        kind = hints[item.name]
        name = meta['name'] or item.name
        if attribute_of(name) != item.name:
            raise TypeError(f'parameter {name!r} must be the field {attribute_of(name)!r}')
        spec = ParameterSpec(name, kind, item.default, meta['description'],
                             meta['read_only'], meta['bounds'], meta['choices'],
                             meta['validators'], meta['invalidates'])
        error = spec.check(spec.default)
        if error:
            raise TypeError(f'bad default in the parameter table: {error}')
        specs.append(spec)
    return tuple(specs)


#: The parameter table, in declaration order.
PARAMETERS: tuple[ParameterSpec, ...] = _specs()
#: The table by name.
SPECS: Mapping[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}
#: Parameter names in declaration order.
PARAMETER_NAMES: tuple[str, ...] = tuple(SPECS)


def parameters_invalidating(cache: str) -> tuple[str, ...]:
    """Return the names of the parameters whose change invalidates ``cache``, in table order."""
    if cache not in CACHES:
        raise ValueError(f'cache must be one of {", ".join(CACHES)}, got {cache!r}')
    return tuple(spec.name for spec in PARAMETERS if spec.invalidates == cache)


def validate(params: GraspPlannerParameters) -> str:
    """Return the first error of a snapshot (types, ranges, choices, then rules), or ''."""
    for spec in PARAMETERS:
        error = spec.check(getattr(params, spec.attribute))
        if error:
            return error
    for spec in PARAMETERS:
        for validator in spec.validators:
            error = validator(params)
            if error:
                return error
    return ''


def _coerce(values: Mapping[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(values) - set(SPECS))
    if unknown:
        raise InvalidParameterError(f'{unknown[0]}: not a grasp_planner parameter')
    result = {}
    for name, value in values.items():
        error = SPECS[name].check(value)
        if error:
            raise InvalidParameterError(error)
        # An int is an acceptable double; store it as one so the snapshot is typed.
        result[attribute_of(name)] = float(value) if SPECS[name].value_type is float else value
    return result


def updated(params: GraspPlannerParameters,
            changes: Mapping[str, Any]) -> GraspPlannerParameters:
    """
    Return a validated snapshot with some values changed.

    Raises
    ------
    InvalidParameterError
        naming the parameter, for an unknown name, a wrong type, a value out of range or not a
        choice, or a broken cross-field rule.

    """
    candidate = replace(params, **_coerce(changes))
    error = validate(candidate)
    if error:
        raise InvalidParameterError(error)
    return candidate


def from_values(values: Mapping[str, Any]) -> GraspPlannerParameters:
    """
    Return a validated snapshot of the defaults overridden by ``values``.

    Raises
    ------
    InvalidParameterError
        as :func:`updated`.

    """
    return updated(GraspPlannerParameters(), values)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Print the parameter table as Markdown or as a default YAML params file."""
    parser = argparse.ArgumentParser(prog='python -m grasp_planner.planning.parameters',
                                     description=main.__doc__)
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--markdown', action='store_true', help='the docs/node.md table')
    group.add_argument('--yaml', action='store_true', help='config/grasp_planner.yaml')
    args = parser.parse_args(argv)
    from grasp_planner.planning.parameter_views import default_yaml, markdown_table
    sys.stdout.write(markdown_table() if args.markdown else default_yaml())
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""The parameter table: validation, descriptors, generated docs and config files."""

from dataclasses import fields, FrozenInstanceError
import math
import pathlib
import subprocess
import sys

from grasp_planner.planning import parameter_views
from grasp_planner.planning.parameters import (
    from_values,
    GraspPlannerParameters,
    InvalidParameterError,
    PARAMETER_NAMES,
    PARAMETERS,
    updated,
    validate,
)
import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'

#: The parameters the node's interface names (docs/node.md), in that order.
DESIGN_PARAMETERS = (
    'world_frame', 'object_frame', 'fingers', 'contact_model', 'friction_coefficient',
    'torsional_friction', 'cone_edges', 'torque_scale', 'quality_metric', 'force_objective',
    'max_normal_force', 'object_mass', 'max_candidates', 'max_grasps', 'cloud_normals_inward',
    'sync_slop',
    'max_input_age', 'planning_timeout', 'object_mesh')
#: The object model and bounded-work parameters (issues 4 and 7), after those.
MODEL_PARAMETERS = ('object_density', 'mesh_scale', 'surface_tolerance', 'mesh_candidates',
                    'mesh_seed', 'max_combinations')
#: The noise model, robust evaluation and bandit parameters (docs/robust.md), after those.
ROBUST_PARAMETERS = (
    'position_std', 'normal_std', 'friction_std', 'pose_translation_std', 'pose_rotation_std',
    'robust_samples', 'robust_pool', 'bandit_enabled', 'bandit_state_file',
    'bandit_prior_strength')
#: Clock and file size limits (issue 14), after those.
SAFETY_PARAMETERS = ('max_clock_skew', 'max_mesh_file_size')
#: The force solver choice (issue 19), after those.
SOLVER_PARAMETERS = ('force_solver',)
#: The force targets that survive execution (issue 16), after those.
TARGET_PARAMETERS = ('friction_margin', 'min_normal_force', 'force_optimum_tolerance',
                     'fingertip_stiffness')
#: The hand model, the table and the raw cloud (issue 17, docs/hands.md), after those.
HAND_PARAMETERS = (
    'hand.type', 'hand.min_aperture', 'hand.max_aperture', 'hand.pad_width', 'hand.pad_depth',
    'hand.pad_thickness', 'hand.tcp_offset', 'hand.palm_width', 'hand.palm_length',
    'hand.palm_height', 'hand.pregrasp_distance', 'hand.max_normal_angle',
    'hand.closing_clearance', 'hand.fingertips', 'hand.max_span', 'hand.min_separation',
    'support_plane.enabled', 'support_plane.height', 'object_cloud.neighbours',
    'object_cloud.viewpoint')
ALL_PARAMETERS = (DESIGN_PARAMETERS + MODEL_PARAMETERS + ROBUST_PARAMETERS + SAFETY_PARAMETERS
                  + SOLVER_PARAMETERS + TARGET_PARAMETERS + HAND_PARAMETERS)


def load_section(path):
    with open(path) as stream:
        document = yaml.safe_load(stream)
    assert list(document) == ['grasp_planner']
    return document['grasp_planner']['ros__parameters']


def test_the_table_declares_exactly_the_design_parameters():
    assert PARAMETER_NAMES == ALL_PARAMETERS
    # A namespaced parameter's snapshot attribute is its name with '.' as '_'.
    assert tuple(f.name for f in fields(GraspPlannerParameters)) == tuple(
        name.replace('.', '_') for name in ALL_PARAMETERS)


def test_defaults_of_the_issue():
    params = GraspPlannerParameters()
    assert validate(params) == ''
    assert (params.world_frame, params.object_frame, params.fingers) == ('world', 'object', 3)
    assert (params.contact_model, params.friction_coefficient) == ('hard_finger', 0.5)
    assert (params.cone_edges, params.torque_scale, params.quality_metric) == (8, 0.0,
                                                                               'epsilon')
    assert (params.force_objective, params.max_normal_force) == ('min_max_force', 0.0)
    assert (params.object_mass, params.max_grasps, params.sync_slop) == (0.0, 10, 0.1)
    assert (params.max_input_age, params.planning_timeout, params.object_mesh) == (1.0, 1.0,
                                                                                   '')
    # Issue 4: object_mass 0 = from the object model (density 1000 kg/m^3); 24 candidates.
    assert (params.object_density, params.mesh_candidates, params.mesh_seed) == (1000.0, 24, 0)
    assert params.max_combinations == 50000


def test_every_row_is_documented_and_typed():
    for spec in PARAMETERS:
        assert spec.description.endswith('.'), spec.name
        assert isinstance(spec.default, spec.value_type), spec.name
        if spec.value_type in (int, float):
            assert spec.bounds is not None, spec.name
        assert spec.check(spec.default) == ''


def test_snapshot_is_frozen():
    params = GraspPlannerParameters()
    with pytest.raises(FrozenInstanceError):
        params.fingers = 4


@pytest.mark.parametrize('changes, match', [
    ({'contact_model': 'sticky'}, r'^contact_model: must be one of frictionless, '),
    ({'quality_metric': 'ferrari_canny'}, r'^quality_metric: must be one of epsilon, volume'),
    ({'force_objective': 'min_force'}, r'^force_objective: must be one of'),
    ({'friction_coefficient': -0.1}, r'^friction_coefficient: must be in \[0, 10\]'),
    ({'fingers': 9}, r'^fingers: must be in \[1, 8\]'),
    ({'cone_edges': 2}, r'^cone_edges: must be in \[3, 64\]'),
    ({'planning_timeout': 0.0}, r'^planning_timeout: must be in'),
    ({'object_mass': math.nan}, r'^object_mass: must be finite'),
    ({'fingers': 3.0}, r'^fingers: expected int'),
    ({'fingers': True}, r'^fingers: expected int'),
    ({'object_mesh': 3}, r'^object_mesh: expected str'),
    ({'world_frame': ''}, r'^world_frame: must not be empty'),
    ({'object_frame': '/object'}, r'^object_frame: .* not a valid frame id'),
    ({'colour': 'red'}, r'^colour: not a grasp_planner parameter'),
    ({'object_frame': 'world'}, r'^object_frame: must differ from world_frame'),
    ({'contact_model': 'soft_finger'}, r'^contact_model: soft_finger needs torsional_friction'),
    ({'fingers': 5, 'max_candidates': 4}, r'^fingers: 5 fingers cannot be chosen'),
    ({'sync_slop': 2.0}, r'^sync_slop: 2 s exceeds max_input_age 1 s'),
    ({'mesh_candidates': 65}, r'^mesh_candidates: 65 exceeds max_candidates 64'),
    ({'object_density': 0.0}, r'^object_density: must be in \[0.001, 100000\]'),
    ({'max_combinations': 0}, r'^max_combinations: must be in \[1, 1000000000\]'),
])
def test_invalid_values_are_refused_with_a_reason_naming_the_parameter(changes, match):
    with pytest.raises(InvalidParameterError, match=match):
        from_values(changes)


def test_cross_field_rules_pass_when_the_values_agree():
    params = from_values({'contact_model': 'soft_finger', 'torsional_friction': 0.01,
                          'sync_slop': 2.0, 'max_input_age': 0.0})
    assert params.contact_model == 'soft_finger'
    # max_input_age 0 disables the age check, and with it the sync_slop rule.
    assert params.sync_slop == 2.0
    with pytest.raises(InvalidParameterError, match='soft_finger'):
        updated(params, {'torsional_friction': 0.0})


def test_an_int_is_accepted_for_a_double_and_stored_as_float():
    params = from_values({'object_mass': 2})
    assert isinstance(params.object_mass, float) and params.object_mass == 2.0


def test_updated_keeps_the_other_values_and_the_original():
    base = from_values({'fingers': 4})
    changed = updated(base, {'friction_coefficient': 0.8})
    assert (changed.fingers, changed.friction_coefficient) == (4, 0.8)
    assert base.friction_coefficient == 0.5


def test_descriptors_carry_ranges_read_only_and_constraints():
    table = parameter_views.descriptors()
    assert list(table) == list(ALL_PARAMETERS)
    fingers = table['fingers']
    assert fingers.integer_range[0].from_value == 1
    assert fingers.integer_range[0].to_value == 8
    friction = table['friction_coefficient']
    assert friction.floating_point_range[0].from_value == 0.0
    assert friction.description.startswith('Coulomb friction coefficient')
    assert table['world_frame'].read_only and table['object_frame'].read_only
    assert not table['friction_coefficient'].read_only
    assert 'one of: epsilon, volume' in table['quality_metric'].additional_constraints
    assert 'with 0 it is a hard finger' in table[
        'contact_model'].additional_constraints


def test_docs_hold_the_generated_table():
    assert parameter_views.markdown_table() in (ROOT / 'docs' / 'node.md').read_text()


def test_command_line_prints_the_markdown_and_the_yaml():
    env_path = str(ROOT)
    for flag, expected in (('--markdown', parameter_views.markdown_table()),
                           ('--yaml', parameter_views.default_yaml())):
        output = subprocess.run([sys.executable, '-m', 'grasp_planner.planning.parameters', flag],
                                check=True, capture_output=True, text=True, cwd=env_path,
                                env={'PYTHONPATH': env_path}).stdout
        assert output == expected


def test_default_config_is_the_generated_yaml():
    assert (CONFIG / 'grasp_planner.yaml').read_text() == parameter_views.default_yaml()


def test_default_config_keys_and_values_equal_the_table():
    section = load_section(CONFIG / 'grasp_planner.yaml')
    assert list(section) == list(ALL_PARAMETERS)
    assert section == {spec.name: spec.default for spec in PARAMETERS}


@pytest.mark.parametrize('name', ['parallel_jaw.yaml', 'three_finger_hand.yaml'])
def test_presets_are_valid_and_use_only_declared_keys(name):
    section = load_section(CONFIG / name)
    assert set(section) <= set(DESIGN_PARAMETERS)
    params = from_values(section)
    if name == 'parallel_jaw.yaml':
        assert (params.fingers, params.contact_model) == (2, 'soft_finger')
        assert params.torsional_friction > 0.0
    else:
        assert params.fingers in (3, 4) and params.contact_model == 'hard_finger'


def test_the_module_imports_no_ros_package():
    code = ('import sys, grasp_planner.planning.parameters, grasp_planner.planning.planner; '
            'bad = [m for m in sys.modules if m.startswith(("rclpy", "rcl_interfaces")) '
            'or m.endswith("_msgs") or m.startswith("msg_adapters")]; '
            'print(bad); sys.exit(1 if bad else 0)')
    subprocess.run([sys.executable, '-c', code], check=True, cwd=str(ROOT),
                   env={'PYTHONPATH': str(ROOT)})

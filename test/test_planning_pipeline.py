"""
The one planning pipeline and the one parameter table its callers derive from.

The planner's cache keys come from the table's ``invalidates`` tags, the dataset's labelling
options from its rows, and the planner, the dataset and the demo sample and rank through
grasp_planner.planning.pipeline.
"""

from pathlib import Path

from grasp_planner.core import InvalidInputError, load_demo_object, rank_grasps
from grasp_planner.core.metrics import METRICS
from grasp_planner.core.robust import grasp_seed, robust_quality, Uncertainty
from grasp_planner.planning import pipeline
from grasp_planner.planning.inputs import MODEL_PARAMETERS
from grasp_planner.planning.parameters import (
    CACHES,
    from_values,
    PARAMETERS,
    parameters_invalidating,
    SPECS,
)
from grasp_planner.planning.planner import PlanStatus
from grasp_planner.planning.ranking_cache import FORCE_PARAMETERS, RANKING_PARAMETERS
from grasp_planner.tools import dataset, dataset_labels, demo
import numpy as np
import pytest
from test_planner import NOW, planner_with, ring

#: The caches' parameters as planner.py typed them by hand before they came from the table.
RANKING = {'fingers', 'contact_model', 'friction_coefficient', 'torsional_friction',
           'cone_edges', 'torque_scale', 'quality_metric', 'max_grasps', 'position_std',
           'normal_std', 'friction_std', 'pose_translation_std', 'pose_rotation_std',
           'robust_samples', 'robust_pool', 'bandit_enabled'}
FORCES = {'force_objective', 'max_normal_force', 'force_solver',
          # the force targets of issue 16, added with their rows
          'friction_margin', 'min_normal_force', 'force_optimum_tolerance'}
MODEL = {'object_mesh', 'object_density', 'object_mass', 'mesh_scale'}


def test_the_cache_keys_are_the_tagged_rows_of_the_table():
    assert set(RANKING_PARAMETERS) == RANKING == set(parameters_invalidating('ranking'))
    assert set(FORCE_PARAMETERS) == FORCES == set(parameters_invalidating('forces'))
    assert set(MODEL_PARAMETERS) == MODEL == set(parameters_invalidating('object_model'))
    assert all(spec.invalidates in CACHES + ('',) for spec in PARAMETERS)
    with pytest.raises(ValueError, match='cache must be one of'):
        parameters_invalidating('rankings')


@pytest.mark.parametrize('change', [
    {'fingers': 4}, {'friction_coefficient': 0.8}, {'cone_edges': 6}, {'torque_scale': 2.0},
    {'quality_metric': 'volume'}, {'max_grasps': 3}, {'robust_samples': 5},
    {'normal_std': 0.1}, {'quality_metric': 'p_force_closure', 'robust_pool': 3},
])
def test_a_change_of_a_ranking_parameter_ranks_anew(change):
    planner = planner_with(ring(5))
    first = planner.plan(NOW)
    planner.set_parameters(from_values(change))
    second = planner.plan(NOW)
    assert first.status is second.status is PlanStatus.PLANNED and second.grasps
    assert second.grasps[0].ranked is not first.grasps[0].ranked


@pytest.mark.parametrize('change', [
    {'planning_timeout': 2.0}, {'max_input_age': 2.0}, {'object_mass': 2.0},
    {'force_objective': 'min_sum_squares'}, {'max_normal_force': 100.0},
    {'max_combinations': 1000}, {'mesh_candidates': 10}, {'sync_slop': 0.05},
])
def test_a_change_of_another_parameter_keeps_the_ranking(change):
    # The publishing order of fingertip_stiffness depends on the forces: ranked order only.
    planner = planner_with(ring(5), fingertip_stiffness=0.0)
    first = planner.plan(NOW)
    planner.set_parameters(from_values({**change, 'fingertip_stiffness': 0.0}))
    second = planner.plan(NOW)
    assert second.status is PlanStatus.PLANNED
    assert [g.ranked for g in second.grasps] == [g.ranked for g in first.grasps]


def test_the_labelling_defaults_are_the_node_defaults():
    params = dataset.LabelParameters()
    args = dataset.build_parser().parse_args(['meshes', '--out', 'db'])
    for name, node_name in dataset.NODE_PARAMETERS.items():
        expected = dataset_labels.OWN_DEFAULTS.get(name, SPECS[node_name].default)
        assert getattr(args, name) == expected, name
        if name != 'torsional_friction':  # 0 for hard fingers (three by default)
            assert getattr(params, name) == expected, name
    assert dataset.LabelParameters(fingers=2).torsional_friction == 0.005
    assert params.friction_std == SPECS['friction_std'].default == 0.1


@pytest.mark.parametrize('flag, value, accepted', [
    ('--friction', '10', True), ('--friction', '10.5', False),
    ('--normal-std', '3.3', False), ('--grasps-per-object', '1001', False),
    ('--cone-edges', '65', False), ('--density', '0.0005', False),
    ('--robust-samples', '0', True), ('--candidates', '2000', True),
    ('--seed', str(2 ** 63 - 1), True), ('--torsional-friction', '0', False),
])
def test_the_labelling_ranges_are_the_node_ranges_but_where_the_dataset_differs(
        flag, value, accepted, capsys):
    parser = dataset.build_parser()
    argv = ['meshes', '--out', 'db', flag, value]
    if accepted:
        parser.parse_args(argv)
    else:
        with pytest.raises(SystemExit):
            parser.parse_args(argv)
        assert f'argument {flag}: must be' in capsys.readouterr().err


def test_every_nominal_metric_of_the_node_labels_and_no_robust_one():
    parser = dataset.build_parser()
    for metric in METRICS:
        assert parser.parse_args(['m', '--out', 'd', '--metric', metric]).metric == metric
    with pytest.raises(SystemExit):
        parser.parse_args(['m', '--out', 'd', '--metric', 'p_force_closure'])


def test_a_nominal_ranking_keeps_its_order_and_carries_the_seeded_robust_scores():
    contacts = ring(6)
    noise = Uncertainty(0.002, 0.05, 0.1)
    settings = pipeline.RankingSettings(3, 8, 'epsilon', 4,
                                        pipeline.RobustSettings(noise, 5, 4, seed=11))
    ranked = pipeline.rank_candidates(contacts, np.zeros(3), 20.0, settings)
    nominal = rank_grasps(contacts, 3, np.zeros(3), 20.0, 8, 'epsilon', 4)
    assert [g.contact_indices for g in ranked] == [tuple(g.contact_indices) for g in nominal]
    for item in ranked:
        expected = robust_quality(item.grasp, noise, 5, grasp_seed(11, item.contact_indices), 8)
        assert item.robust.p_force_closure == expected.p_force_closure
        assert item.robust.epsilon_quantile == expected.epsilon_quantile
    assert pipeline.rank_candidates(contacts[:2], np.zeros(3), 20.0, settings) == ()
    with pytest.raises(InvalidInputError, match='needs the noise model'):
        pipeline.rank_candidates(contacts, np.zeros(3), 20.0,
                                 pipeline.RankingSettings(3, 8, 'robust_epsilon', 4))


@pytest.mark.parametrize('fingers', [2, 3])
def test_the_demo_samples_the_candidates_the_planner_samples(fingers):
    model = load_demo_object()
    settings = demo.DemoSettings(None, fingers, 0.5, Path('unused'), 20, 3, 'hard_finger',
                                 0.0, 8, 5, 10.0)
    params = from_values({'fingers': fingers, 'mesh_candidates': 20, 'mesh_seed': 3})
    shown = demo.sample_candidates(model, settings)
    planned = pipeline.sample_model_candidates(model, params)
    assert len(shown) == len(planned) > 0
    for a, b in zip(shown, planned):
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.normal, b.normal)


@pytest.mark.parametrize('count, attempts', [(10, 256), (40, 400)])
def test_two_finger_sampling_tries_twenty_points_per_pair_and_at_least_256(
        monkeypatch, count, attempts):
    # The documented budget of sample_candidates for antipodal pairs: count // 2 pairs wanted,
    # at most ANTIPODAL_ATTEMPTS_PER_PAIR (20) surface points each, never fewer than 256.
    seen = []
    real = pipeline.sample_antipodal_pairs

    def spy(model, wanted, **kwargs):
        seen.append((wanted, kwargs['max_attempts']))
        return real(model, wanted, **kwargs)
    monkeypatch.setattr(pipeline, 'sample_antipodal_pairs', spy)
    model = load_demo_object()
    contacts = pipeline.sample_candidates(model, 2, count, seed=4, friction=0.5)
    assert seen == [(count // 2, attempts)]
    assert 0 < len(contacts) <= count and len(contacts) % 2 == 0
    for first, second in zip(contacts[::2], contacts[1::2]):
        assert float(np.dot(first.normal, second.normal)) < 0.0

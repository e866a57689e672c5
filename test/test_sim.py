"""
Tests of grasp_planner.sim: grasps executed in MuJoCo, and grasp_planner_simulate.

Grasps whose outcome is known by hand: fingertips on the equator of a sphere carry the weight
by friction alone, so whether they hold is Coulomb's law (the tangential load per finger over
its normal force against mu); the targets are written down here, not planned.
"""

import json
import math
import os
from pathlib import Path
import subprocess
import sys
import textwrap

from grasp_planner.core import Contact, ForceOptimizer, Grasp, InvalidInputError
from grasp_planner.sim import (
    build_scene,
    disturbance_test,
    gravity_test,
    Outcome,
    SceneRunner,
    simulate_grasp,
    SimulationSettings,
    STANDARD_GRAVITY,
)
from grasp_planner.sim.object_set import (
    collision_parts,
    diagnose,
    EXACT_OPTIMUM,
    hull_depth,
    HULL_TOLERANCE,
    object_set,
    plan_object,
    RANKED_ONLY,
    run_object,
)
from grasp_planner.sim.plan import internal_squeeze, primitive_model, squeezed
from grasp_planner.sim.tool import main as simulate_main
import numpy as np
import pytest

# Offscreen rendering for the tool's frames (read when MuJoCo is first imported).
os.environ.setdefault('MUJOCO_GL', 'egl')
REPO = Path(__file__).resolve().parent.parent
BAGS = REPO / 'test' / 'bags'
SPHERE_RADIUS = 0.04


@pytest.fixture(scope='module')
def sphere():
    """Return a 4 cm sphere of water, 0.27 kg, centred on its centre of mass."""
    return primitive_model(f'sphere:{SPHERE_RADIUS}')


def equator_tripod(friction=0.5):
    """Three contacts 120 degrees apart on the sphere's equator, normals to the centre."""
    contacts = []
    for angle in 2.0 * np.pi * np.arange(3) / 3.0 + 0.3:
        outward = np.array([np.cos(angle), np.sin(angle), 0.0])
        contacts.append(Contact(SPHERE_RADIUS * outward, -outward, friction))
    return Grasp(contacts)


def equator_targets(grasp, mass, ratio):
    """Each finger lifts a third of the weight with tangential/normal = ratio."""
    lift = mass * STANDARD_GRAVITY / 3.0
    return np.array([(lift / ratio) * c.normal + [0.0, 0.0, lift] for c in grasp.contacts])


def test_sim_is_not_imported_by_the_core_or_the_node():
    script = textwrap.dedent("""
        import json, sys
        import grasp_planner.core, grasp_planner.planning.planner, grasp_planner.ros.node
        print(json.dumps(sorted(sys.modules)))
    """)
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            timeout=120, cwd=REPO, check=False)
    assert result.returncode == 0, result.stderr
    loaded = json.loads(result.stdout.splitlines()[-1])
    assert 'grasp_planner.core' in loaded and 'grasp_planner.ros.node' in loaded
    assert [name for name in loaded
            if name.startswith('grasp_planner.sim') or name.split('.')[0] == 'mujoco'] == []
    for path in [*(REPO / 'grasp_planner' / 'core').glob('*.py'),
                 REPO / 'grasp_planner' / 'ros' / 'node.py',
                 REPO / 'grasp_planner' / 'planning' / 'planner.py']:
        text = path.read_text(encoding='utf-8')
        assert 'grasp_planner.sim' not in text and 'import mujoco' not in text, path


def test_fingertips_touch_the_object_at_the_start(sphere):
    grasp = equator_tripod()
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    scene = build_scene(sphere, grasp, equator_targets(grasp, sphere.mass, 0.3), rotation,
                        [0.5, 0.1, 0.2])
    runner = SceneRunner(scene)
    runner.reset()
    import mujoco
    model, data = runner.model, runner.data
    sphere_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, 'object_geom')
    segment = np.zeros(6)
    for index in range(3):
        tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f'tip{index}')
        gap = mujoco.mj_geomDistance(model, data, tip, sphere_geom, 0.01, segment)
        # The icosphere's facets lie inside the sphere by at most 0.2 mm; no penetration.
        assert 0.0 <= gap < 2e-4
    body = mujoco.mj_name2id(runner.model, mujoco.mjtObj.mjOBJ_BODY, 'object')
    np.testing.assert_allclose(runner.data.xipos[body], [0.5, 0.1, 0.2], atol=1e-9)
    np.testing.assert_allclose(runner.model.body_mass[body], sphere.mass)


def test_known_good_grasp_holds_and_its_contacts_carry_the_weight(sphere):
    grasp = equator_tripod()
    targets = equator_targets(grasp, sphere.mass, 0.3)
    result = simulate_grasp(sphere, grasp, targets)
    assert result.outcome is Outcome.HELD
    assert result.max_drift < 0.002 and result.max_tilt < math.radians(2.0)
    assert result.in_contact[-1].all()
    # What MuJoCo's contacts apply is what was commanded, and it holds the weight.
    np.testing.assert_allclose(result.final_forces.sum(axis=0),
                               [0.0, 0.0, sphere.mass * STANDARD_GRAVITY], atol=0.03)
    np.testing.assert_allclose(result.final_forces, targets, atol=0.1)
    assert np.all(result.mean_slip_speed < 0.002)


@pytest.mark.parametrize('scale', [0.0, 0.5])
def test_zero_and_halved_feed_forward_fail(sphere, scale):
    grasp = equator_tripod()
    targets = scale * equator_targets(grasp, sphere.mass, 0.3)
    result = simulate_grasp(sphere, grasp, targets, settings=SimulationSettings(duration=0.5))
    assert result.outcome is not Outcome.HELD
    assert result.failure_time is not None
    assert result.max_drift > 0.002


@pytest.mark.parametrize('ratio,holds', [(0.4, True), (0.6, False)])
def test_friction_follows_coulomb(sphere, ratio, holds):
    # Simulated mu 0.5: a finger whose tangential load is 0.4 of its normal force sticks, one
    # at 0.6 slides.
    grasp = equator_tripod()
    result = simulate_grasp(sphere, grasp, equator_targets(grasp, sphere.mass, ratio),
                            settings=SimulationSettings(duration=0.6))
    assert result.held is holds


def test_less_simulated_friction_than_planned_drops_the_grasp(sphere):
    grasp = equator_tripod()
    targets = equator_targets(grasp, sphere.mass, 0.42)
    assert simulate_grasp(sphere, grasp, targets,
                          settings=SimulationSettings(duration=0.6)).held
    slippery = SimulationSettings(duration=0.6, friction_scale=0.8)
    assert not simulate_grasp(sphere, grasp, targets, settings=slippery).held


def test_planned_targets_with_a_friction_margin_hold(sphere):
    # The planner's exact min-max targets for mu 0.3, executed with mu 0.5.
    grasp = equator_tripod()
    planning = Grasp([Contact(c.position, c.normal, 0.3) for c in grasp.contacts])
    solution = ForceOptimizer(planning, solver='clarabel').solve(
        [0.0, 0.0, sphere.mass * STANDARD_GRAVITY, 0.0, 0.0, 0.0])
    assert solution.ok
    assert simulate_grasp(sphere, grasp, solution.world_forces).held


def test_gravity_along_six_axes(sphere):
    grasp = equator_tripod()
    runner = SceneRunner(build_scene(sphere, grasp, equator_targets(grasp, sphere.mass, 0.3),
                                     settings=SimulationSettings(duration=0.4)))
    results = gravity_test(runner)
    assert list(results) == ['+x', '-x', '+y', '-y', '+z', '-z']
    assert results['-z'].held
    # Upside down the fingers' lift adds to the weight: twice what friction can carry.
    assert not results['+z'].held


def test_disturbance_margin_grows_with_the_squeeze(sphere):
    grasp = equator_tripod()
    margins = []
    for ratio in (0.3, 0.15):
        runner = SceneRunner(build_scene(sphere, grasp,
                                         equator_targets(grasp, sphere.mass, ratio)))
        margins.append(disturbance_test(runner, rate=20.0, max_magnitude=6.0,
                                        settle_time=0.05))
    assert len(margins[0].labels) == 12
    assert 0.0 < margins[0].margin < margins[1].margin
    dropped = SceneRunner(build_scene(sphere, grasp, np.zeros((3, 3)),
                                      settings=SimulationSettings(duration=0.3)))
    assert disturbance_test(dropped, rate=20.0, max_magnitude=6.0).margin == 0.0


def test_squeeze_applies_no_wrench_and_lifts_the_normal_forces(sphere):
    grasp = equator_tripod()
    squeeze = internal_squeeze(grasp)
    np.testing.assert_allclose(squeeze.sum(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(grasp.lever_arms, squeeze).sum(axis=0), 0.0,
                               atol=1e-12)
    forces = equator_targets(grasp, sphere.mass, 0.45)
    lifted = squeezed(grasp, forces, 5.0)
    normal = np.einsum('ij,ij->i', lifted, grasp.normals)
    assert normal.min() == pytest.approx(5.0)
    np.testing.assert_allclose(lifted.sum(axis=0), forces.sum(axis=0), atol=1e-12)


def test_bad_targets_are_rejected(sphere):
    grasp = equator_tripod()
    with pytest.raises(InvalidInputError, match='target_wrenches'):
        build_scene(sphere, grasp, np.zeros((2, 3)))
    with pytest.raises(InvalidInputError, match='finite'):
        build_scene(sphere, grasp, np.full((3, 3), np.nan))
    with pytest.raises(InvalidInputError, match='stiffness'):
        SimulationSettings(stiffness=-1.0)


def test_simulate_tool_on_a_recorded_bag(tmp_path, capsys):
    out = tmp_path / 'new' / 'figures'
    status = simulate_main([
        '--bag', str(BAGS / 'golden' / 'scenario'), '--pose-bag', str(BAGS / 'scenario_mcap'),
        '--primitive', 'cylinder:0.04,0.1', '--cycle', '5', '--out', str(out), '--no-render'])
    printed = capsys.readouterr().out
    assert status == 0, printed
    assert 'cycle 5/7' in printed
    # The fifth cycle's targets hold up 0.2 kg (the fixture's external wrench of -2 N).
    assert 'mass 0.204 kg' in printed
    assert any(word in printed for word in ('held', 'slipped', 'dropped'))
    assert (out / 'grasp_1_history.png').is_file()


def test_simulate_tool_explains_a_bag_without_a_shape(tmp_path, capsys):
    status = simulate_main(['--bag', str(BAGS / 'golden' / 'scenario'), '--out',
                            str(tmp_path)])
    assert status == 2
    assert '--bag needs the shape of the object' in capsys.readouterr().err


def test_simulate_tool_on_a_mesh(tmp_path, capsys):
    import trimesh
    mesh_path = tmp_path / 'box.stl'
    trimesh.creation.box(extents=[0.05, 0.06, 0.08]).export(mesh_path)
    out = tmp_path / 'out'
    status = simulate_main(['--mesh', str(mesh_path), '--candidates', '16', '--max-grasps', '1',
                            '--duration', '0.3', '--out', str(out)])
    printed = capsys.readouterr().out
    assert status == 0, printed
    assert 'rank 1' in printed
    assert (out / 'grasp_1_history.png').is_file()
    # Frames are rendered when MuJoCo has an OpenGL backend; otherwise the tool says why not.
    rendered = (out / 'grasp_1_start.png').is_file() and (out / 'grasp_1_end.png').is_file()
    assert rendered or 'no rendered frames' in printed


def test_an_unstable_simulation_is_reported_as_dropped(sphere):
    grasp = equator_tripod()
    targets = 1e9 * equator_targets(grasp, sphere.mass, 0.3)
    result = simulate_grasp(sphere, grasp, targets, settings=SimulationSettings(duration=0.2))
    assert result.unstable
    assert result.outcome is Outcome.DROPPED
    assert not result.held and result.failure_time is not None
    assert np.all(np.isfinite(result.final_forces)) and np.all(np.isfinite(result.mean_slip_speed))


@pytest.mark.parametrize('name', ['cylinder:0.02,0.15', 'box:0.05,0.05,0.15'])
def test_the_default_targets_hold_where_the_exact_optimum_drops(name):
    # Two objects of the untuned set (docs/simulation.md, section 9), planned as the node
    # plans with its default targets, the best grasp by quality (fingertip_stiffness 0): its
    # targets hold for 2 s with the planned friction and with 0.8 x it; the plain exact
    # optimum of the same grasp does not.
    model = object_set()[name]()
    default = plan_object(name, model, RANKED_ONLY)
    exact = plan_object(name, model, EXACT_OPTIMUM)
    assert default.grasps > 0 and default.forces is not None
    np.testing.assert_array_equal(default.grasp.positions, exact.grasp.positions)
    assert default.max_force > exact.max_force
    for scale in (1.0, 0.8):
        run = run_object(default, scale)
        assert run.held, (scale, run)
    assert not run_object(exact, 1.0).held


def test_the_grasp_stable_in_compliant_fingertips_holds_where_the_best_ranked_turns():
    # hull:0 of section 9: the best grasp by quality needs a fingertip stiffness close to the
    # simulated controller's 300 N/m (its squeeze turns the object); the node's default
    # publishes first a grasp that needs at most half of it, and that one holds.
    model = object_set()['hull:0']()
    ranked = plan_object('hull:0', model, RANKED_ONLY)
    default = plan_object('hull:0', model)
    assert default.rank > 0 and ranked.rank == 0
    assert default.stiffness <= 0.5 * SimulationSettings().stiffness < ranked.stiffness
    assert not run_object(ranked, 1.0).held
    for scale in (1.0, 0.8):
        assert run_object(default, scale).held, scale


def test_the_diagnosis_separates_friction_creep_from_the_controller_stiffness():
    # hull:0's best grasp by quality tilts 4 deg in 2 s: without MuJoCo's friction creep
    # (noslip) it holds, and so it does with twice the controller stiffness (K* 292 N/m is
    # close to 300); its targets use 70 % of the planned cones (the friction margin 0.3).
    planned = plan_object('hull:0', object_set()['hull:0'](), RANKED_ONLY)
    found = diagnose(planned, 1.0)
    assert found.no_creep.held and found.stiffer.held
    assert found.cone_use == pytest.approx(0.7, abs=1e-3)
    assert found.stiffness == pytest.approx(planned.stiffness)
    assert found.weight_ratio > 2.0


def test_contacts_in_a_cavity_are_off_the_hull_and_on_the_convex_pieces():
    # MuJoCo collides the torus as its convex hull: a point of the hole is deep inside it.
    torus = object_set()['torus']()
    outer = np.array([[0.055, 0.0, 0.0]])
    hole = np.array([[0.025, 0.0, 0.0]])
    assert hull_depth(torus, outer) <= HULL_TOLERANCE
    assert hull_depth(torus, hole) > 0.01
    # Simulated as its convex pieces, the hole's surface is the simulated surface.
    parts = collision_parts('torus')
    assert hull_depth(torus, hole, parts) <= HULL_TOLERANCE
    middle = np.pi / 48.0   # the middle of a sector (its end faces are shared with the next)
    tube = np.array([[0.04 * np.cos(middle), 0.04 * np.sin(middle), 0.0]])
    assert hull_depth(torus, tube, parts) > HULL_TOLERANCE   # the centre line of the tube


def test_a_grasp_in_the_mug_cavity_holds_on_its_convex_pieces():
    # The best grasp of the mug has a contact on the inner wall: on the hull alone the
    # fingertip starts inside the simulated object, on the convex pieces the grasp holds.
    model = object_set()['mug']()
    planned = plan_object('mug', model)
    assert planned.parts is not None and planned.off_hull <= HULL_TOLERANCE
    assert hull_depth(model, planned.grasp.positions) > 0.004
    assert run_object(planned, 1.0).held


def _load_script(name):
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, REPO / 'scripts' / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_an_object_set_study_variant_takes_each_parameter_as_its_type():
    # An integer parameter (max_grasps, mesh_candidates) was parsed as a float, which the
    # parameter table refuses: such a variant could not be measured at all.
    study = _load_script('object_set_study')
    label, values = study._variant('pool=max_grasps:30,friction_margin:0.4,force_solver:clarabel')
    assert label == 'pool'
    assert values == {'max_grasps': 30, 'friction_margin': 0.4, 'force_solver': 'clarabel'}
    assert type(values['max_grasps']) is int and type(values['friction_margin']) is float
    plan_object('sphere:0.03', primitive_model('sphere:0.03'), values)   # accepted by the planner

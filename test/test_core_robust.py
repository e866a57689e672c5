"""Tests of grasp quality under uncertainty (grasp_planner.core.robust)."""

from dataclasses import dataclass
import functools
import math

from grasp_factories import antipodal_pair, planar_pair, tripod
from grasp_planner.core import _fast_hull, _robust_sample
from grasp_planner.core import Contact, ContactModel, Grasp, InvalidInputError
from grasp_planner.core._perturb import (hard_finger_sample_wrenches, perturbed_arrays,
                                         rotation_matrices, sample_grasp)
from grasp_planner.core.quality import evaluate_grasp, GraspQuality
from grasp_planner.core.robust import (
    grasp_seed,
    perturbed_grasps,
    robust_quality,
    robust_rerank,
    Uncertainty,
    wilson_interval,
)
from grasp_planner.core.search import rank_grasps
from grasp_planner.core.wrench import primitive_wrenches
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

FIELDS = ('position_std', 'normal_std', 'friction_std', 'pose_translation_std',
          'pose_rotation_std')


def loop_robust(grasp, uncertainty, samples, seed, cone_edges=8):
    """
    Compute the reference: perturb one sample and contact at a time, evaluate with the core.

    Draw order as documented in grasp_planner.core.robust: position (S, k, d), normal
    (S, k, d - 1), friction (S, k), rotation (S, 3) or (S, 1), translation (S, d), all
    standard normal, scaled by their standard deviations. The rotation uses scipy, the tangent
    is left to Contact's own projection: an implementation independent of robust.py's.
    """
    rng = np.random.default_rng(seed)
    k, d = grasp.num_contacts, grasp.dim
    position = rng.standard_normal((samples, k, d)) * uncertainty.position_std
    normal = rng.standard_normal((samples, k, d - 1)) * uncertainty.normal_std
    friction = rng.standard_normal((samples, k)) * uncertainty.friction_std
    rotation = rng.standard_normal((samples, 3 if d == 3 else 1)) * uncertainty.pose_rotation_std
    translation = rng.standard_normal((samples, d)) * uncertainty.pose_translation_std
    center = grasp.center_of_mass
    closure, epsilons = [], []
    for s in range(samples):
        if d == 3:
            pose = Rotation.from_rotvec(rotation[s]).as_matrix()
        else:
            angle = rotation[s, 0]
            pose = np.array([[math.cos(angle), -math.sin(angle)],
                             [math.sin(angle), math.cos(angle)]])
        contacts = []
        for i, nominal in enumerate(grasp.contacts):
            if d == 3:
                t1 = nominal.tangent
                t2 = np.cross(nominal.normal, t1)
                direction = nominal.normal + normal[s, i, 0] * t1 + normal[s, i, 1] * t2
            else:
                tangent = np.array([-nominal.normal[1], nominal.normal[0]])
                direction = nominal.normal + normal[s, i, 0] * tangent
            direction = direction / np.linalg.norm(direction)
            mu = max(0.0, nominal.friction + friction[s, i])
            model = nominal.model
            if mu == 0.0 and model is ContactModel.HARD_FINGER:
                model = ContactModel.FRICTIONLESS
            point = pose @ (nominal.position + position[s, i] - center) + center + translation[s]
            contacts.append(Contact(point, pose @ direction, mu, model,
                                    nominal.torsional_friction,
                                    None if d == 2 else pose @ nominal.tangent))
        quality = evaluate_grasp(Grasp(contacts, center, grasp.torque_scale), cone_edges)
        closure.append(quality.force_closure)
        epsilons.append(quality.epsilon)
    return np.array(closure), np.array(epsilons)


def shifted_tripod(friction=0.5):
    """Make a tripod with the centre of mass off the contacts' plane, torque scale 20."""
    nominal = tripod(friction)
    return Grasp(nominal.contacts, [0.01, -0.02, 0.015], torque_scale=20.0)


@pytest.mark.parametrize('name', FIELDS)
@pytest.mark.parametrize('value', [-0.1, math.nan, math.inf, 'wide', True])
def test_uncertainty_rejects_bad_values_naming_the_field(name, value):
    with pytest.raises(InvalidInputError, match=name):
        Uncertainty(**{name: value})


def test_uncertainty_is_frozen_and_stores_floats():
    model = Uncertainty(position_std=1, normal_std=0.1)
    assert isinstance(model.position_std, float)
    with pytest.raises(AttributeError):
        model.position_std = 0.2
    assert Uncertainty().is_zero and not model.is_zero


def test_without_noise_a_robust_tripod_always_holds():
    grasp = tripod(friction=0.8)
    nominal = evaluate_grasp(grasp)
    result = robust_quality(grasp, Uncertainty(), samples=40, seed=3)
    assert result.p_force_closure == 1.0
    assert result.samples == 40
    assert result.p_interval == (pytest.approx(wilson_interval(40, 40)[0]), 1.0)
    assert np.all(result.epsilons == nominal.epsilon)
    assert result.epsilon_mean == pytest.approx(nominal.epsilon)
    assert result.epsilon_quantile == pytest.approx(nominal.epsilon)


@pytest.mark.parametrize('with_epsilon', [True, False])
def test_a_single_sample_is_a_valid_request(with_epsilon):
    # samples >= 1: one draw gives P(force closure) 0 or 1 and its Wilson interval.
    grasp = tripod(friction=0.8)
    result = robust_quality(grasp, Uncertainty(), samples=1, seed=3, with_epsilon=with_epsilon)
    assert result.samples == 1 and result.p_force_closure == 1.0
    assert result.p_interval == (pytest.approx(wilson_interval(1, 1)[0]), 1.0)
    assert len(perturbed_grasps(grasp, Uncertainty(), samples=1, seed=3)) == 1
    with pytest.raises(InvalidInputError, match='samples'):
        robust_quality(grasp, Uncertainty(), samples=0)


def test_probability_of_closure_falls_as_normal_noise_grows():
    grasp = tripod(friction=0.8)
    levels = [0.0, 0.2, 0.4, 0.8]
    p = [robust_quality(grasp, Uncertainty(normal_std=s), 50, seed=0).p_force_closure
         for s in levels]
    assert p[0] == 1.0
    # Common random numbers (the draws don't depend on the standard deviation) make the
    # estimates nearly monotone; allow a sample or two of slack.
    assert all(later <= earlier + 0.04 for earlier, later in zip(p, p[1:]))
    assert p[-1] < 0.6


def test_robust_epsilon_falls_with_position_noise_before_closure_does():
    grasp = tripod(friction=0.8)
    quiet = robust_quality(grasp, Uncertainty(position_std=0.002), 30, seed=1)
    noisy = robust_quality(grasp, Uncertainty(position_std=0.01), 30, seed=1)
    assert quiet.p_force_closure == noisy.p_force_closure == 1.0
    assert noisy.epsilon_quantile < quiet.epsilon_quantile < evaluate_grasp(grasp).epsilon


@pytest.mark.parametrize('grasp, uncertainty', [
    (shifted_tripod(0.5), Uncertainty(0.004, 0.25, 0.3, 0.005, 0.2)),
    (antipodal_pair(0.4, model='soft_finger', torsional_friction=0.01),
     Uncertainty(0.003, 0.2, 0.25, 0.004, 0.1)),
    (planar_pair(0.6, half_width=0.05, offset=0.03), Uncertainty(0.003, 0.2, 0.3, 0.004, 0.3)),
], ids=['tripod', 'soft_pair', 'planar_pair'])
def test_robust_quality_equals_an_independent_sample_loop(grasp, uncertainty):
    samples, seed = 40, 11
    closure, epsilons = loop_robust(grasp, uncertainty, samples, seed)
    result = robust_quality(grasp, uncertainty, samples, seed)
    assert 0 < closure.sum() < samples, 'the case must mix closure and non-closure samples'
    np.testing.assert_array_equal(result.force_closure, closure)
    np.testing.assert_allclose(result.epsilons, epsilons, rtol=1e-9, atol=1e-12)
    assert result.p_force_closure == closure.mean()
    assert result.epsilon_mean == pytest.approx(epsilons.mean(), rel=1e-9, abs=1e-15)
    assert result.epsilon_quantile == pytest.approx(np.quantile(epsilons, 0.1), rel=1e-9,
                                                    abs=1e-15)


def test_shortcuts_give_exactly_evaluate_grasps_answers(monkeypatch):
    grasp, uncertainty = shifted_tripod(0.5), Uncertainty(0.004, 0.3, 0.3, 0.005, 0.2)
    qualities = [evaluate_grasp(g) for g in perturbed_grasps(grasp, uncertainty, 40, 5)]
    fast = robust_quality(grasp, uncertainty, 40, 5)
    np.testing.assert_array_equal(fast.force_closure, [q.force_closure for q in qualities])
    np.testing.assert_array_equal(fast.epsilons, [q.epsilon for q in qualities])
    # With the shortcuts disabled every sample goes through evaluate_grasp itself.
    monkeypatch.setattr(_robust_sample, 'DECISIVE_MARGIN', 10.0)
    slow = robust_quality(grasp, uncertainty, 40, 5)
    np.testing.assert_array_equal(slow.force_closure, fast.force_closure)
    np.testing.assert_array_equal(slow.epsilons, fast.epsilons)


def random_hard_grasp(rng, dim, fingers):
    """Make hard fingers at random points with random inward-ish normals and frictions."""
    contacts = []
    for _ in range(fingers):
        position = rng.uniform(-0.05, 0.05, dim)
        normal = -position / np.linalg.norm(position) + 0.4 * rng.standard_normal(dim)
        contacts.append(Contact(position, normal, rng.uniform(0.1, 0.9)))
    return Grasp(contacts, center_of_mass=rng.uniform(-0.005, 0.005, dim),
                 torque_scale=rng.uniform(10.0, 40.0))


@pytest.mark.parametrize('dim', [2, 3])
def test_batched_prescreen_gives_exactly_the_per_sample_answers(dim):
    # robust_quality's stacked separation and rank checks, then hull_quality, must decide
    # every sample as wrench_quality does on its own, epsilon to the bit.
    rng = np.random.default_rng(dim)
    outcomes = {'out': 0, 'hull': 0, 'alone': 0}
    closures = set()
    for trial in range(10):
        grasp = random_hard_grasp(rng, dim, 2 + dim % 2 + trial % 3)
        uncertainty = Uncertainty(0.003, 0.3, 0.4 if trial % 3 == 0 else 0.1, 0.004, 0.2)
        draws = perturbed_arrays(grasp, uncertainty, 60, trial)
        rows = hard_finger_sample_wrenches(grasp, draws, 8)
        directions = _robust_sample.candidate_directions(grasp, 8)
        screens = _robust_sample.prescreen(rows, directions)
        for index, (row, screen) in enumerate(zip(rows, screens)):
            sample = sample_grasp(grasp, draws, index)
            exact = functools.partial(evaluate_grasp, sample, 8)
            expected = _robust_sample.wrench_quality(row, directions, exact)
            if screen is None:
                outcomes['alone'] += 1
                continue
            scale = float(np.max(np.linalg.norm(row, axis=1)))
            assert screen.scale == scale
            if screen.out:
                outcomes['out'] += 1
                assert expected == (False, 0.0)
            else:
                outcomes['hull'] += 1
                assert np.array_equal(screen.unit, row / scale)
                assert _robust_sample.hull_quality(screen.unit, screen.scale, exact) == expected
            closures.add(expected[0])
    assert outcomes['out'] > 20 and outcomes['hull'] > 20 and closures == {False, True}


def test_the_prescreen_in_chunks_gives_the_same_answers(monkeypatch):
    # The stacked checks run on chunks of samples (bounded memory); any chunk size answers
    # alike, including chunks that split a shape group.
    grasp, uncertainty = shifted_tripod(0.5), Uncertainty(0.004, 0.3, 0.3, 0.005, 0.2)
    whole = robust_quality(grasp, uncertainty, 50, 4)
    monkeypatch.setattr(_robust_sample, 'PRESCREEN_CHUNK', 7)
    chunked = robust_quality(grasp, uncertainty, 50, 4)
    np.testing.assert_array_equal(chunked.force_closure, whole.force_closure)
    np.testing.assert_array_equal(chunked.epsilons, whole.epsilons)
    assert 0.0 < whole.p_force_closure < 1.0


def test_samples_within_the_prescreen_band_are_decided_alone(monkeypatch):
    grasp, uncertainty = planar_pair(0.5), Uncertainty(0.002, 0.3, 0.3, 0.002, 0.1)
    fast = robust_quality(grasp, uncertainty, 60, 3)
    monkeypatch.setattr(_robust_sample, 'PRESCREEN_BAND', 10.0)
    draws = perturbed_arrays(grasp, uncertainty, 60, 3)
    rows = hard_finger_sample_wrenches(grasp, draws, 8)
    assert _robust_sample.prescreen(
        rows, _robust_sample.candidate_directions(grasp, 8)) == [None] * 60
    alone = robust_quality(grasp, uncertainty, 60, 3)
    np.testing.assert_array_equal(alone.force_closure, fast.force_closure)
    np.testing.assert_array_equal(alone.epsilons, fast.epsilons)
    assert 0.0 < fast.p_force_closure < 1.0


def test_samples_proved_out_of_closure_near_the_boundary_are_evaluate_grasps_answers(
        monkeypatch):
    # Coplanar tripod under strong normal noise: many samples have the origin on a facet of
    # their hull (t* = 0), which the compiled simplex proves out of closure by a dual bound.
    grasp = Grasp([Contact(0.05 * np.array([np.cos(a), np.sin(a), 0.0]),
                           -np.array([np.cos(a), np.sin(a), 0.0]), 0.5, tangent=[0, 0, 1])
                   for a in 2.0 * np.pi * np.arange(3) / 3.0], torque_scale=20.0)
    uncertainty = Uncertainty(0.005, 0.35, 0.3, 0.005, 0.1)
    proved = []
    certified = _fast_hull.closure_certified

    def counting(unit):
        answer = certified(unit)
        proved.append(answer is False)
        return answer

    monkeypatch.setattr(_fast_hull, 'closure_certified', counting)
    result = robust_quality(grasp, uncertainty, 300, seed=0)
    qualities = [evaluate_grasp(g) for g in perturbed_grasps(grasp, uncertainty, 300, seed=0)]
    assert sum(proved) >= 5, 'the case must reach the proof near the boundary'
    np.testing.assert_array_equal(result.force_closure, [q.force_closure for q in qualities])
    np.testing.assert_array_equal(result.epsilons, [q.epsilon for q in qualities])


def test_same_seed_same_answer_and_another_seed_another():
    grasp, uncertainty = tripod(0.6), Uncertainty(0.003, 0.2, 0.2)
    first = robust_quality(grasp, uncertainty, 20, seed=7)
    again = robust_quality(grasp, uncertainty, 20, seed=7)
    other = robust_quality(grasp, uncertainty, 20, seed=8)
    np.testing.assert_array_equal(first.epsilons, again.epsilons)
    assert first.p_interval == again.p_interval
    assert not np.array_equal(first.epsilons, other.epsilons)


def test_perturbed_contacts_keep_frames_and_carry_their_tangent():
    grasp = tripod(0.5)
    samples = perturbed_grasps(grasp, Uncertainty(0.01, 0.3, 0.2, 0.01, 0.3), 25, seed=2)
    for sample in samples:
        np.testing.assert_array_equal(sample.center_of_mass, grasp.center_of_mass)
        for contact, nominal in zip(sample.contacts, grasp.contacts):
            frame = contact.rotation
            np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
            assert contact.model in (nominal.model, ContactModel.FRICTIONLESS)
    unperturbed = perturbed_grasps(grasp, Uncertainty(), 2, seed=2)[1]
    for contact, nominal in zip(unperturbed.contacts, grasp.contacts):
        np.testing.assert_allclose(contact.position, nominal.position, atol=1e-15)
        np.testing.assert_allclose(contact.rotation, nominal.rotation, atol=1e-15)


def test_pose_noise_moves_epsilon_but_never_force_closure():
    # Rotating every contact about the centre of mass is an isometry of wrench space and
    # translating them all a shear of it: closure is invariant, epsilon only under rotation.
    grasp = shifted_tripod(0.3)
    nominal = evaluate_grasp(grasp)
    turned = robust_quality(grasp, Uncertainty(pose_rotation_std=0.5), 20, seed=4)
    np.testing.assert_allclose(turned.epsilons, nominal.epsilon, rtol=1e-9)
    shifted = robust_quality(grasp, Uncertainty(pose_translation_std=0.02), 20, seed=4)
    assert shifted.p_force_closure == 1.0
    assert np.ptp(shifted.epsilons) > 0.05 * nominal.epsilon


@pytest.mark.parametrize('cone_edges', [3, 8, 16])
def test_batched_sample_wrenches_are_those_of_the_sample_grasps_bit_for_bit(cone_edges):
    # robust_quality computes a hard-finger grasp's sample wrenches at once and builds a
    # sample's Grasp only near the boundary; its epsilons must stay evaluate_grasp's exactly.
    rng = np.random.default_rng(cone_edges)
    checked = clipped = 0
    for trial in range(12):
        contacts = []
        for _ in range(3 + trial % 3):
            normal = rng.standard_normal(3)
            tangent = None if trial % 2 else rng.standard_normal(3)
            contacts.append(Contact(rng.uniform(-0.05, 0.05, 3), normal,
                                    rng.uniform(0.05, 1.0), tangent=tangent))
        grasp = Grasp(contacts, center_of_mass=rng.uniform(-0.01, 0.01, 3),
                      torque_scale=rng.uniform(5.0, 40.0))
        uncertainty = Uncertainty(0.003, 0.3, 0.4 if trial % 4 == 0 else 0.05, 0.004, 0.2)
        draws = perturbed_arrays(grasp, uncertainty, 25, trial)
        rows = hard_finger_sample_wrenches(grasp, draws, cone_edges)
        for index in range(25):
            expected, _ = primitive_wrenches(sample_grasp(grasp, draws, index), cone_edges)
            assert rows[index] is not None and np.array_equal(rows[index], expected)
            checked += 1
            clipped += bool(np.any(draws.friction[index] == 0.0))
    assert checked == 300 and clipped > 5, 'frictions clipped to 0 (frictionless) included'


def test_batched_planar_sample_wrenches_are_those_of_the_sample_grasps_bit_for_bit():
    # The planar hard-finger batch (two exact edges n +- mu rot90(n), the torque a planar
    # cross product) must equal the sample grasps' wrenches as exactly as the 3D one.
    rng = np.random.default_rng(5)
    checked = clipped = 0
    for trial in range(12):
        contacts = [Contact(rng.uniform(-0.05, 0.05, 2), rng.standard_normal(2),
                            rng.uniform(0.05, 1.0)) for _ in range(2 + trial % 3)]
        grasp = Grasp(contacts, center_of_mass=rng.uniform(-0.01, 0.01, 2),
                      torque_scale=rng.uniform(5.0, 40.0))
        uncertainty = Uncertainty(0.003, 0.3, 0.4 if trial % 4 == 0 else 0.05, 0.004, 0.2)
        draws = perturbed_arrays(grasp, uncertainty, 25, trial)
        rows = hard_finger_sample_wrenches(grasp, draws, 8)
        for index in range(25):
            expected, _ = primitive_wrenches(sample_grasp(grasp, draws, index), 8)
            assert rows[index] is not None and np.array_equal(rows[index], expected)
            checked += 1
            clipped += bool(np.any(draws.friction[index] == 0.0))
    assert checked == 300 and clipped > 5, 'frictions clipped to 0 (frictionless) included'


def test_a_sample_contact_would_refuse_is_left_to_sample_grasp():
    grasp = tripod(0.5)
    draws = perturbed_arrays(grasp, Uncertainty(0.001, 0.1), 3, 0)
    draws.positions[1, 2, 0] = 2.0e4        # beyond MAX_COORDINATE
    rows = hard_finger_sample_wrenches(grasp, draws, 8)
    assert rows[0] is not None and rows[1] is None and rows[2] is not None
    with pytest.raises(InvalidInputError, match='position'):
        sample_grasp(grasp, draws, 1)


def test_degenerate_perturbations_do_not_crash():
    grasp = tripod(0.3)
    result = robust_quality(grasp, Uncertainty(normal_std=3.0, friction_std=2.0), 30, seed=9)
    assert 0.0 <= result.p_force_closure < 1.0
    assert np.all(np.isfinite(result.epsilons)) and np.all(result.epsilons >= 0.0)
    assert result.solver_failures == 0
    clipped = perturbed_grasps(grasp, Uncertainty(friction_std=2.0), 30, seed=9)
    frictionless = [c for g in clipped for c in g.contacts if c.friction == 0.0]
    assert frictionless and all(c.model is ContactModel.FRICTIONLESS for c in frictionless)


@pytest.mark.parametrize('kwargs, field', [
    ({'samples': 0}, 'samples'), ({'samples': 2.5}, 'samples'), ({'samples': True}, 'samples'),
    ({'seed': -1}, 'seed'), ({'seed': 0.5}, 'seed'), ({'cone_edges': 2}, 'cone_edges'),
])
def test_robust_quality_validates_its_arguments(kwargs, field):
    with pytest.raises(InvalidInputError, match=field):
        robust_quality(tripod(), Uncertainty(), **kwargs)


def test_robust_quality_rejects_wrong_types():
    with pytest.raises(InvalidInputError, match='grasp'):
        robust_quality('tripod', Uncertainty())
    with pytest.raises(InvalidInputError, match='uncertainty'):
        robust_quality(tripod(), {'position_std': 0.01})


@pytest.mark.parametrize('successes, trials, low, high', [
    # Newcombe (1998), Statistics in Medicine 17, 857-872, Table I, method 3 (Wilson score).
    (81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611),
    (1, 29, 0.0061, 0.1718),
])
def test_wilson_interval_matches_published_values(successes, trials, low, high):
    interval = wilson_interval(successes, trials)
    assert interval == (pytest.approx(low, abs=5e-5), pytest.approx(high, abs=5e-5))


def test_wilson_interval_covers_a_bernoulli_rate_about_95_percent_of_the_time():
    rng = np.random.default_rng(0)
    runs, trials = 2000, 60
    for p in (0.15, 0.5, 0.8):
        hits = rng.binomial(trials, p, size=runs)
        covered = [low <= p <= high for low, high in (wilson_interval(int(h), trials)
                                                      for h in hits)]
        # Wilson's actual coverage at n = 60 oscillates within about 0.93-0.96.
        assert 0.92 <= np.mean(covered) <= 0.975


def test_wilson_interval_rejects_bad_counts():
    for successes, trials in ((3, 2), (-1, 5), (0, 0)):
        with pytest.raises(InvalidInputError):
            wilson_interval(successes, trials)


def test_p_interval_covers_a_grasps_true_probability_at_the_stated_rate():
    grasp = planar_pair(0.6, half_width=0.05, offset=0.03)
    uncertainty = Uncertainty(position_std=0.002, normal_std=0.3)
    truth = robust_quality(grasp, uncertainty, samples=3000, seed=12345).p_force_closure
    assert 0.2 < truth < 0.8
    runs = 120
    covered = 0
    for seed in range(runs):
        low, high = robust_quality(grasp, uncertainty, samples=30, seed=seed).p_interval
        covered += low <= truth <= high
    # 95% nominal; three binomial standard errors of slack (0.02 each for 120 runs), plus the
    # error of the 3000-sample truth.
    assert abs(covered / runs - 0.95) <= 0.065


def test_rotation_matrices_agree_with_scipy():
    rng = np.random.default_rng(1)
    vectors = rng.normal(scale=1.5, size=(50, 3))
    vectors[0] = 0.0
    np.testing.assert_allclose(rotation_matrices(vectors),
                               Rotation.from_rotvec(vectors).as_matrix(), atol=1e-12)
    planar = rotation_matrices(np.array([[0.0], [np.pi / 2]]))
    np.testing.assert_allclose(planar[1], [[0.0, -1.0], [1.0, 0.0]], atol=1e-15)


@dataclass(frozen=True, eq=False)
class Ranked:
    """Stand-in with the fields of search.RankedGrasp (robust_rerank reads only these)."""

    contact_indices: tuple
    grasp: Grasp
    quality: GraspQuality
    score: float


def ranked(indices, grasp):
    quality = evaluate_grasp(grasp)
    return Ranked(indices, grasp, quality, quality.epsilon)


def test_rerank_by_probability_of_closure_prefers_the_robust_grasp():
    # The low-friction tripod has the larger nominal epsilon (it is bigger) but fails under
    # friction noise; the high-friction one holds.
    fragile = ranked((0, 1, 2), Grasp(tripod(0.25, radius=0.1).contacts, torque_scale=10.0))
    sturdy = ranked((3, 4, 5), Grasp(tripod(1.0, radius=0.02).contacts, torque_scale=10.0))
    assert fragile.quality.epsilon > sturdy.quality.epsilon
    uncertainty = Uncertainty(friction_std=0.25)
    result = robust_rerank([fragile, sturdy], uncertainty, samples=20, seed=0)
    assert [g.contact_indices for g in result] == [(3, 4, 5), (0, 1, 2)]
    assert result[0].score == result[0].robust.p_force_closure > result[1].score
    assert result[1].nominal_score == fragile.score
    assert result[0].grasp is sturdy.grasp and result[0].quality is sturdy.quality
    by_epsilon = robust_rerank([fragile, sturdy], uncertainty, 20, 0, 'robust_epsilon')
    assert [g.score for g in by_epsilon] == sorted(g.score for g in by_epsilon)[::-1]
    assert all(g.score == g.robust.epsilon_quantile for g in by_epsilon)


def test_rerank_ties_on_probability_go_to_the_larger_nominal_epsilon():
    small = ranked((0, 1, 2), tripod(0.8, radius=0.03))
    large = ranked((3, 4, 5), tripod(0.8, radius=0.06))
    result = robust_rerank([small, large], Uncertainty(normal_std=0.05), samples=10, seed=0)
    assert [g.robust.p_force_closure for g in result] == [1.0, 1.0]
    assert result[0].contact_indices == (3, 4, 5)


def test_a_grasps_robust_score_does_not_depend_on_the_pool():
    grasps = [ranked((0, 1, 2), tripod(0.5)), ranked((1, 2, 3), tripod(0.7, radius=0.04)),
              ranked((2, 3, 4), tripod(0.6, radius=0.03))]
    uncertainty = Uncertainty(0.003, 0.2, 0.2)
    whole = {g.contact_indices: g.robust for g in robust_rerank(grasps, uncertainty, 12, 5)}
    subset = robust_rerank(grasps[2:0:-1], uncertainty, 12, 5)
    part = {g.contact_indices: g.robust for g in subset}
    for key, value in part.items():
        np.testing.assert_array_equal(value.epsilons, whole[key].epsilons)
    assert grasp_seed(5, (0, 1, 2)) != grasp_seed(5, (1, 2, 3)) != grasp_seed(6, (1, 2, 3))


def test_rerank_rejects_an_unknown_metric():
    with pytest.raises(InvalidInputError, match='metric'):
        robust_rerank([ranked((0, 1, 2), tripod())], Uncertainty(), 5, 0, 'volume')


def test_rerank_takes_the_nominal_ranking_of_rank_grasps():
    # Six contacts on a circle: the 20 triples include the regular tripods (nominal best).
    angles = np.pi / 3 * np.arange(6)
    candidates = [Contact(0.05 * np.array([np.cos(a), np.sin(a), 0.0]),
                          -np.array([np.cos(a), np.sin(a), 0.0]), 0.6, tangent=[0, 0, 1])
                  for a in angles]
    nominal = rank_grasps(candidates, fingers=3, torque_scale=20.0, max_grasps=4)
    result = robust_rerank(nominal, Uncertainty(normal_std=0.2, friction_std=0.1), 12, 0)
    assert sorted(g.contact_indices for g in result) == \
        sorted(g.contact_indices for g in nominal)
    assert [g.score for g in result] == sorted((g.score for g in result), reverse=True)
    for item in result:
        assert item.nominal_score == next(g.score for g in nominal
                                          if g.contact_indices == item.contact_indices)

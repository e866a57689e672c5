"""Tests of the batched closure decisions and of robust_quality(with_epsilon=False)."""

from pathlib import Path
import sys

from grasp_factories import planar_pair, random_grasp, tripod
from grasp_planner.core import (
    Contact,
    ContactModel,
    evaluate_grasp,
    evaluate_wrenches,
    Grasp,
    InvalidInputError,
    primitive_wrenches,
)
from grasp_planner.core._fast_hull import oracle_path
from grasp_planner.core._perturb import perturbed_arrays, PerturbedArrays
from grasp_planner.core._robust_fast import batch_wrenches, closure_samples
from grasp_planner.core.closure_fast import (
    certified_margins,
    certify_closure,
    closure_decisions,
    IN_CLOSURE,
    NOT_IN_CLOSURE,
    UNDECIDED,
)
from grasp_planner.core.robust import perturbed_grasps, robust_quality, Uncertainty
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.bench_closure import (  # noqa: E402, I100
    grasp_of,
    LP_TOLERANCE,
    random_arrays,
    thresholds,
    wrenches_of,
)
from bench.exact_lp import exact_margin  # noqa: E402
from test_core_robust import loop_robust  # noqa: E402


def with_friction(grasp, friction):
    """Return the grasp with every contact's friction replaced."""
    return Grasp([Contact(c.position, c.normal, friction, c.model, c.torsional_friction,
                          c.tangent if c.dim == 3 else None) for c in grasp.contacts],
                 grasp.center_of_mass, grasp.torque_scale)


def threshold_friction(grasp, iterations=40):
    """Bisect the friction coefficient to the closure threshold (closure is monotone in mu)."""
    low, high = 0.0, 3.0
    if not evaluate_grasp(with_friction(grasp, high)).force_closure:
        return None
    for _ in range(iterations):
        middle = 0.5 * (low + high)
        if evaluate_grasp(with_friction(grasp, middle)).force_closure:
            high = middle
        else:
            low = middle
    return high


def oracle(wrenches):
    """Return evaluate_wrenches' decision for every set."""
    return np.array([evaluate_wrenches(w).force_closure for w in wrenches])


def the_lp(wrenches):
    """
    Return the closure LP's decision (t* > 1e-6) for every set, with rank and count checks.

    The qhull and HiGHS evaluate_wrenches (the algorithm before the compiled paths) decides
    where it agrees with the certificates; the LP solved in rational arithmetic wherever they
    differ or no certificate decides (HiGHS's t* may be up to its primal tolerance, 1e-7,
    off near the threshold).
    """
    with oracle_path():
        highs = np.array([evaluate_wrenches(w).force_closure for w in wrenches])
    codes = certify_closure(wrenches)
    truth = highs.copy()
    for index in np.flatnonzero((codes == UNDECIDED) | ((codes == IN_CLOSURE) != highs)):
        w = wrenches[index]
        truth[index] = exact_margin(w / np.max(np.linalg.norm(w, axis=1))) > LP_TOLERANCE
    return truth


def test_random_grasps_decided_as_evaluate_wrenches():
    rng = np.random.default_rng(7)
    sets = []
    for index in range(300):
        grasp = random_grasp(rng, num_contacts=3 + index % 2, friction=rng.uniform(0.1, 1.2),
                             tilt=1.0, torque_scale=rng.uniform(0.5, 2.0))
        sets.append(primitive_wrenches(grasp, 8)[0][:24])
    wrenches = np.array(sets)
    expected = oracle(wrenches)
    codes = certify_closure(wrenches)
    assert 0 < np.count_nonzero(expected) < len(expected)
    # The certificates decide most sets and never contradict the oracle.
    assert np.count_nonzero(codes == UNDECIDED) < 0.05 * len(codes)
    assert not np.any((codes == IN_CLOSURE) & ~expected)
    assert not np.any((codes == NOT_IN_CLOSURE) & expected)
    np.testing.assert_array_equal(closure_decisions(wrenches), expected)


def test_near_boundary_grasps_decided_as_the_exact_lp():
    rng = np.random.default_rng(3)
    sets = []
    while len(sets) < 8 * 12:
        grasp = random_grasp(rng, num_contacts=3, friction=0.5, tilt=1.0)
        threshold = threshold_friction(grasp)
        if threshold is None or threshold < 1e-3:
            continue
        for offset in (-1e-2, -1e-4, -1e-6, -1e-9, 1e-9, 1e-6, 1e-4, 1e-2):
            moved = with_friction(grasp, threshold * (1.0 + offset))
            sets.append(primitive_wrenches(moved, 8)[0])
    wrenches = np.array(sets)
    expected = the_lp(wrenches)
    codes = certify_closure(wrenches)
    assert np.count_nonzero(expected) >= len(expected) // 4
    assert not np.any((codes == IN_CLOSURE) & ~expected)
    assert not np.any((codes == NOT_IN_CLOSURE) & expected)
    # The rigorous bounds decide even the sets a relative 1e-9 of mu from the threshold.
    assert np.count_nonzero(codes == UNDECIDED) < 0.05 * len(codes)
    np.testing.assert_array_equal(closure_decisions(wrenches), expected)
    np.testing.assert_array_equal(oracle(wrenches), expected)


def test_bench_grasps_decided_as_the_exact_lp():
    # A small copy of bench.bench_closure: random 3- and 4-finger grasps, and grasps within a
    # relative 1e-2 ... 1e-9 of their LP threshold on both sides.
    rng = np.random.default_rng(12)
    random3, random4 = random_arrays(rng, 60, 3), random_arrays(rng, 60, 4)
    for arrays in (random3, random4):
        for index in range(3):
            own, _ = primitive_wrenches(grasp_of(arrays, index), 8)
            np.testing.assert_allclose(wrenches_of(arrays)[index], own, atol=1e-14)
    bases, high = thresholds(rng, 25)
    offsets = (1e-2, 1e-4, 1e-6, 1e-9)
    near = {(sign, offset): wrenches_of(bases, high * (1.0 + sign * offset))
            for offset in offsets for sign in (-1.0, 1.0)}
    groups = [wrenches_of(random3), wrenches_of(random4), np.concatenate(list(near.values()))]
    assert sum(len(wrenches) for wrenches in groups) == 320
    for wrenches in groups:
        expected = the_lp(wrenches)
        codes = certify_closure(wrenches)
        assert not np.any((codes == IN_CLOSURE) & ~expected)
        assert not np.any((codes == NOT_IN_CLOSURE) & expected)
        np.testing.assert_array_equal(closure_decisions(wrenches), expected)
        np.testing.assert_array_equal(oracle(wrenches), expected)
    # The grasps a relative 1e-2 away lie on their side of the threshold.
    assert not np.any(oracle(near[(-1.0, 1e-2)])) and np.all(oracle(near[(1.0, 1e-2)]))
    # Against the LP solved exactly: the certificates never contradict it, and the simplex's
    # checked margin is the exact optimum to roundoff.
    closest = np.concatenate([near[(sign, offset)][:4] for offset in offsets[2:]
                              for sign in (-1.0, 1.0)])
    close_codes, close_margins = certified_margins(closest)
    for w, code, margin in zip(closest, close_codes, close_margins):
        exact = exact_margin(w / np.max(np.linalg.norm(w, axis=1)))
        assert code == UNDECIDED or (code == IN_CLOSURE) == (exact > LP_TOLERANCE)
        if margin > 0.0:
            assert abs(margin - float(exact)) < 1e-12


#: A random 3-finger grasp (bench.bench_closure's generator, seed 0, grasp 16101) on whose
#: wrenches the compiled simplex meets a basis singular to machine precision.
SINGULAR_BASIS = PerturbedArrays(
    np.array([[[-0.48358949404671897, -0.424987085236146, 0.8651247879705377],
               [-0.4995337412517896, 0.9058013101176574, -0.2852557171696973],
               [-0.86686119546246, 0.704047482978316, 0.08468508789549832]]]),
    np.array([[[0.3208999675667817, 0.6701349798596227, -0.6692849315382661],
               [0.6887608663449764, -0.7192785151576709, -0.09081237043648878],
               [0.5027139418859624, -0.625851266507609, 0.5963127408032627]]]),
    np.array([[[0.9471130929385564, -0.2270545037394704, 0.22676649116653977],
               [0.06280752637582228, -0.065590405204149, 0.9958680200587355],
               [0.8644528284605686, 0.3639575773968487, -0.34677974165446834]]]),
    np.array([[0.31649133939731705, 1.1065805094003793, 0.3548676497319354]]))


def test_singular_basis_is_left_to_the_exact_test():
    single = wrenches_of(SINGULAR_BASIS)
    batch = np.concatenate([single, wrenches_of(random_arrays(np.random.default_rng(4), 5, 3))])
    expected = oracle(batch)
    with oracle_path():
        assert evaluate_wrenches(single[0]).force_closure == expected[0]
    codes = certify_closure(batch)
    assert not np.any((codes == IN_CLOSURE) & ~expected)
    assert not np.any((codes == NOT_IN_CLOSURE) & expected)
    np.testing.assert_array_equal(closure_decisions(batch), expected)


def test_degenerate_and_small_sets():
    planar = primitive_wrenches(planar_pair(0.0), 8)[0]           # 2 wrenches in 3D
    flat = np.zeros((3, 6))
    flat[:, 0] = [1.0, -1.0, 0.5]
    sets = [np.vstack([planar, planar]), np.zeros((8, 3))]
    np.testing.assert_array_equal(closure_decisions(np.array(sets)), [False, False])
    assert not closure_decisions(flat[None])[0]


def test_closure_decisions_rejects_bad_input():
    with pytest.raises(InvalidInputError, match='shape'):
        closure_decisions(np.zeros((4, 6)))
    bad = np.zeros((1, 8, 3))
    bad[0, 0, 0] = np.nan
    with pytest.raises(InvalidInputError, match='finite'):
        closure_decisions(bad)


CASES = [
    (tripod(0.8), Uncertainty(0.002, 0.1, 0.05, 0.002, 0.05)),
    (tripod(0.5), Uncertainty(0.005, 0.35, 0.3, 0.005, 0.1)),
    (planar_pair(0.5), Uncertainty(0.02, 0.3, 0.3, 0.0, 0.1)),
    (random_grasp(np.random.default_rng(5), 4, model=ContactModel.SOFT_FINGER,
                  torsional_friction=0.05, friction=0.4), Uncertainty(0.01, 0.2, 0.3)),
    (random_grasp(np.random.default_rng(6), 3, friction=0.1), Uncertainty(0.0, 0.1, 0.2)),
]


@pytest.mark.parametrize('index', range(len(CASES)))
def test_robust_quality_without_epsilon_matches_loop(index):
    grasp, uncertainty = CASES[index]
    fast = robust_quality(grasp, uncertainty, 150, seed=11, with_epsilon=False)
    closure, _ = loop_robust(grasp, uncertainty, 150, 11)
    np.testing.assert_array_equal(fast.force_closure, closure)
    full = robust_quality(grasp, uncertainty, 150, seed=11)
    assert fast.p_force_closure == full.p_force_closure
    assert fast.p_interval == full.p_interval
    assert fast.epsilon_mean is None and fast.epsilon_quantile is None
    assert fast.epsilons is None and fast.samples == 150


def test_clipped_friction_counts_as_frictionless():
    grasp, uncertainty = tripod(0.3), Uncertainty(friction_std=0.4)
    draws = perturbed_arrays(grasp, uncertainty, 300, 2)
    assert np.any(draws.friction == 0.0)
    closure, failures, _ = closure_samples(grasp, draws, 8)
    expected = [evaluate_grasp(g).force_closure
                for g in perturbed_grasps(grasp, uncertainty, 300, 2)]
    np.testing.assert_array_equal(closure, expected)
    assert failures == 0


@pytest.mark.parametrize('grasp', [tripod(0.5), planar_pair(0.4), CASES[3][0]])
def test_arrays_and_wrenches_match_perturbed_grasps(grasp):
    uncertainty = Uncertainty(0.003, 0.2, 0.3, 0.002, 0.1)
    draws = perturbed_arrays(grasp, uncertainty, 40, 9)
    wrenches, copies, distinct = batch_wrenches(grasp, draws, 8)
    for s, sample in enumerate(perturbed_grasps(grasp, uncertainty, 40, 9)):
        np.testing.assert_allclose(draws.positions[s], sample.positions, atol=1e-15)
        np.testing.assert_allclose(draws.normals[s], sample.normals, atol=1e-14)
        own, _ = primitive_wrenches(sample, 8)
        assert own.shape[0] == distinct[s]
        # Same set of wrenches, repeats aside.
        padded = np.unique(np.round(wrenches[s], 12), axis=0)
        np.testing.assert_allclose(padded, np.unique(np.round(own, 12), axis=0), atol=1e-11)
        clipped = np.any([c.model is ContactModel.FRICTIONLESS for c in sample.contacts])
        assert copies[s] == ((8 if sample.dim == 3 else 2) if clipped else 1)

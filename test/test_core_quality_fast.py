"""
The compiled wrench hull and closure LP against their oracle, qhull and HiGHS.

``quality._evaluate(points, tolerances, compiled=False)`` is the oracle path (qhull's hull,
HiGHS's LP), ``compiled=True`` the path evaluate_wrenches takes. On random, symmetric (exact
ties), soft-finger, planar, near-boundary and near-degenerate sets the two must give the same
closure decisions, epsilon and volume within 1e-9 relative, and a weakest direction that is a
weakest direction of the oracle; the fallbacks must give the oracle's answer itself.
"""

import math
from pathlib import Path
import sys

from grasp_factories import (
    antipodal_pair,
    cube_faces,
    planar_frictionless_four,
    planar_pair,
    planar_triangle,
    random_grasp,
    seven_frictionless,
    tripod,
)
from grasp_planner.core import _fast_hull, Contact, evaluate_wrenches, Grasp, primitive_wrenches
from grasp_planner.core import InvalidInputError, load_quality_kernels
from grasp_planner.core import quality as quality_module
from grasp_planner.core.quality import DEFAULT_TOLERANCES
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.exact_lp import exact_margin  # noqa: E402, I100


def both(wrenches):
    """Return (compiled, oracle) qualities of a wrench set."""
    points = np.array(wrenches, dtype=float)
    return (quality_module._evaluate(points, DEFAULT_TOLERANCES, compiled=True),
            quality_module._evaluate(points, DEFAULT_TOLERANCES, compiled=False))


def assert_same(wrenches):
    """Assert that the compiled path answers as the oracle does; return the compiled answer."""
    fast, oracle = both(wrenches)
    assert fast.force_closure == oracle.force_closure
    assert fast.rank == oracle.rank and fast.num_wrenches == oracle.num_wrenches
    assert fast.wrench_scale == oracle.wrench_scale
    assert fast.closure_margin == pytest.approx(oracle.closure_margin, rel=1e-6, abs=1e-7)
    assert fast.epsilon == pytest.approx(oracle.epsilon, rel=1e-9, abs=0.0)
    assert fast.volume == pytest.approx(oracle.volume, rel=1e-9, abs=0.0)
    assert math.isfinite(fast.epsilon) and math.isfinite(fast.volume)
    if fast.force_closure:
        points = np.array(wrenches, dtype=float)
        direction = fast.weakest_direction
        assert np.linalg.norm(direction) == pytest.approx(1.0, rel=1e-12)
        # A weakest direction: the hull reaches exactly epsilon along -direction.
        assert np.max(points @ -direction) == pytest.approx(oracle.epsilon, rel=1e-9)
        distances = np.sort(np.max(points @ -facet_normals(points).T, axis=0))
        if distances.size > 1 and distances[1] > distances[0] * (1 + 1e-6):
            np.testing.assert_allclose(direction, oracle.weakest_direction, atol=1e-9)
    else:
        assert np.all(fast.weakest_direction == 0.0)
    return fast


def facet_normals(points):
    """Return qhull's unit outward facet normals of the normalized set."""
    from scipy.spatial import ConvexHull

    unit = points / np.max(np.linalg.norm(points, axis=1))
    normals = ConvexHull(unit).equations[:, :-1]
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def served(wrenches):
    """Return True when the compiled hull answers the set itself (no fallback)."""
    points = np.array(wrenches, dtype=float)
    unit = points / np.max(np.linalg.norm(points, axis=1))
    closure = quality_module._evaluate(points, DEFAULT_TOLERANCES, True).force_closure
    return _fast_hull.hull_metrics(unit, need_epsilon=closure) is not None


@pytest.mark.parametrize('contacts, edges, model', [
    (3, 4, 'hard_finger'), (3, 8, 'hard_finger'), (4, 8, 'hard_finger'),
    (3, 16, 'hard_finger'), (3, 6, 'soft_finger'), (5, 4, 'hard_finger')])
def test_random_grasps_match_the_oracle(contacts, edges, model):
    rng = np.random.default_rng(100 + 10 * contacts + edges)
    fast_count = closures = 0
    for _ in range(8):
        grasp = random_grasp(rng, contacts, model=model, friction=rng.uniform(0.5, 1.2),
                             torsional_friction=0.05, tilt=0.3)
        wrenches, _ = primitive_wrenches(grasp, edges)
        quality = assert_same(wrenches)
        closures += quality.force_closure
        fast_count += served(wrenches)
    assert closures >= 2
    # The compiled hull answers nearly every random set itself.
    assert fast_count >= 7


@pytest.mark.parametrize('make', [
    lambda: tripod(0.5), lambda: tripod(0.8, radius=0.3), lambda: tripod(1e-3),
    lambda: tripod(0.5, model='soft_finger', torsional_friction=0.02),
    lambda: antipodal_pair(model='soft_finger', torsional_friction=0.01),
    lambda: antipodal_pair(0.5), seven_frictionless, cube_faces,
    lambda: planar_triangle(0.3), lambda: planar_pair(0.6, 1.0, 0.4),
    lambda: planar_frictionless_four(0.3), lambda: planar_pair(0.5, 1.0, 1.5),
    lambda: Grasp(list(tripod(0.4).contacts) * 2),
])
@pytest.mark.parametrize('edges', [4, 8, 16])
def test_structured_grasps_match_the_oracle(make, edges):
    # Symmetric sets (exact ties between facets, coplanar cone edges), soft fingers,
    # degenerate and non-closure full-dimensional sets, repeated wrenches.
    wrenches, _ = primitive_wrenches(make(), edges)
    assert_same(wrenches)


@pytest.mark.parametrize('dim, size', [(2, 1.0), (3, 1.0), (6, 2.5), (6, 1e-3)])
def test_cross_polytopes_with_all_facets_tied(dim, size):
    wrenches = size * np.vstack([np.eye(dim), -np.eye(dim)])
    quality = assert_same(wrenches)
    assert served(wrenches)
    assert quality.epsilon == pytest.approx(size / math.sqrt(dim), rel=1e-12)
    assert quality.volume == pytest.approx((2 * size) ** dim / math.factorial(dim), rel=1e-12)


@pytest.mark.parametrize('dim', [3, 6])
def test_a_simplex_has_the_fewest_facets_and_is_served(dim):
    # n + 1 wrenches around the origin: a hull of exactly n + 1 facets, the least a full-
    # dimensional hull can have, is a valid answer of the compiled hull, not a fallback.
    rng = np.random.default_rng(dim)
    vertices = rng.standard_normal((dim, dim))
    wrenches = np.vstack([vertices, -vertices.sum(axis=0)])   # the centroid is the origin
    fast = assert_same(wrenches)
    assert served(wrenches)
    assert fast.force_closure and fast.num_facets == dim + 1


def test_symmetric_tripod_is_served_by_the_compiled_hull():
    # Cone edges of a symmetric tripod: many coplanar and tied facets, the joggle's case.
    for edges in (4, 8, 16):
        wrenches, _ = primitive_wrenches(tripod(0.5), edges)
        assert served(wrenches)


@pytest.mark.parametrize('ratio', [0.0, 0.5, 0.99, 1 - 1e-4, 1 - 1e-6, 1 - 1e-8, 1.0, 1.01])
def test_near_the_closure_boundary(ratio):
    # The planar pair leaves closure at offset 2 h mu; the LP margin is 1 - ratio inside.
    assert_same(primitive_wrenches(planar_pair(0.5, 1.0, ratio * 1.0))[0])


@pytest.mark.parametrize('scale', [1e-3, 1e-6, 1e-9])
def test_near_degenerate_sets(scale):
    # A frictionless-like tripod (tiny friction) and a set close to a hyperplane.
    assert_same(primitive_wrenches(tripod(scale), 8)[0])
    rng = np.random.default_rng(7)
    flat = rng.normal(size=(20, 6))
    flat[:, 5] *= scale
    assert_same(flat)
    assert_same(flat - flat.mean(axis=0))


def with_friction(grasp, friction):
    """Return the grasp with every contact's friction coefficient replaced."""
    return Grasp([Contact(c.position, c.normal, friction, c.model, c.torsional_friction,
                          tangent=c.tangent) for c in grasp.contacts], grasp.center_of_mass)


def test_near_boundary_grasps_found_by_bisection_match():
    # mu bisected to the closure threshold of random 3-finger grasps: both sides agree.
    rng = np.random.default_rng(11)
    checked = 0
    while checked < 3:
        base = random_grasp(rng, 3, friction=1.0)
        if not evaluate_wrenches(primitive_wrenches(base, 8)[0]).force_closure:
            continue
        low, high = 0.0, 1.0
        for _ in range(30):
            mid = 0.5 * (low + high)
            grasp = with_friction(base, mid)
            if evaluate_wrenches(primitive_wrenches(grasp, 8)[0]).force_closure:
                high = mid
            else:
                low = mid
        for mu in (low, high, high * (1 + 1e-6), high * (1 + 1e-3)):
            grasp = with_friction(base, mu)
            assert_same_or_highs_wrong(primitive_wrenches(grasp, 8)[0])
        checked += 1


def assert_same_or_highs_wrong(wrenches):
    """
    Assert that the compiled path answers as the oracle, or as the LP solved exactly.

    Within HiGHS's primal tolerance (1e-7) of the LP threshold 1e-6 the oracle's t* may lie on
    the wrong side of it; the compiled path's near-threshold certificates decide as the exact
    LP there, with its t* to roundoff.
    """
    fast, oracle = both(wrenches)
    if (fast.force_closure == oracle.force_closure
            and fast.closure_margin == pytest.approx(oracle.closure_margin, rel=1e-6,
                                                     abs=1e-7)):
        assert_same(wrenches)
        return
    points = np.array(wrenches, dtype=float)
    exact = float(exact_margin(points / np.max(np.linalg.norm(points, axis=1))))
    assert fast.force_closure == (exact > DEFAULT_TOLERANCES.closure)
    assert abs(fast.closure_margin - exact) < 1e-12
    assert fast.volume == pytest.approx(oracle.volume, rel=1e-9, abs=0.0)


def test_a_facet_limit_falls_back_to_qhull_with_the_oracles_answer(monkeypatch):
    wrenches, _ = primitive_wrenches(tripod(0.5), 8)
    unit = wrenches / np.max(np.linalg.norm(wrenches, axis=1))
    before = dict(_fast_hull.KERNELS.fallbacks)
    assert _fast_hull.hull_metrics(unit, True, max_facets=10) is None
    assert _fast_hull.KERNELS.fallbacks.get('status 4', 0) == before.get('status 4', 0) + 1
    monkeypatch.setattr(_fast_hull, 'MAX_FACETS', 10)
    fast, oracle = both(wrenches)
    assert fast.epsilon == oracle.epsilon and fast.volume == oracle.volume
    assert fast.num_facets == oracle.num_facets
    np.testing.assert_array_equal(fast.weakest_direction, oracle.weakest_direction)


@pytest.mark.parametrize('volume, facets', [(math.nan, None), (0.0, None), (None, 3)])
def test_a_hull_answer_without_a_finite_volume_or_enough_facets_falls_back(
        monkeypatch, volume, facets):
    # A kernel status of OK with a non-finite or zero volume, or fewer than n + 1 facets, is
    # not vouched for: qhull answers, and the fallback is counted.
    assert _fast_hull.KERNELS.wait()
    hull, lp = _fast_hull.KERNELS.get()

    class Spoiled:
        """The hull kernel, its answer's volume or facet count replaced."""

        def __getattr__(self, name):
            return getattr(hull, name)

        def hull_metrics(self, *args):
            answer = list(hull.hull_metrics(*args))
            answer[3] = answer[3] if volume is None else volume
            answer[4] = answer[4] if facets is None else facets
            return tuple(answer)

    wrenches, _ = primitive_wrenches(tripod(0.5), 8)
    unit = wrenches / np.max(np.linalg.norm(wrenches, axis=1))
    before = _fast_hull.KERNELS.fallbacks.get('volume', 0)
    monkeypatch.setattr(_fast_hull.KERNELS, 'get', lambda: (Spoiled(), lp))
    assert _fast_hull.nearest_facet(unit) is None
    assert _fast_hull.KERNELS.fallbacks.get('volume', 0) == before + 1
    fast, oracle = both(wrenches)
    assert fast.epsilon == oracle.epsilon and fast.volume == oracle.volume


def test_without_the_kernels_every_call_takes_the_oracle_path(monkeypatch):
    monkeypatch.setattr(_fast_hull.KERNELS, 'get', lambda: (None, None))
    wrenches, _ = primitive_wrenches(tripod(0.5), 8)
    fast, oracle = both(wrenches)
    assert fast.epsilon == oracle.epsilon and fast.volume == oracle.volume
    assert fast.closure_margin == oracle.closure_margin
    assert fast.num_facets == oracle.num_facets


def test_an_unsupported_nearest_hyperplane_falls_back(monkeypatch):
    # A tighter support check than roundoff allows: every closure set falls back.
    monkeypatch.setattr(_fast_hull, 'SUPPORT_TOLERANCE', -1.0)
    wrenches, _ = primitive_wrenches(tripod(0.5), 8)
    fast, oracle = both(wrenches)
    assert fast.epsilon == oracle.epsilon and fast.num_facets == oracle.num_facets


def test_the_answer_depends_on_the_input_only():
    wrenches, _ = primitive_wrenches(random_grasp(np.random.default_rng(3), 4), 8)
    first, again = both(wrenches)[0], both(wrenches)[0]
    assert first.epsilon == again.epsilon and first.volume == again.volume
    np.testing.assert_array_equal(first.weakest_direction, again.weakest_direction)
    jog = _fast_hull.joggle(24, 6)
    assert not jog.flags.writeable
    assert np.max(np.abs(jog)) <= _fast_hull.JOGGLE
    np.testing.assert_array_equal(jog, _fast_hull.joggle(24, 6))


def test_the_answer_does_not_depend_on_the_work_arrays_left_by_earlier_hulls(monkeypatch):
    # Each thread reuses its work arrays: a tiny start grows them step by step (the horizon
    # is copied on the way), a large hull leaves them oversized, another dimension replaces
    # them; the answers must be bit for bit those of fresh arrays, and the facet limit too.
    from grasp_planner.core import _hull_kernel
    sets = [primitive_wrenches(random_grasp(np.random.default_rng(seed), contacts), edges)[0]
            for seed, contacts, edges in ((11, 3, 8), (12, 4, 16), (13, 3, 6))]
    sets.append(primitive_wrenches(planar_triangle(), 8)[0])

    def answer(points, start):
        _fast_hull._WORK.arrays = start
        unit = points / np.max(np.linalg.norm(points, axis=1))
        fast = _fast_hull.nearest_facet(unit)
        assert fast is not None
        return fast.epsilon, fast.volume, fast.facets, tuple(fast.normal)

    fresh = [answer(points, None) for points in sets]
    tiny = [answer(points, _hull_kernel.workspace(8, points.shape[1])) for points in sets]
    assert tiny == fresh
    _fast_hull._WORK.arrays = None
    assert [answer(points, _fast_hull._WORK.arrays) for points in sets * 2] == fresh * 2
    unit = sets[0] / np.max(np.linalg.norm(sets[0], axis=1))
    answer(sets[1], None)
    assert _fast_hull._WORK.arrays[0].shape[0] > 4 * 7 + 16 * 24
    assert _fast_hull.nearest_facet(unit, max_facets=10) is None
    monkeypatch.setattr(_fast_hull, 'KEPT_FACETS', 10)
    answer(sets[0], None)
    assert _fast_hull._WORK.arrays is None


def test_compiled_closure_margin_is_the_lp_optimum():
    rng = np.random.default_rng(5)
    for _ in range(10):
        wrenches, _ = primitive_wrenches(random_grasp(rng, 3, friction=0.8), 6)
        unit = wrenches / np.max(np.linalg.norm(wrenches, axis=1))
        margin = _fast_hull.closure_margin(unit)
        oracle = quality_module._closure_margin(unit)
        if margin is not None:
            assert margin == pytest.approx(oracle, abs=1e-7)
            assert (margin > DEFAULT_TOLERANCES.closure) == (oracle > DEFAULT_TOLERANCES.closure)


def test_the_hull_kernels_are_cached_only_while_their_callees_are_the_recorded_files():
    # numba checks a cached function against its own file only: a kernel that compiles in the
    # jitted functions of other files is cached only while those match its record, so an edit
    # of a callee makes this fail until the caller's DEPENDENCY_SHA256 is updated (which edits
    # the caller and so invalidates its cache).
    from grasp_planner.core import _hull_build, _hull_kernel, _jit_cache
    for module in (_hull_build, _hull_kernel):
        for name, digest in module.DEPENDENCY_SHA256.items():
            assert _jit_cache.file_sha256(module.__file__, name) == digest, (module, name)
        assert module._JIT['cache'] is True
    assert not _jit_cache.recorded(_hull_kernel.__file__, {'_hull_build.py': '0' * 64})
    assert not _jit_cache.recorded(_hull_kernel.__file__, {'no_such_file.py': '0' * 64})


def test_load_quality_kernels_waits_for_the_compiled_path():
    assert load_quality_kernels() is True
    assert load_quality_kernels(timeout=0.0) is True
    for bad in (-1.0, float('nan'), True, 'soon'):
        with pytest.raises(InvalidInputError, match='timeout'):
            load_quality_kernels(bad)


def test_the_compiled_lp_decides_at_evaluate_wrenches_tolerance():
    # The near-threshold certificates of the compiled LP decide at t* = CLOSURE_THRESHOLD.
    assert _fast_hull.CLOSURE_THRESHOLD == DEFAULT_TOLERANCES.closure

"""
Benchmark of batched force closure decisions (``grasp_planner.core.closure_fast``).

Grasps: random ones (3 and 4 hard fingers on the unit sphere, m = 8, friction uniform in
[0.1, 1.2] per finger, normals tilted up to about 1 rad from the inward radial direction, a
random centre of mass), and near-threshold ones: random 3-finger grasps with one friction
coefficient for all fingers, bisected (40 steps on mu in [0, 3]) to the friction at which the
closure LP's optimum t* reaches evaluate_wrenches' tolerance 1e-6 (t* from the compiled
simplex's checked combinations), then moved a relative +-1e-2, 1e-4, 1e-6 or 1e-9 from it.
Their wrenches are those of ``primitive_wrenches(Grasp(...), 8)`` (built for all grasps at
once by ``batch_wrenches``; test/test_core_closure_fast.py compares the two).

Identity: every grasp's decision by ``closure_decisions`` is compared with the LP's: the
decision of ``evaluate_wrenches`` on the qhull and HiGHS path (``oracle_path``) where it agrees
with the certificate, the closure LP solved in rational arithmetic (``bench.exact_lp``) where
they differ or no certificate decides. Speed: on a
sample of each row, ``closure_decisions`` with its default exact test (``evaluate_wrenches``
for the undecided sets) against ``scipy.optimize.linprog`` (HiGHS) on each grasp's closure LP
(``bench.baselines.closure_lp``), in the same process.

Run it through ``make bench`` (bench/run.py) or alone: ``python -m bench.bench_closure
[--grasps N]``.
"""

from __future__ import annotations

import argparse
import time

from bench.baselines import closure_lp
from bench.exact_lp import exact_margin
from grasp_planner.core import Contact, evaluate_wrenches, Grasp
from grasp_planner.core._fast_hull import KERNELS, oracle_path
from grasp_planner.core._perturb import PerturbedArrays
from grasp_planner.core._robust_fast import batch_wrenches
from grasp_planner.core.closure_fast import (
    certified_margins,
    closure_decisions,
    IN_CLOSURE,
    UNDECIDED,
)
from grasp_planner.core.contact import default_tangent
from grasp_planner.core.quality import _closure_margin
import numpy as np

#: Grasps in a full run: a quarter random with 3 fingers, a quarter with 4, half near the
#: threshold (an eighth at each offset).
GRASPS = 100_000
#: Grasps per row whose batched decisions are timed (with the exact test where undecided).
TIMED = 1000
#: Grasps per row on which the linprog baseline is timed.
BASELINE = 300
#: Grasps per row solved in exact rational arithmetic (bench.exact_lp) and by HiGHS alone.
EXACT = 100
#: Relative offsets of the friction from the threshold, in pairs -x, +x.
OFFSETS = (1e-2, 1e-4, 1e-6, 1e-9)
#: The closure LP tolerance of evaluate_wrenches (DEFAULT_TOLERANCES.closure).
LP_TOLERANCE = 1e-6
#: Cone edges per contact.
EDGES = 8


def random_arrays(rng: np.random.Generator, count: int, fingers: int) -> PerturbedArrays:
    """Return contact arrays of ``count`` random grasps (centre of mass moved to the origin)."""
    outward = rng.normal(size=(count, fingers, 3))
    outward /= np.linalg.norm(outward, axis=-1, keepdims=True)
    tilt = rng.normal(size=(count, fingers, 3))
    tilt -= np.sum(tilt * outward, axis=-1, keepdims=True) * outward
    tilt *= rng.uniform(-1.0, 1.0, (count, fingers, 1)) / np.linalg.norm(
        tilt, axis=-1, keepdims=True)
    normals = tilt - outward
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    center = 0.2 * rng.uniform(-1.0, 1.0, (count, 1, 3)) / np.sqrt(3.0)
    tangents = np.array([[default_tangent(n) for n in grasp] for grasp in normals])
    friction = rng.uniform(0.1, 1.2, (count, fingers))
    return PerturbedArrays(outward - center, normals, tangents, friction)


def nominal(fingers: int) -> Grasp:
    """Return a grasp of ``fingers`` hard fingers with its centre of mass at the origin."""
    contacts = [Contact(np.eye(3)[i % 3], -np.eye(3)[i % 3], 0.5) for i in range(fingers)]
    return Grasp(contacts, np.zeros(3))


def grasp_of(arrays: PerturbedArrays, index: int) -> Grasp:
    """Return grasp ``index`` of the arrays as a Grasp (the tests compare its wrenches)."""
    contacts = [Contact(arrays.positions[index, i], arrays.normals[index, i],
                        float(arrays.friction[index, i]), tangent=arrays.tangents[index, i])
                for i in range(arrays.positions.shape[1])]
    return Grasp(contacts, np.zeros(3))


def wrenches_of(arrays: PerturbedArrays, friction: np.ndarray = None) -> np.ndarray:
    """Return (S, 8 fingers, 6) primitive wrenches, friction (S,) for all fingers if given."""
    if friction is not None:
        shape = arrays.positions.shape[:2]
        arrays = PerturbedArrays(arrays.positions, arrays.normals, arrays.tangents,
                                 np.broadcast_to(np.asarray(friction)[:, None], shape).copy())
    return batch_wrenches(nominal(arrays.positions.shape[1]), arrays, EDGES)[0]


def inside(wrenches: np.ndarray) -> np.ndarray:
    """Tell, per set, whether a checked combination puts t* above the LP tolerance."""
    codes, margins = certified_margins(wrenches)
    return (codes == IN_CLOSURE) | ((codes == UNDECIDED) & (margins > LP_TOLERANCE))


def thresholds(rng: np.random.Generator, count: int) -> tuple[PerturbedArrays, np.ndarray]:
    """Return ``count`` random 3-finger grasps and the friction of their LP threshold."""
    names = ('positions', 'normals', 'tangents', 'friction')
    parts: list[list[np.ndarray]] = [[] for _ in names]
    found = 0
    while found < count:
        arrays = random_arrays(rng, 2 * count, 3)
        closed = np.flatnonzero(inside(wrenches_of(arrays, np.full(2 * count, 3.0))))
        closed = closed[:count - found]
        for part, name in zip(parts, names):
            part.append(getattr(arrays, name)[closed])
        found += closed.size
    bases = PerturbedArrays(*(np.concatenate(part) for part in parts))
    low, high = np.zeros(count), np.full(count, 3.0)
    for _ in range(40):
        middle = 0.5 * (low + high)
        closed = inside(wrenches_of(bases, middle))
        high = np.where(closed, middle, high)
        low = np.where(closed, low, middle)
    return bases, high


def measure(wrenches: np.ndarray) -> dict[str, float]:
    """Compare the certificates with the LP on every set; time a sample of them."""
    codes, margins = certified_margins(wrenches)
    with oracle_path():
        # The qhull and HiGHS oracle: evaluate_wrenches as it was before the compiled paths.
        highs = np.array([evaluate_wrenches(w).force_closure for w in wrenches])
    certified = codes != UNDECIDED
    disagree = certified & ((codes == IN_CLOSURE) != highs)
    # The LP solved exactly decides where the certificate and HiGHS differ, and for the sets
    # no certificate decides.
    truth = highs.copy()
    for index in np.flatnonzero(disagree | ~certified):
        truth[index] = bool(exact_margin(unit_of(wrenches[index])) > LP_TOLERANCE)
    expected = np.array([evaluate_wrenches(w).force_closure for w in wrenches])
    decided = np.where(codes == UNDECIDED, expected, codes == IN_CLOSURE)
    assert np.array_equal(decided, closure_decisions(wrenches, lambda s: bool(expected[s])))
    wrong = int(np.count_nonzero(decided != truth))
    sample = wrenches[:TIMED]
    closure_decisions(sample[:4])
    start = time.perf_counter()
    closure_decisions(sample)
    fast = (time.perf_counter() - start) / len(sample)
    start = time.perf_counter()
    for w in wrenches[:BASELINE]:
        closure_lp(w)
    lp = (time.perf_counter() - start) / min(BASELINE, len(wrenches))
    return {'count': len(wrenches), 'closure': float(np.mean(truth)),
            'exact': int(np.count_nonzero(codes == UNDECIDED)),
            'exact_timed': int(np.count_nonzero(codes[:TIMED] == UNDECIDED)),
            'fast_us': 1e6 * fast, 'lp_us': 1e6 * lp, 'mismatches': wrong,
            'highs_differs': int(np.count_nonzero(decided != highs)),
            **against_exact(wrenches[:EXACT], codes[:EXACT], margins[:EXACT],
                            expected[:EXACT])}


def unit_of(wrenches: np.ndarray) -> np.ndarray:
    """Return a set divided by its largest wrench norm, as evaluate_wrenches normalizes it."""
    return wrenches / np.max(np.linalg.norm(wrenches, axis=1))


def against_exact(wrenches: np.ndarray, codes: np.ndarray, margins: np.ndarray,
                  expected: np.ndarray) -> dict[str, float]:
    """Compare the oracle, HiGHS's t*, the certificates and their t* with the exact LP."""
    oracle_wrong, certified_wrong, highs_error, simplex_error = 0, 0, 0.0, 0.0
    for w, code, margin, closure in zip(wrenches, codes, margins, expected):
        unit = unit_of(w)
        exact = exact_margin(unit)
        above = exact > LP_TOLERANCE
        oracle_wrong += int(closure != above)
        certified_wrong += int(code != UNDECIDED and (code == IN_CLOSURE) != above)
        highs_error = max(highs_error, abs(_closure_margin(unit) - float(exact)))
        if margin > 0.0:
            simplex_error = max(simplex_error, abs(margin - float(exact)))
    return {'sampled': len(wrenches), 'oracle_wrong': oracle_wrong,
            'certified_wrong': certified_wrong, 'highs_error': highs_error,
            'simplex_error': simplex_error}


def run(quick: bool = False, grasps: int = GRASPS) -> str:
    """
    Run the benchmark; return its markdown section, as bench/run.py expects.

    Parameters
    ----------
    quick : bool
        A few hundred grasps: checks that the script runs, not a measurement.
    grasps : int
        Grasps in all (a quarter random with 3 fingers, a quarter with 4, half near the
        threshold).

    """
    count = 320 if quick else int(grasps)
    KERNELS.wait()
    rng = np.random.default_rng(0)
    rows = [('random, 3 fingers', wrenches_of(random_arrays(rng, count // 4, 3))),
            ('random, 4 fingers', wrenches_of(random_arrays(rng, count // 4, 4)))]
    bases, high = thresholds(rng, max(1, count // (4 * len(OFFSETS))))
    for offset in OFFSETS:
        # Both sides of the threshold, interleaved, so that each timed sample has both.
        sets = np.stack([wrenches_of(bases, high * (1.0 - offset)),
                         wrenches_of(bases, high * (1.0 + offset))], axis=1)
        rows.append((f'near the threshold, +-{offset:.0e}', sets.reshape(-1, *sets.shape[2:])))
    lines = [
        '## Batched force closure decisions',
        '',
        '`closure_decisions(wrenches)` on (S, N, 6) batches of primitive wrenches (m = 8): '
        'a compiled simplex per set whose answer is checked against the wrenches (Farkas '
        'plane, dual bound or a certified positive combination; far from the LP tolerance '
        '1e-6 with margins of 10 times it, near it with rigorous bounds on t*, rounding '
        'included, at least 1e-11 from it), `evaluate_wrenches` where no check is '
        'conclusive. Near the threshold: 3-finger grasps, one friction for all fingers, '
        'bisected to where the closure LP optimum t* reaches the tolerance 1e-6 of '
        '`evaluate_wrenches` (its closure threshold), then moved a relative -x and +x (half '
        'the row each). Identity, on every grasp: the decision of `closure_decisions` against '
        'the LP, that is the qhull and HiGHS `evaluate_wrenches` (`oracle_path`, the '
        'algorithm before the compiled paths) where the two agree, and the closure LP solved '
        'in rational arithmetic on the same float data (`bench.exact_lp`: no rounding, no '
        'tolerance; t* > 1e-6) wherever they differ and wherever no certificate decides. '
        'Speed: `closure_decisions` with its exact test on the first '
        f'{TIMED} grasps of each row against `scipy.optimize.linprog` (HiGHS) on the closure '
        f'LP of each of the first {BASELINE} (`bench.baselines.closure_lp`), same process. '
        f'Command: `.venv/bin/python -m bench.bench_closure --grasps {count}` (or '
        '`make bench`).',
        '',
        '| grasps | count | in closure | left to the exact test | differing from HiGHS | '
        'decisions differing from the LP | batched [us/grasp] | linprog [us/grasp] | ratio |',
        '|---|---|---|---|---|---|---|---|---|',
    ]
    total, wrong, slow, exact_lines = 0, 0, [], []
    for name, wrenches in rows:
        result = measure(wrenches)
        exact_lines.append(
            f"| {name} | {result['sampled']} | {result['oracle_wrong']} | "
            f"{result['highs_error']:.1e} | {result['simplex_error']:.1e} | "
            f"{result['certified_wrong']} |")
        total += result['count']
        wrong += result['mismatches']
        ratio = result['lp_us'] / result['fast_us']
        if ratio < 100.0:
            slow.append(name)
        lines.append(
            f"| {name} | {result['count']} | {result['closure']:.2f} | {result['exact']} | "
            f"{result['highs_differs']} | {result['mismatches']} | {result['fast_us']:.1f} | "
            f"{result['lp_us']:.0f} | {ratio:.0f} |")
    met = not wrong and not slow and total >= 100_000
    lines += ['', f'{total} grasps, {wrong} decisions differing from the LP.', '',
              'Issue 18, target 2 (at least 100x linprog per grasp, identical decisions on '
              f"100,000 random and near-threshold grasps): **{'met' if met else 'not met'}**"
              + ('' if not slow else f" (below 100x: {', '.join(slow)})") + '.', '',
              "\"Differing from HiGHS\" counts the grasps where HiGHS's t* is on the wrong side "
              'of 1e-6: HiGHS accepts a primal infeasibility of 1e-7, and near the threshold its '
              't* exceeds the exact one by up to the largest difference in the table below. '
              '`evaluate_wrenches` itself now takes the same near-threshold certificates '
              '(docs/core.md), so it decides those grasps as the exact LP does.', '',
              f'On the first {EXACT} grasps of each row, every decision against the exact LP: '
              "`evaluate_wrenches`' (compiled path), the certificates', and the t* that HiGHS "
              "alone reports (`quality._closure_margin`, evaluate_wrenches' LP where no "
              "certificate decides) and the compiled simplex's checked t* "
              '(`certified_margins`, where it has one) against the exact t*.', '',
              '| grasps | sampled | evaluate_wrenches decisions differing from the exact LP | '
              'largest abs(HiGHS t* - exact t*) | largest abs(simplex t* - exact t*) | '
              'certificates contradicting the exact LP |',
              '|---|---|---|---|---|---|', *exact_lines, '']
    return '\n'.join(lines)


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--grasps', type=int, default=GRASPS)
    parser.add_argument('--quick', action='store_true')
    arguments = parser.parse_args()
    print(run(arguments.quick, arguments.grasps))

"""
The compiled wrench hull and closure LP of :func:`grasp_planner.core.quality.evaluate_wrenches`.

:func:`hull_metrics` gives epsilon, the weakest direction, the volume and the facet count of
the hull of normalized wrenches from :mod:`grasp_planner.core._hull_kernel` (an incremental
hull of a joggled copy, the metrics on the original points), and :func:`closure_margin` the
closure LP's optimum from the compiled simplex of :mod:`grasp_planner.core._closure_lp`. Both
return None when they cannot vouch for their answer, and evaluate_wrenches then takes the qhull
and HiGHS path, which stays the oracle of the tests:

- the hull: a failure status of the kernel (a flat set, a horizon that does not close, too
  many facets), a nearest hyperplane that some original point lies above by more
  than :data:`SUPPORT_TOLERANCE`, a radius below :data:`MIN_RADIUS` (near the boundary, where
  qhull's hull tolerance decides), a volume that is not finite and positive;
- the LP: any set that the simplex's certificates do not decide (a margin certified to be
  far above the LP tolerance, or a Farkas vector with a margin; near the tolerance, rigorous
  bounds on t* at least 1e-11 from it: :data:`CLOSURE_THRESHOLD`); those answers are t* to
  roundoff, or 0.0 for an infeasible LP, where HiGHS's t* may be up to its primal tolerance
  off near the threshold.

The joggle is a fixed array per shape (seeded uniform noise of size :data:`JOGGLE`), so the
answers depend on the input only, never on the machine. The kernels are numba code cached on
disk, loaded on a background thread that the first evaluation (or
:func:`grasp_planner.core.load_force_kernel`, which a planner calls at start-up) starts: about
1 s from the cache, about 20 s when it compiles them (once per installation and change of the
kernels). Until then, and for good when numba cannot load them, every call takes the oracle
path, whose answers agree to roundoff (``num_facets`` is qhull's count then, and a tie between
facets may pick another weakest direction). The same thread then loads the search's compiled
bounds (:mod:`grasp_planner.core._search_kernel`, :meth:`_Kernels.search`; about 10 s more
when it compiles), whose oracles are the numpy bounds of
:mod:`grasp_planner.core.search_bounds`.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
import functools
import math
import threading
from typing import Any, Iterator, Optional

from grasp_planner.core._typing import FloatArray
import numpy as np

#: Size of the joggle, relative to the wrench scale (every coordinate moves by at most this).
JOGGLE = 1e-10
#: Seed of the joggle's generator (numpy's PCG64: the same numbers on every machine).
JOGGLE_SEED = 20261222
#: Relative distance by which an original point may lie above the nearest hyperplane found.
SUPPORT_TOLERANCE = 1e-12
#: Smallest relative radius the compiled hull reports; below it qhull decides (the hull
#: tolerance of evaluate_wrenches is 1e-12). The hull's distances carry an absolute error of
#: a few 1e-16 (relative to the scale), which below 1e-6 could exceed 1e-9 of epsilon.
MIN_RADIUS = 1e-6
#: Smallest pivot ratio (smallest over largest pivot) of a facet's original vertices for its
#: hyperplane to count for epsilon: a flat facet (coplanar original points) spans none.
WELL_CONDITIONED = 1e-8
#: Limit on the facets of a hull (beyond it: qhull).
MAX_FACETS = 2_000_000

#: The closure certificates' margins (as in :mod:`grasp_planner.core.closure_fast`).
_DECISIVE_MARGIN = 1e-5
_MAX_ZERO_MARGIN = 1e-8
_MAX_RESIDUAL = 1e-10
_MIN_CERTIFIED_RADIUS = 1e-8
#: evaluate_wrenches' closure LP tolerance (``DEFAULT_TOLERANCES.closure``; a test checks they
#: agree), at which the simplex's near-threshold certificates decide.
CLOSURE_THRESHOLD = 1e-6


@dataclass(frozen=True, eq=False)
class HullMetrics:
    """Metrics of the hull of normalized wrenches (relative units: scale them back)."""

    epsilon: float
    normal: FloatArray
    volume: float
    facets: int


class _Kernels:
    """
    The compiled hull and LP, loaded once per process on a background thread.

    Loading imports numba (which importing the core must not) and loads the kernels from
    numba's cache or compiles them, then runs each once on a small set. Until that is done
    :meth:`get` returns no kernels and evaluate_wrenches takes the qhull and HiGHS path (the
    same answers to roundoff), as ForceOptimizer solves with Clarabel while its kernel loads,
    so that a first plan never waits for a compiler. :meth:`wait` waits for them. The counts
    of fallbacks by reason are the only other state: diagnostics, never an input to an answer.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._hull: Any = None
        self._lp: Any = None
        self._search: Any = None
        self._search_ready = threading.Event()
        self.error: Optional[BaseException] = None
        self.search_error: Optional[BaseException] = None
        self.fallbacks: dict[str, int] = {}

    def get(self) -> tuple[Any, Any]:
        """Return (hull kernel module, LP kernel module), or (None, None) until they load."""
        if self._ready.is_set():
            return self._hull, self._lp
        self.start()
        return None, None

    def search(self) -> Any:
        """Return the search's refinement kernel module, or None until it loads."""
        if self._search_ready.is_set():
            return self._search
        self.start()
        return None

    def wait(self, timeout: Optional[float] = None) -> bool:
        """Start loading if needed and wait for it; True when the kernels are usable."""
        self.start()
        return self._ready.wait(timeout) and self._hull is not None

    def wait_search(self, timeout: Optional[float] = None) -> bool:
        """Start loading if needed and wait for the search kernel; True when it is usable."""
        self.start()
        return self._search_ready.wait(timeout) and self._search is not None

    def start(self) -> None:
        """Start loading the kernels on their thread (once per process)."""
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._load, daemon=True,
                                                name='grasp_planner_wrench_hull')
                self._thread.start()

    def _load(self) -> None:
        try:
            from grasp_planner.core import _closure_lp, _hull_kernel

            # One call each compiles (or loads) every function they reach.
            unit = np.vstack([np.eye(6), -np.eye(6)])
            _hull_kernel.hull_metrics(unit + joggle(12, 6), unit, WELL_CONDITIONED, MAX_FACETS,
                                      _hull_kernel.workspace(64, 6))
            _closure_lp.decide_batch(unit[np.newaxis], np.array([12.0]), np.ones(1),
                                     _DECISIVE_MARGIN, _MAX_ZERO_MARGIN, _MAX_RESIDUAL,
                                     _MIN_CERTIFIED_RADIUS, CLOSURE_THRESHOLD)
            self._hull, self._lp = _hull_kernel, _closure_lp
        except Exception as error:  # noqa: B902 - numba and its compiler raise anything
            self.error = error
        finally:
            self._ready.set()
        try:
            from grasp_planner.core import _search_kernel

            # One call each, with the argument types the search passes, compiles (or loads)
            # every function they reach.
            blocks = np.vstack([np.eye(6), -np.eye(6)]).reshape(3, 4, 6)
            _search_kernel.refine(blocks.reshape(1, 12, 6), np.ones((1, 1, 6)), np.ones(1),
                                  np.full(1, -1.0), np.array([0.03, 0.001]), 2)
            _search_kernel.initial_bounds(np.ones((3, 2)), np.ones((3, 3)),
                                          np.ones((3, 3, 2)), np.ones((3, 3, 6)), blocks,
                                          np.array([[0, 1, 2]], dtype=np.intp), 1)
            _search_kernel.pair_directions(blocks, np.zeros(1, dtype=np.intp),
                                           np.ones(1, dtype=np.intp))
            self._search = _search_kernel
        except Exception as error:  # noqa: B902 - numba and its compiler raise anything
            self.search_error = error
        finally:
            self._search_ready.set()

    def count(self, reason: str) -> None:
        """Count one fallback to the oracle path."""
        with self._lock:
            self.fallbacks[reason] = self.fallbacks.get(reason, 0) + 1


#: The kernels of the process.
KERNELS = _Kernels()


@contextlib.contextmanager
def oracle_path() -> Iterator[None]:
    """
    Make evaluate_wrenches take the qhull and HiGHS path inside the block (benchmarks, tests).

    The search's bound refinement takes its numpy code there too. Not thread-safe: it swaps
    the kernels of the process for none while the block runs.
    """
    saved = KERNELS.get, KERNELS.search
    KERNELS.get = lambda: (None, None)  # type: ignore[method-assign]
    KERNELS.search = lambda: None  # type: ignore[method-assign]
    try:
        yield
    finally:
        KERNELS.get, KERNELS.search = saved  # type: ignore[method-assign]


@functools.lru_cache(maxsize=64)
def joggle(count: int, dim: int) -> FloatArray:
    """Return the fixed (count, dim) joggle, uniform in [-JOGGLE, JOGGLE] (read-only)."""
    noise = np.random.default_rng([JOGGLE_SEED, count, dim]).uniform(-1.0, 1.0, (count, dim))
    noise *= JOGGLE
    noise.setflags(write=False)
    return noise


def hull_metrics(unit: FloatArray, need_epsilon: bool,
                 max_facets: Optional[int] = None) -> Optional[HullMetrics]:
    """
    Metrics of conv(unit) for (N, n) wrenches of largest norm 1 spanning R^n affinely.

    Parameters
    ----------
    unit : (N, n) float
        The normalized wrenches.
    need_epsilon : bool
        The caller uses epsilon (a closure grasp): radii below :data:`MIN_RADIUS` and an
        unsupported nearest hyperplane fall back; otherwise only the volume is checked.
    max_facets : int, optional
        Facet limit of the hull (beyond it: None); :data:`MAX_FACETS` when omitted.

    Returns
    -------
    HullMetrics or None
        None when the kernel is unavailable or its answer fails a check (counted in
        ``KERNELS.fallbacks``).

    """
    metrics = nearest_facet(unit, need_epsilon, max_facets)
    if metrics is not None and need_epsilon and not metrics.epsilon > MIN_RADIUS:
        KERNELS.count('radius')
        return None
    return metrics


def nearest_facet(unit: FloatArray, supported: bool = True,
                  max_facets: Optional[int] = None) -> Optional[HullMetrics]:
    """
    Metrics of conv(unit) as :func:`hull_metrics`, epsilon of either sign (no radius check).

    With ``supported`` the nearest hyperplane has passed the support check, so a negative
    epsilon is a certified separation of the origin by ``-epsilon``. None as for
    :func:`hull_metrics`.
    """
    kernel, _ = KERNELS.get()
    if kernel is None:
        KERNELS.count('not loaded')
        return None
    points = np.ascontiguousarray(unit, dtype=np.float64)
    count, dim = points.shape
    jogged = points + joggle(count, dim)
    status, epsilon, normal, volume, facets, excess, _, work = kernel.hull_metrics(
        jogged, points, WELL_CONDITIONED, MAX_FACETS if max_facets is None else max_facets,
        _workspace(kernel, count, dim))
    _keep_workspace(work)
    if status != kernel.OK:
        KERNELS.count(f'status {int(status)}')
        return None
    if not (math.isfinite(volume) and volume > 0.0 and facets >= dim + 1):
        KERNELS.count('volume')
        return None
    if supported and not excess <= SUPPORT_TOLERANCE:
        KERNELS.count('support')
        return None
    normal.setflags(write=False)
    return HullMetrics(float(epsilon), normal, float(volume), int(facets))


def closure_margin(unit: FloatArray) -> Optional[float]:
    """
    Return the closure LP's optimum t* where the compiled simplex certifies it, else None.

    Returns t* (to roundoff) for a set certified in closure, with a margin far above the LP
    tolerance or with rigorous bounds above it near it; 0.0 for a set whose LP a Farkas
    vector proves infeasible; t* (to roundoff, at least 0) for a set whose dual bound puts it
    far below the tolerance, or rigorously below it near it; None otherwise.
    """
    certified = _certify(unit)
    if certified is None:
        return None
    in_closure, bound = certified
    if in_closure:
        return float(min(bound, 1.0))
    return max(float(bound), 0.0)


def closure_certified(unit: FloatArray) -> Optional[bool]:
    """
    Return force closure where the compiled simplex certifies it, else None.

    True for a set certified in closure, False for one certified out of it (a Farkas plane,
    or a dual bound t* <= 1e-8, far below the LP tolerance 1e-6): the decision
    evaluate_wrenches makes, without the LP solve it would still run for the margin's value.
    """
    certified = _certify(unit)
    return None if certified is None else certified[0]


def _certify(unit: FloatArray) -> Optional[tuple[bool, float]]:
    """Run the compiled simplex on one set: (in closure, its bound) if certified, else None."""
    _, lp = KERNELS.get()
    if lp is None:
        return None
    points = np.ascontiguousarray(unit, dtype=np.float64)[np.newaxis]
    size = float(points.shape[1])
    try:
        codes, bounds = lp.decide_batch(points, np.array([size]), np.ones(1), _DECISIVE_MARGIN,
                                        _MAX_ZERO_MARGIN, _MAX_RESIDUAL, _MIN_CERTIFIED_RADIUS,
                                        CLOSURE_THRESHOLD)
    except np.linalg.LinAlgError:
        # A basis singular to machine precision (numba's solve raises): not certified.
        return None
    if codes[0] == lp.IN_CLOSURE:
        return True, float(bounds[0])
    if codes[0] == lp.NOT_IN_CLOSURE:
        return False, float(bounds[0])
    return None


#: The hull's work arrays of each thread, reused from call to call (fresh arrays of a few
#: hundred kB cost more in page faults than the build itself at 50 wrenches).
_WORK = threading.local()
#: Largest work arrays (in facets) a thread keeps between calls: about 23 MB in 6D.
KEPT_FACETS = 1 << 16


def _workspace(kernel: Any, count: int, dim: int) -> Any:
    """Return this thread's work arrays for a hull of ``count`` points in ``dim`` dimensions."""
    work = getattr(_WORK, 'arrays', None)
    if work is None or work[0].shape[1] != dim:
        work = kernel.workspace(4 * (dim + 1) + 16 * count, dim)
    return work


def _keep_workspace(work: Any) -> None:
    """Keep the work arrays a build returned for this thread's next one, unless too large."""
    _WORK.arrays = work if work[0].shape[0] <= KEPT_FACETS else None

"""
The ROS-free planning state and logic of the grasp_planner node.

:class:`GraspPlanner` holds the latest inputs (object pose, candidates in the object frame,
external wrench) and the parameter snapshot, and turns them into a :class:`PlanResult`: the
force-closure grasps ranked by the planning pipeline (:mod:`grasp_planner.planning.pipeline`),
each with its grasp frame and its contact force solution. It keeps a
:class:`~grasp_planner.core.ForceOptimizer` per ranked grasp, so a new external wrench is
answered by :meth:`GraspPlanner.reoptimize` without re-ranking, and it caches the ranking
(:mod:`grasp_planner.planning.ranking_cache`), which depends on the candidates, the object
model and the ranking parameters only (not on the object pose: candidates live in the object
frame).

An object model (:class:`~grasp_planner.core.mesh.ObjectModel`, from a mesh) gives the centre
of mass, the mass (when ``object_mass`` is 0) and the torque scale (when ``torque_scale`` is
0), and candidates sampled on its surface until candidates arrive from a topic.

Work is bounded before the search: at most ``max_combinations`` combinations
``C(candidates, fingers)``. The search (and the robust scoring) checks ``planning_timeout``
as it goes and stops once it is exceeded (status ``timeout``, nothing published); a plan whose
best grasp has no feasible contact forces is discarded too.

The inputs, their store and their pure functions are in :mod:`grasp_planner.planning.inputs`,
the result types in :mod:`grasp_planner.planning.results`, the planning thread
(:class:`~grasp_planner.planning.worker.PlanningWorker`) in :mod:`grasp_planner.planning.worker`;
this module re-exports their names, which the node imports from here.

No rclpy or message package; times are integer nanoseconds of the node's clock. Conventions
(units, frames, wrench order) are those of :mod:`grasp_planner.core`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import logging
import math
import threading
import time
from typing import Any, Optional

from grasp_planner.core import (
    force_kernel_state,
    ForceOptimizer,
    ForceSolution,
    GraspPlannerError,
    load_force_kernel,
    SearchCancelled,
    SolverError,
)
from grasp_planner.core._typing import ArrayLike
from grasp_planner.core.mesh import ObjectModel
from grasp_planner.planning.bandit import BanditSession, GraspBandit
from grasp_planner.planning.force_targets import stable_first
from grasp_planner.planning.inputs import (  # noqa: F401 - re-exported
    build_object_model,
    CandidateSet,
    DEFAULT_OBJECT_MASS,
    external_wrench_in_object_frame,
    ExternalWrench,
    LatestInputs,
    mesh_file_size_limit,
    MODEL_PARAMETERS,
    ModelSource,
    newest_stamp,
    object_mass_of,
    ObjectPose,
    stale_message,
    stale_reason,
    STANDARD_GRAVITY,
)
from grasp_planner.planning.parameters import GraspPlannerParameters
from grasp_planner.planning.pipeline import (  # noqa: F401 - re-exported
    ANTIPODAL_ATTEMPTS_PER_PAIR,
    automatic_torque_scale,
    contacts_with_parameters,
    evaluates_robustness,
    ROBUST_SEED,
    sample_model_candidates,
    solve_forces,
    uncertainty_of,
)
from grasp_planner.planning.ranking_cache import (  # noqa: F401 - re-exported
    FORCE_PARAMETERS,
    RANKING_PARAMETERS,
    RankingCache,
)
from grasp_planner.planning.results import (  # noqa: F401 - re-exported
    EXTRA_SCORE_COLUMNS,
    PlanKind,
    PlannedGrasp,
    PlanResult,
    PlanStatus,
    ROBUST_SCORE_COLUMNS,
)
from grasp_planner.planning.worker import EventCounter, PlanningWorker  # noqa: F401
import numpy as np

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class _ModelCandidates:
    """Candidates sampled on one object model for one sampling key."""

    model: ObjectModel
    key: tuple[object, ...]
    candidates: CandidateSet


@dataclass(frozen=True, eq=False)
class _Serving:
    """The last PLANNED result with its best grasp's optimizer: what a new wrench re-solves."""

    result: PlanResult
    optimizer: ForceOptimizer
    inputs: tuple[object, ...]

    @property
    def params(self) -> GraspPlannerParameters:
        return self.inputs[0]  # type: ignore[return-value]

    @property
    def model(self) -> Optional[ObjectModel]:
        return self.inputs[3]  # type: ignore[return-value]


class GraspPlanner(LatestInputs):
    """
    Latest inputs and parameters, and the planning logic of the node (no ROS).

    Parameters
    ----------
    params : the parameter snapshot
    center_of_mass : (3,) float [m] in the object frame without an object model; the
        object-frame origin by default (an object model gives its own)
    bandit_seed : seed of the bandit's Thompson draws; None draws one from the OS

    The inputs' setters are those of :class:`~grasp_planner.planning.inputs.LatestInputs`.
    Setters, :meth:`plan` and :meth:`reoptimize_last` may be called from different threads:
    inputs are guarded by a lock, planning is serialized, and the force optimizers solve one
    at a time.

    """

    def __init__(self, params: GraspPlannerParameters,
                 center_of_mass: Optional[ArrayLike] = None,
                 bandit_seed: Optional[int] = None) -> None:
        super().__init__(params, center_of_mass)
        self._plan_lock = threading.RLock()
        self._solve_lock = threading.Lock()
        self._cache = RankingCache()
        # The servable plans by plan_serial: the newest, and the one before it until the node
        # has published the newest (reoptimize_last serves the published one).
        self._servings: dict[int, _Serving] = {}
        self._serial = 0
        self._best_index = 0
        self._model_candidates: Optional[_ModelCandidates] = None
        self._bandit_seed = bandit_seed
        self._bandit: Optional[BanditSession] = None
        try:  # start loading the force optimizers' compiled kernel on its own thread
            load_force_kernel(0.0)
        except SolverError:
            pass  # still loading (or unavailable: the first plan finds out)

    def bandit(self) -> BanditSession:
        """
        Return the bandit session, opening it (and loading bandit_state_file) on first use.

        Raises
        ------
        BanditStateError
            when bandit_state_file exists but is corrupt or foreign.

        """
        with self._lock:
            params = self._params
            if self._bandit is None:
                bandit = GraspBandit(prior_strength=params.bandit_prior_strength,
                                     state_file=params.bandit_state_file or None)
                self._bandit = BanditSession(bandit, np.random.default_rng(self._bandit_seed))
            self._bandit.bandit.prior_strength = params.bandit_prior_strength
            return self._bandit

    def record_outcome(self, success: bool) -> str:
        """
        Apply a grasp outcome to the bandit's committed choice (the published best grasp).

        Returns
        -------
        'recorded', or why it was ignored: 'bandit_disabled', 'no_pending_grasp' (no grasp
        published since the last outcome)

        Raises
        ------
        BanditStateError
            when the state file cannot be written (the outcome is kept in memory).

        """
        if not self._params.bandit_enabled:
            return 'bandit_disabled'
        return 'recorded' if self.bandit().report(success) is not None else 'no_pending_grasp'

    def _forget_plans(self) -> None:
        self._servings = {}

    def _candidate_set(self, params: GraspPlannerParameters, topic: Optional[CandidateSet],
                       model: Optional[ObjectModel]) -> Optional[CandidateSet]:
        """Return the topic candidates, else those sampled on the model (cached), else None."""
        if topic is not None or model is None or params.mesh_candidates == 0:
            return topic
        if self.candidates_rejected:
            return None
        two = params.fingers == 2
        key = (params.mesh_candidates, params.mesh_seed, two,
               params.friction_coefficient if two else None)
        cached = self._model_candidates
        if cached is not None and cached.model is model and cached.key == key:
            return cached.candidates
        candidates = CandidateSet(sample_model_candidates(model, params), 0, False,
                                  'object_model')
        self._model_candidates = _ModelCandidates(model, key, candidates)
        return candidates

    def _inputs_and_candidates(self) -> tuple[
            GraspPlannerParameters, Optional[ObjectPose], Optional[CandidateSet],
            Optional[ExternalWrench], Optional[ObjectModel], str]:
        """Return the latest inputs with the candidates to plan on, and an error or ''."""
        params, pose, topic, external, model = self._inputs()
        try:
            return params, pose, self._candidate_set(params, topic, model), external, model, ''
        except GraspPlannerError as error:
            return params, pose, None, external, model, str(error)

    def plan(self, now_ns: int) -> PlanResult:
        """
        Rank the grasps of the latest inputs and optimize their contact forces.

        Parameters
        ----------
        now_ns : the node's clock [ns]; 0 (sim time before the first /clock) skips the age
            checks

        Returns
        -------
        PlanResult; PLANNED with the grasps best first (possibly none), or another status with
        a reason and no grasps

        """
        with self._plan_lock:
            # Sampling candidates on a new object model is done once, outside the timing.
            params, pose, candidates, external, model, error = self._inputs_and_candidates()
            start = time.perf_counter()
            if error:
                return self._not_planned(PlanStatus.FAILED, 'model_sampling', start, pose,
                                         f'sampling candidates on the object model failed: '
                                         f'{error}')
            result = self._plan(params, pose, candidates, external, model, now_ns, start)
            result = replace(result, planning_time=time.perf_counter() - start)
            servings: dict[int, _Serving] = {}
            if result.status is PlanStatus.PLANNED:
                self._serial += 1
                result = replace(result, plan_serial=self._serial)
                ranking = self._cache.last
                if (result.grasps and ranking is not None
                        and len(ranking.optimizers) == len(result.grasps)):
                    servings[self._serial] = _Serving(
                        result, ranking.optimizers[self._best_index],
                        (params, pose, candidates, model))
            with self._lock:
                # A plan that did not succeed stops the serving of the earlier ones.
                if result.status is PlanStatus.PLANNED and self._serial - 1 in self._servings:
                    servings[self._serial - 1] = self._servings[self._serial - 1]
                self._servings = servings
            return result

    def reoptimize(self, now_ns: int) -> PlanResult:
        """
        Re-solve the best grasp's contact forces for the latest external wrench.

        Falls back to :meth:`plan` when the parameters, the pose, the candidates or the object
        model changed since the last PLANNED result (or there is none).

        Returns
        -------
        PlanResult of kind REOPTIMIZE (the same grasps, the best one with new forces), or the
        result of :meth:`plan`

        """
        with self._plan_lock:
            params, pose, candidates, external, model, _ = self._inputs_and_candidates()
            serving = self._servings.get(self._serial)
            if (serving is None or pose is None
                    or (params, pose, candidates, model) != serving.inputs):
                return self.plan(now_ns)
            result = self._resolve(serving, params, pose, candidates, external, model, now_ns)
            self._keep(serving, result)
            return result

    def reoptimize_last(self, now_ns: int, plan_serial: int) -> Optional[PlanResult]:
        """
        Re-solve a plan's best grasp for the latest external wrench, without planning.

        For the wrench callback: it never waits for a running plan. It serves the PLANNED
        result numbered ``plan_serial`` (the one the node published) while it is the newest
        plan or the one before it, and while the parameters and the object model are those
        it was planned with, even when a newer pose or candidate set has arrived (its plan is
        then on its way and replaces this one once published); the wrench is taken to the
        object frame with the latest pose. After a plan that did not succeed, nothing is
        served.

        Parameters
        ----------
        now_ns : int
            The node's clock [ns]; 0 skips the age checks.
        plan_serial : int
            ``PlanResult.plan_serial`` of the plan to serve.

        Returns
        -------
        PlanResult of kind REOPTIMIZE, a STALE_INPUT, FAILED or FORCE_INFEASIBLE result for
        this wrench, or None when that plan is not served (then :meth:`reoptimize` is the way)

        """
        serving = self._servings.get(plan_serial)
        if serving is None:
            return None
        params, pose, candidates, external, model = self._inputs()
        if pose is None or params != serving.params or model is not serving.model:
            return None
        candidates = candidates if candidates is not None else serving.inputs[2]
        result = self._resolve(serving, params, pose, candidates, external, model, now_ns)
        return result if self._keep(serving, result) else None

    def _resolve(self, serving: _Serving, params: GraspPlannerParameters, pose: ObjectPose,
                 candidates: Any, external: Optional[ExternalWrench],
                 model: Optional[ObjectModel], now_ns: int) -> PlanResult:
        """Re-solve the served best grasp for ``external``: a REOPTIMIZE or a fault result."""
        start = time.perf_counter()
        stale = stale_reason(params, pose, candidates, external, now_ns)
        if stale:
            return self._not_planned(PlanStatus.STALE_INPUT, stale, start, pose,
                                     stale_message(params, stale))
        mass = object_mass_of(params, model)[0]
        applied = -external_wrench_in_object_frame(params, pose, external, mass)
        try:
            with self._solve_lock:
                solution = serving.optimizer.solve(applied)
        except GraspPlannerError as error:
            return self._not_planned(PlanStatus.FAILED, 'core_error', start, pose,
                                     f'force optimization failed: {error}')
        if not solution.ok:
            return self._infeasible(solution, start, pose)
        last = serving.result
        best = replace(last.grasps[0], force=solution)
        return replace(last, kind=PlanKind.REOPTIMIZE, grasps=(best,) + last.grasps[1:],
                       stamp_ns=newest_stamp(pose, candidates, external, now_ns),
                       object_pose=pose, applied_wrench=applied, object_mass=mass,
                       message=self._message(best, len(last.grasps)),
                       planning_time=time.perf_counter() - start)

    def _keep(self, serving: _Serving, result: PlanResult) -> bool:
        """
        Make a PLANNED re-solve of ``serving`` the served result of its plan.

        Returns False when that plan is no longer served (then the result is not kept), True
        otherwise.
        """
        serial = serving.result.plan_serial
        with self._lock:
            current = self._servings.get(serial)
            if current is None:
                return False
            if result.status is PlanStatus.PLANNED:
                self._servings = {**self._servings, serial: replace(current, result=result)}
            return True

    def _not_planned(self, status: PlanStatus, reason: str, start: float,
                     pose: Optional[ObjectPose], message: str = '', **extra: Any) -> PlanResult:
        return PlanResult(status, message=message or reason.replace('_', ' '), reason=reason,
                          object_pose=pose, planning_time=time.perf_counter() - start, **extra)

    def _infeasible(self, solution: ForceSolution, start: float, pose: Optional[ObjectPose],
                    **extra: Any) -> PlanResult:
        elapsed = time.perf_counter() - start
        status = getattr(solution.status, 'value', solution.status)
        return self._not_planned(PlanStatus.FORCE_INFEASIBLE, f'force_{status}', start, pose,
                                 f'best grasp force optimization {status} after {elapsed:.3g} s: '
                                 'no new contact wrenches', **extra)

    @property
    def force_kernel(self) -> str:
        """The compiled force kernel: 'loaded', 'loading' or 'unavailable' (never waits)."""
        return force_kernel_state()

    def _plan(self, params: GraspPlannerParameters, pose: Optional[ObjectPose],
              candidates: Optional[CandidateSet], external: Optional[ExternalWrench],
              model: Optional[ObjectModel], now_ns: int, start: float) -> PlanResult:
        if pose is None:
            return self._not_planned(PlanStatus.NO_OBJECT_POSE, 'no_object_pose', start, pose,
                                     'waiting for an object pose')
        if (candidates is None and model is not None and params.mesh_candidates > 0
                and self.candidates_rejected):
            return self._not_planned(
                PlanStatus.NO_CANDIDATES, 'candidates_rejected', start, pose,
                f'no usable candidates: the candidate message was rejected '
                f'({self.candidates_rejected}), and candidates sampled on the object model do '
                'not replace it')
        if candidates is None:
            return self._not_planned(PlanStatus.NO_CANDIDATES, 'no_candidates', start, pose,
                                     'waiting for contact candidates')
        stale = stale_reason(params, pose, candidates, external, now_ns)
        if stale:
            return self._not_planned(PlanStatus.STALE_INPUT, stale, start, pose,
                                     stale_message(params, stale))
        mass = object_mass_of(params, model)[0]
        count = len(candidates.contacts)
        combinations = math.comb(count, params.fingers) if count >= params.fingers else 0
        extra = {'object_mass': mass, 'candidates_source': candidates.source,
                 'combinations': combinations}
        if combinations > params.max_combinations:
            return self._not_planned(
                PlanStatus.TOO_MANY_COMBINATIONS, 'too_many_combinations', start, pose,
                f'{count} candidates give C({count}, {params.fingers}) = {combinations} '
                f'combinations, more than max_combinations {params.max_combinations}', **extra)
        applied = -external_wrench_in_object_frame(params, pose, external, mass)
        try:
            ranking = self._cache.rank(
                params, candidates, model, self._center_of_mass,
                lambda: time.perf_counter() - start > params.planning_timeout, pose)
            with self._solve_lock:
                solutions = solve_forces(ranking.optimizers, applied)
        except SearchCancelled:
            elapsed = time.perf_counter() - start
            return self._not_planned(PlanStatus.TIMEOUT, 'planning_timeout', start, pose,
                                     f'search stopped after {elapsed:.3g} s, more than '
                                     f'planning_timeout {params.planning_timeout:g} s',
                                     **extra)
        except GraspPlannerError as error:
            _LOG.debug('planning failed', exc_info=True)
            return self._not_planned(PlanStatus.FAILED, 'core_error', start, pose,
                                     f'planning failed: {error}', **extra)
        elapsed = time.perf_counter() - start
        if elapsed > params.planning_timeout:
            return self._not_planned(PlanStatus.TIMEOUT, 'planning_timeout', start, pose,
                                     f'planning took {elapsed:.3g} s, more than '
                                     f'planning_timeout {params.planning_timeout:g} s',
                                     **extra)
        center = self._center_of_mass if model is None else model.center_of_mass
        order = stable_first(ranking.grasps, solutions, center, params.fingertip_stiffness)
        if params.bandit_enabled and ranking.grasps:
            try:
                chosen = self.bandit().choose(ranking.grasps)  # type: ignore[arg-type]
            except GraspPlannerError as error:
                return self._not_planned(PlanStatus.FAILED, 'bandit_error', start, pose,
                                         f'bandit failed: {error}', **extra)
            order = [chosen] + [i for i in order if i != chosen]
        self._cache.last = ranking
        self._best_index = order[0] if order else 0
        grasps = tuple(PlannedGrasp(ranking.grasps[i], ranking.frames[i][0],
                                    ranking.frames[i][1], solutions[i]) for i in order)
        if grasps and not grasps[0].force_feasible:
            return self._infeasible(grasps[0].force, start, pose, **extra)
        message = (self._message(grasps[0], len(grasps)) if grasps else
                   f'no force-closure grasp of {params.fingers} among {count} candidates')
        return PlanResult(PlanStatus.PLANNED, PlanKind.PLAN, message,
                          newest_stamp(pose, candidates, external, now_ns), grasps, pose,
                          applied, ranking.torque_scale, hand=ranking.hand, **extra)

    @staticmethod
    def _message(best: PlannedGrasp, count: int) -> str:
        forces = ('contact forces optimal' if best.force_feasible else
                  f'best grasp force optimization {best.force.status.value}, '
                  'no contact wrenches')
        return f'{count} force-closure grasp{"s" if count != 1 else ""}; {forces}'

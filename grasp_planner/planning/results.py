"""
The outcome of a planning cycle: its status, its kind and the planned grasps.

:class:`PlanResult` is everything the node publishes after one cycle of
:class:`~grasp_planner.planning.planner.GraspPlanner`. No ROS.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
from typing import Optional, Union

from grasp_planner.core import ForceSolution, Grasp, RankedGrasp
from grasp_planner.core._typing import FloatArray
from grasp_planner.core.robust import RobustRankedGrasp
from grasp_planner.planning import hand_stage
from grasp_planner.planning.inputs import ObjectPose
import numpy as np

#: Columns of ``~/grasp_scores`` after the five it always begins with (docs/node.md).
EXTRA_SCORE_COLUMNS = ('force_feasible',)
#: Columns of ``~/grasp_scores`` after those, when the grasps were evaluated under the noise
#: model (a robust quality_metric or the bandit): P(force closure) and its 95% Wilson interval.
ROBUST_SCORE_COLUMNS = ('p_force_closure', 'p_low', 'p_high')


class PlanStatus(str, enum.Enum):
    """Outcome of a planning cycle; only PLANNED results are published."""

    #: The inputs were usable; the grasps (possibly none) are the answer.
    PLANNED = 'planned'
    #: No object pose received yet.
    NO_OBJECT_POSE = 'no_object_pose'
    #: No candidates received yet.
    NO_CANDIDATES = 'no_candidates'
    #: An input is older than max_input_age.
    STALE_INPUT = 'stale_input'
    #: Planning took longer than planning_timeout; the result was discarded.
    TIMEOUT = 'timeout'
    #: The core raised (a solver or qhull failure); the message says what.
    FAILED = 'failed'
    #: The best grasp's force optimization is infeasible or failed: no contact wrenches.
    FORCE_INFEASIBLE = 'force_infeasible'
    #: C(candidates, fingers) exceeds max_combinations: not searched (bounded work).
    TOO_MANY_COMBINATIONS = 'too_many_combinations'


class PlanKind(str, enum.Enum):
    """What a published result renews."""

    #: Every output: ranked grasps, contacts, scores, contact wrenches, markers.
    PLAN = 'plan'
    #: Only the best grasp's contact wrenches (a new external wrench, same grasps and pose).
    REOPTIMIZE = 'reoptimize'


@dataclass(frozen=True, eq=False)
class PlannedGrasp:
    """
    One ranked grasp with its frame and contact forces.

    ranked : the core's RankedGrasp (contact_indices, grasp in the object frame, quality, score),
        or a RobustRankedGrasp (the same fields and ``.robust``) when evaluated under the noise
        model
    frame_rotation : (3, 3) float, grasp frame axes in the object frame (core.frames)
    frame_origin : (3,) float [m], grasp frame origin in the object frame
    force : ForceSolution of this grasp against the plan's wrench
    """

    ranked: Union[RankedGrasp, RobustRankedGrasp]
    frame_rotation: FloatArray
    frame_origin: FloatArray
    force: ForceSolution

    @property
    def grasp(self) -> Grasp:
        """The Grasp (object frame)."""
        return self.ranked.grasp

    @property
    def force_feasible(self) -> bool:
        """True when the force optimization of this grasp is optimal."""
        return self.force.ok


@dataclass(frozen=True, eq=False)
class PlanResult:
    """
    The outcome of one planning cycle, everything the node publishes.

    status : :class:`PlanStatus`; the node publishes PLANNED results only
    kind : :class:`PlanKind`, what the result renews
    message : a sentence for logs and the plan service
    stamp_ns : header stamp of every output [ns]: the newest stamp of the inputs used, or the
        planning time when they are all zero
    grasps : the force-closure grasps, best first (empty when none, or not PLANNED)
    object_pose : the pose used (None before one arrived)
    applied_wrench : (6,) float [N, N m], the wrench the contacts apply to the object about its
        centre of mass, object frame (minus the external wrench)
    torque_scale : lambda [1/m] used by the quality metrics (0.0 when the plan stopped before)
    planning_time : wall time of the cycle [s]
    reason : a snake_case counter key for a result that is not PLANNED, '' otherwise
    object_mass : the mass [kg] whose weight the plan holds (when no external wrench arrived;
        0.0 when the plan stopped before choosing it)
    candidates_source : 'topic' or 'object_model', '' before there are candidates
    combinations : C(candidates, fingers), the search's size
    plan_serial : the number of the PLANNED plan whose grasps these are (1, 2, ... per
        planner; a REOPTIMIZE result keeps its plan's number), 0 for results not planned
    hand : the :class:`~grasp_planner.planning.hand_stage.HandPlan` (removal counts, TCP
        poses) when ``hand.type`` is not point_contacts, else None
    """

    status: PlanStatus
    kind: PlanKind = PlanKind.PLAN
    message: str = ''
    stamp_ns: int = 0
    grasps: tuple[PlannedGrasp, ...] = ()
    object_pose: Optional[ObjectPose] = None
    applied_wrench: FloatArray = field(default_factory=lambda: np.zeros(6))
    torque_scale: float = 0.0
    planning_time: float = 0.0
    reason: str = ''
    object_mass: float = 0.0
    candidates_source: str = ''
    combinations: int = 0
    plan_serial: int = 0
    hand: Optional[hand_stage.HandPlan] = None

    @property
    def best(self) -> Optional[PlannedGrasp]:
        """The best grasp, None when there is none."""
        return self.grasps[0] if self.grasps else None

    @property
    def has_contact_wrenches(self) -> bool:
        """True when there is a best grasp whose force optimization is optimal."""
        return self.best is not None and self.best.force_feasible

    def score_extra_columns(self) -> dict[str, FloatArray]:
        """Columns of ``~/grasp_scores`` after the standard five, name -> (rows,) float."""
        columns = {'force_feasible': np.array([1.0 if g.force_feasible else 0.0
                                               for g in self.grasps])}
        robust = [getattr(g.ranked, 'robust', None) for g in self.grasps]
        if robust and all(r is not None for r in robust):
            columns['p_force_closure'] = np.array([r.p_force_closure for r in robust])
            columns['p_low'] = np.array([r.p_interval[0] for r in robust])
            columns['p_high'] = np.array([r.p_interval[1] for r in robust])
        aperture = hand_stage.aperture_column(self.hand, self.grasps)
        if aperture is not None:
            columns['aperture'] = aperture
        return columns

    def max_contact_forces(self) -> FloatArray:
        """(rows,) float [N], the largest contact force of each grasp (0 when infeasible)."""
        return np.array([g.force.max_contact_force if g.force_feasible else 0.0
                         for g in self.grasps])

"""
The abstract quality metric: a name, a score and a safe bound for the pruned search.

A concrete metric is one file in this folder with one class and one registration line in
:mod:`grasp_planner.core.metrics`; docs/architecture.md says how to add one.
"""

from __future__ import annotations

import abc
from typing import ClassVar, Optional

from grasp_planner.core._typing import FloatArray
from grasp_planner.core.contact import Grasp
from grasp_planner.core.quality import GraspQuality

#: The value :meth:`QualityMetric.pruning_keys` returns when the metric has no bound: every
#: combination that is not certified out of force closure is then evaluated exactly.
NO_BOUND = None


class QualityMetric(abc.ABC):
    """
    A grasp quality metric that :func:`grasp_planner.core.rank_grasps` can rank by.

    Attributes
    ----------
    name : str
        The value of ``metric=`` (and of the node's ``quality_metric``).
    higher_is_better : bool
        True when a larger score is a better grasp; the search ranks by
        :meth:`ranking_value`.
    refines_with_epsilon : bool
        True when :meth:`pruning_keys` only depends on the epsilon bounds (and the scales), so
        the search may recompute the keys when it refines those bounds (and stop refining
        below the cut), and may pass them no wrenches (an ``(r, 0, n)`` array).

    """

    name: ClassVar[str]
    higher_is_better: ClassVar[bool] = True
    refines_with_epsilon: ClassVar[bool] = False

    @abc.abstractmethod
    def score(self, grasp: Grasp, quality: GraspQuality) -> float:
        """
        Return the finite score of a grasp (evaluated with ``quality``), never NaN.

        Only force-closure grasps are ranked, so the score of other grasps is not used.
        """

    @abc.abstractmethod
    def pruning_keys(self, epsilon_bounds: FloatArray, wrenches: FloatArray,
                     scales: FloatArray, slack: float) -> Optional[FloatArray]:
        """
        Return upper bounds of :meth:`ranking_value` per combination, or :data:`NO_BOUND`.

        Parameters
        ----------
        epsilon_bounds : (r,) float
            Upper bounds on each combination's epsilon (the support values of its primitive
            wrenches on unit directions).
        wrenches : (r, N, n) float
            Each combination's primitive wrenches (torque-scaled, as the quality metrics).
        scales : (r,) float
            Each combination's wrench scale ``max_k ||w_k||``.
        slack : float
            A relative slack the bounds must be inflated by (on the scale ``scales``), so that
            roundoff never prunes a combination whose exact score reaches the cut.

        Returns
        -------
        (r,) float or None
            A bound the exact ranking value of each combination never exceeds; None
            (:data:`NO_BOUND`) makes the search evaluate every closure combination.

        """

    def ranking_value(self, score: float) -> float:
        """Return the value the search sorts by, larger first: the score or its negative."""
        return score if self.higher_is_better else -score

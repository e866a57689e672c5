"""
The one problem type every force solver backend is given, and the backend base class.

:func:`force_problem` checks the options of a force optimization (the objective, the normal
bound, the cone edges of the linearized QP and the target options of docs/core.md, "Targets
that survive execution") and builds the :class:`ForceProblem` from
:mod:`grasp_planner.core._force_problem`'s layout and SOCP; :class:`ForceBackend` is what one
backend file implements (registered in :mod:`grasp_planner.core._force_backends`).
"""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass
from typing import Optional, Union

from grasp_planner.core._checks import check_number
from grasp_planner.core._force_problem import (
    _build_socp,
    _check_grasp,
    _check_max_normal_force,
    _check_objective,
    _Layout,
    _layout,
    _Socp,
    ForceObjective,
    ForceSolution,
)
from grasp_planner.core._typing import FloatArray
from grasp_planner.core.contact import Grasp
from grasp_planner.core.errors import InvalidInputError
from grasp_planner.core.wrench import check_cone_edges


@dataclass(frozen=True, eq=False)
class ForceProblem:
    """
    Problem 5.5 for one grasp, wrench free: what every force solver backend is given.

    Built once per optimizer by :func:`force_problem`; a backend reads it in its constructor
    (its own set-up) and answers each wrench with a :class:`ForceSolution`.
    """

    grasp: Grasp
    objective: ForceObjective
    max_normal_force: Optional[float]   # [N], None when unbounded
    cone_edges: int                     # m of the linearized cones (the 'linearized' backend)
    layout: _Layout                     # of the grasp with the friction margin applied
    socp: _Socp
    friction_margin: float = 0.0        # the cones are those of (1 - margin) mu, gamma
    min_normal_force: float = 0.0       # [N] F, every f_z >= F
    optimum_tolerance: float = 0.0      # tau; > 0 with 'min_max_force': the unique target
    secondary: Optional[_Socp] = None   # its problem (None: the exact optimum)
    planned: Optional[Grasp] = None     # the grasp with the margin's friction (None: grasp)

    @property
    def cone_grasp(self) -> Grasp:
        """The grasp whose cones the problem has: with the friction margin applied."""
        return self.grasp if self.planned is None else self.planned

    @property
    def plain(self) -> bool:
        """True for problem 5.5 as stated: no margin, no minimum normal force, exact optimum."""
        return (self.friction_margin == 0.0 and self.min_normal_force == 0.0
                and self.secondary is None)

    @property
    def wrench_dim(self) -> int:
        """n, the size of the wrench (6, or 3 in the plane)."""
        return self.socp.wrench_rows


def force_problem(grasp: Grasp, objective: Union[ForceObjective, str] = 'min_max_force',
                  max_normal_force: Optional[float] = None, cone_edges: int = 8,
                  friction_margin: float = 0.0, min_normal_force: float = 0.0,
                  optimum_tolerance: float = 0.0) -> ForceProblem:
    """
    Check the options and build the problem (InvalidInputError naming a bad one).

    The targets (docs/core.md, "Targets that survive execution"): ``friction_margin`` in
    [0, 1) plans with every contact's mu and gamma times ``1 - friction_margin``;
    ``min_normal_force`` >= 0 [N] adds ``f_z >= F``; ``optimum_tolerance`` >= 0, with
    'min_max_force' and > 0, answers the forces of least ``sum_i ||f_i||^2 + (lambda tau_i)^2``
    among those with ``max_i ||f_i|| <= (1 + tolerance) J*`` (J* the min-max optimum), which
    are unique and continuous in the wrench.
    """
    grasp = _check_grasp(grasp)
    checked = _check_objective(objective)
    bound = _check_max_normal_force(max_normal_force)
    edges = check_cone_edges(cone_edges)
    margin = _check_fraction('friction_margin', friction_margin)
    least = _check_nonnegative('min_normal_force', min_normal_force)
    tolerance = _check_nonnegative('optimum_tolerance', optimum_tolerance)
    planned = grasp
    if margin > 0.0:
        planned = dataclasses.replace(grasp, contacts=tuple(
            dataclasses.replace(c, friction=(1.0 - margin) * c.friction,
                                torsional_friction=(1.0 - margin) * c.torsional_friction)
            for c in grasp.contacts))
    layout = _layout(planned)
    secondary = None
    if tolerance > 0.0 and checked is ForceObjective.MIN_MAX_FORCE:
        secondary = _build_socp(planned, layout, checked, bound, secondary=True)
    return ForceProblem(grasp, checked, bound, edges, layout,
                        _build_socp(planned, layout, checked, bound), margin, least, tolerance,
                        secondary, planned)


def _check_fraction(name: str, value: float) -> float:
    number = _check_nonnegative(name, value)
    if number >= 1.0:
        raise InvalidInputError(f'{name} must be in [0, 1), got {value!r}')
    return number


def _check_nonnegative(name: str, value: float) -> float:
    return check_number(value, name, reject_bool=True)


class ForceBackend(abc.ABC):
    """
    A force solver backend: set up once for a problem, then one solve per wrench.

    Subclasses (one file each, registered in :mod:`grasp_planner.core._force_backends`) do
    their set-up in the constructor, raising InvalidInputError for a problem they cannot
    solve, and answer :meth:`solve` with a checked :class:`ForceSolution`
    (:func:`_make_solution` then :func:`_checked`).
    """

    def __init__(self, problem: ForceProblem) -> None:
        self.problem = problem
        #: Solves this backend could not decide and handed to another solver.
        self.fallbacks = 0

    @abc.abstractmethod
    def solve(self, target: FloatArray, start: float) -> ForceSolution:
        """Answer the checked wrench ``target``; ``start`` is the solve's perf_counter start."""

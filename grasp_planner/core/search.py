"""
Grasp search: rank the force-closure grasps among combinations of candidate contacts.

:func:`rank_grasps_exhaustive` is the exact reference: it evaluates every combination of
``fingers`` distinct candidates with :func:`grasp_planner.core.quality.evaluate_grasp`. It is
kept as the oracle for faster, pruned versions of :func:`rank_grasps`, which must return the
same list (ties aside).
"""

from __future__ import annotations

from dataclasses import dataclass
import itertools
import math
from typing import Optional, Sequence

import numpy as np

from grasp_planner.core._typing import ArrayLike, FloatArray
from grasp_planner.core.contact import Contact, Grasp
from grasp_planner.core.errors import InvalidInputError
from grasp_planner.core.quality import evaluate_grasp, GraspQuality, validate_cone_edges

#: Metrics a grasp search can rank by; the score is the GraspQuality attribute of that name.
METRICS = ('epsilon', 'volume')


@dataclass(frozen=True, eq=False)
class RankedGrasp:
    """
    One force-closure grasp found by a search.

    Attributes
    ----------
    contact_indices : tuple of int
        Strictly increasing indices into the candidates.
    grasp : Grasp
        The grasp of those candidates (with the search's centre of mass and torque scale).
    quality : GraspQuality
        Its quality, as :func:`evaluate_grasp` computes it.
    score : float
        The ranking metric's value (``quality.epsilon`` or ``quality.volume``).

    """

    contact_indices: tuple[int, ...]
    grasp: Grasp
    quality: GraspQuality
    score: float


def rank_grasps(candidates: Sequence[Contact], fingers: int = 3,
                center_of_mass: Optional[ArrayLike] = None, torque_scale: float = 1.0,
                cone_edges: int = 8, metric: str = 'epsilon',
                max_grasps: int = 10) -> list[RankedGrasp]:
    """
    Return the best force-closure grasps of ``fingers`` distinct candidates.

    Same contract and answer as :func:`rank_grasps_exhaustive` (currently it is that
    function; a pruned search may replace it, answering the same list up to ties).

    Parameters
    ----------
    candidates : sequence of Contact
        Candidate contacts in the object frame, all of one dimension.
    fingers : int
        Contacts per grasp, >= 1.
    center_of_mass : (dim,) float or None
        Centre of mass [m]; the object-frame origin when None.
    torque_scale : float
        lambda > 0 [1/m] of the quality metrics.
    cone_edges : int
        m >= 3, edges per linearized friction cone.
    metric : str
        'epsilon' or 'volume'.
    max_grasps : int
        At most this many grasps are returned, >= 1.

    Returns
    -------
    list of RankedGrasp
        Best first.

    Raises
    ------
    InvalidInputError
        Naming the offending argument.

    """
    return rank_grasps_exhaustive(candidates, fingers, center_of_mass, torque_scale,
                                  cone_edges, metric, max_grasps)


def rank_grasps_exhaustive(candidates: Sequence[Contact], fingers: int = 3,
                           center_of_mass: Optional[ArrayLike] = None,
                           torque_scale: float = 1.0, cone_edges: int = 8,
                           metric: str = 'epsilon', max_grasps: int = 10) -> list[RankedGrasp]:
    """
    Rank grasps by evaluating every combination of ``fingers`` distinct candidates.

    Every ``itertools.combinations(range(len(candidates)), fingers)`` is evaluated with
    :func:`evaluate_grasp`; the force-closure ones are sorted by decreasing score, ties broken
    by increasing ``contact_indices`` (lexicographic), and the first ``max_grasps`` returned.
    The cost is ``C(len(candidates), fingers)`` evaluations (about 5 ms each for three hard
    fingers with m = 8). Fewer candidates than fingers give an empty list.

    Parameters
    ----------
    candidates : sequence of Contact
        Candidate contacts in the object frame, all of one dimension.
    fingers : int
        Contacts per grasp, >= 1.
    center_of_mass : (dim,) float or None
        Centre of mass [m]; the object-frame origin when None.
    torque_scale : float
        lambda > 0 [1/m] of the quality metrics.
    cone_edges : int
        m >= 3, edges per linearized friction cone.
    metric : str
        'epsilon' or 'volume'.
    max_grasps : int
        At most this many grasps are returned, >= 1.

    Returns
    -------
    list of RankedGrasp
        Best first; only force-closure grasps.

    Raises
    ------
    InvalidInputError
        Naming the offending argument (candidates, fingers, center_of_mass, torque_scale,
        cone_edges, metric or max_grasps).

    """
    contacts = _check_candidates(candidates)
    fingers = _check_count(fingers, 'fingers')
    max_grasps = _check_count(max_grasps, 'max_grasps')
    if metric not in METRICS:
        raise InvalidInputError(f'metric must be one of {", ".join(METRICS)}, got {metric!r}')
    cone_edges = validate_cone_edges(cone_edges)
    scale = _check_torque_scale(torque_scale)
    center = _check_center(center_of_mass, contacts)
    ranked = []
    for indices in itertools.combinations(range(len(contacts)), fingers):
        grasp = Grasp(tuple(contacts[i] for i in indices), center, scale)
        quality = evaluate_grasp(grasp, cone_edges)
        if quality.force_closure:
            ranked.append(RankedGrasp(tuple(indices), grasp, quality,
                                      float(getattr(quality, metric))))
    ranked.sort(key=lambda item: (-item.score, item.contact_indices))
    return ranked[:max_grasps]


def _check_candidates(candidates: Sequence[Contact]) -> tuple[Contact, ...]:
    try:
        contacts = tuple(candidates)
    except TypeError as error:
        raise InvalidInputError(
            f'candidates must be a sequence of Contact, got {type(candidates).__name__}'
        ) from error
    for index, contact in enumerate(contacts):
        if not isinstance(contact, Contact):
            raise InvalidInputError(
                f'candidates[{index}] must be a Contact, got {type(contact).__name__}')
    if len({contact.dim for contact in contacts}) > 1:
        raise InvalidInputError('candidates must all be 2D or all 3D')
    return contacts


def _check_count(value: int, name: str) -> int:
    if (isinstance(value, bool) or not isinstance(value, (int, np.integer))
            or value < 1):
        raise InvalidInputError(f'{name} must be an integer >= 1, got {value!r}')
    return int(value)


def _check_torque_scale(value: float) -> float:
    try:
        scale = float(value)
    except (TypeError, ValueError) as error:
        raise InvalidInputError(f'torque_scale must be a number, got {value!r}') from error
    if not math.isfinite(scale) or scale <= 0.0:
        raise InvalidInputError(f'torque_scale must be finite and > 0, got {value!r}')
    return scale


def _check_center(center_of_mass: Optional[ArrayLike],
                  contacts: tuple[Contact, ...]) -> Optional[FloatArray]:
    if center_of_mass is None:
        return None
    try:
        center = np.array(center_of_mass, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as error:
        raise InvalidInputError(f'center_of_mass must be a numeric vector: {error}') from error
    sizes = (contacts[0].dim,) if contacts else (2, 3)
    if center.shape[0] not in sizes or not np.all(np.isfinite(center)):
        raise InvalidInputError(
            f'center_of_mass must be a finite vector of {" or ".join(map(str, sizes))} '
            f'components, got {center.tolist()}')
    center.setflags(write=False)
    return center

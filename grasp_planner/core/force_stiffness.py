"""
Whether a grasp's force targets stay put under a compliant fingertip controller.

A fingertip force controller that executes targets as fixed feed-forward forces through an
impedance, ``u_i = f_i + K (x0_i - x_i) - D v_i`` (docs/simulation.md, section 2), holds the
object in an equilibrium whose stiffness has two parts. Turn the object by a small rotation
vector theta about its centre of mass, the fingertips sticking to it:

- the springs push back: fingertip i moves by ``theta x p_i`` (p_i its contact point from the
  centre of mass), a restoring torque ``-K S theta`` with ``S = sum_i [p_i]x^T [p_i]x``, less
  what a common translation of the object relaxes (the translation has stiffness ``k K``);
- the targets, fixed in the world, now act at the turned points, a torque
  ``sum_i (theta x p_i) x f_i = -G theta`` with ``G = (sum_i f_i . p_i) I - sum_i p_i f_i^T``
  (symmetric where the targets balance the torque). A squeeze (forces pointing at the centre
  of mass, ``f_i . p_i < 0``) makes G negative: it turns the object further.

The equilibrium is stable when ``K S' + G`` is positive definite (S' the spring part with the
translation relaxed), that is for every stiffness above the **critical stiffness**
``K* = max eig(S'^(-1/2) (-G) S'^(-1/2))`` [N/m]: the least fingertip stiffness that holds
these targets. For three contacts at distance a around the centre of mass squeezing with F
each, K* = F / a; a grasp that needs a large squeeze at a short lever needs a stiff
controller. Below K* the object turns away from the targets until something else stops it
(in simulation, within a fraction of a second). The point contacts are rigid and the
fingertips points here: their size, rolling and any torsional friction are left out.
"""

from __future__ import annotations

import math

from grasp_planner.core._typing import ArrayLike
from grasp_planner.core.errors import InvalidInputError
import numpy as np

#: Relative size below which a direction of the spring stiffness counts as missing (the
#: rotation about the line of two contacts).
_SINGULAR = 1e-9


def _cross_matrices(vectors: np.ndarray) -> np.ndarray:
    x, y, z = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    zero = np.zeros_like(x)
    return np.stack([np.stack([zero, -z, y], axis=1), np.stack([z, zero, -x], axis=1),
                     np.stack([-y, x, zero], axis=1)], axis=1)


def critical_stiffness(positions: ArrayLike, forces: ArrayLike,
                       center_of_mass: ArrayLike = (0.0, 0.0, 0.0)) -> float:
    """
    Return the least fingertip stiffness [N/m] for which the targets are a stable hold.

    Parameters
    ----------
    positions : (k, 3) float [m]
        Contact points, in the frame of ``forces``.
    forces : (k, 3) float [N]
        Force each contact applies to the object (``ForceSolution.world_forces``).
    center_of_mass : (3,) float [m]
        The point the object turns about.

    Returns
    -------
    float
        K* (module docstring): 0 or less when the targets alone stabilise the object (no
        squeeze), ``inf`` when no stiffness does (a rotation the springs cannot resist, such
        as about the line of two contacts, that the targets drive).

    Raises
    ------
    InvalidInputError
        for arrays of other shapes or non-finite values.

    """
    p = np.asarray(positions, dtype=np.float64)
    f = np.asarray(forces, dtype=np.float64)
    c = np.asarray(center_of_mass, dtype=np.float64).reshape(-1)
    if p.ndim != 2 or p.shape[1] != 3 or f.shape != p.shape or c.shape != (3,) \
            or len(p) == 0:
        raise InvalidInputError('positions and forces must be (k, 3) arrays, k >= 1, and '
                                'center_of_mass a 3-vector')
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(f)) and np.all(np.isfinite(c))):
        raise InvalidInputError('positions, forces and center_of_mass must be finite')
    p = p - c
    cross = _cross_matrices(p)
    spring = np.einsum('kji,kjl->il', cross, cross)          # sum [p]x^T [p]x
    coupling = cross.sum(axis=0)                            # sum [p]x
    spring = spring - coupling.T @ coupling / len(p)        # the translation relaxed
    geometric = float(np.sum(f * p)) * np.eye(3) - p.T @ f  # sum (f.p) I - p f^T
    geometric = 0.5 * (geometric + geometric.T)
    values, vectors = np.linalg.eigh(0.5 * (spring + spring.T))
    scale = max(float(np.max(values)), 1e-300)
    kept = values > _SINGULAR * scale
    missing = vectors[:, ~kept]
    if missing.shape[1] and np.max(np.linalg.eigvalsh(-missing.T @ geometric @ missing)) \
            > _SINGULAR * float(np.max(np.abs(geometric))):
        return math.inf
    basis = vectors[:, kept] / np.sqrt(values[kept])
    return float(np.max(np.linalg.eigvalsh(-basis.T @ geometric @ basis)))

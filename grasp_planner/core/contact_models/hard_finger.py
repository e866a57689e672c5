"""The point contact with friction (hard finger): a force in the Coulomb cone."""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

from grasp_planner.core._typing import FloatArray
from grasp_planner.core.contact_models.model import (
    ConeRows,
    ContactModel,
    PointContactModel,
    VariableRoles,
)
import numpy as np

if TYPE_CHECKING:
    from grasp_planner.core.contact import Contact


def edge_angles(cone_edges: int) -> FloatArray:
    """Angles theta_j = 2 pi j / m of the cone edges, measured from the first tangent."""
    return 2.0 * np.pi * np.arange(cone_edges) / cone_edges


@functools.lru_cache(maxsize=64)
def edge_trig(cone_edges: int) -> tuple[FloatArray, FloatArray]:
    """Return the (m, 1) cosines and sines of the edge angles, read-only (once per m)."""
    theta = edge_angles(cone_edges)
    cos, sin = np.cos(theta)[:, None], np.sin(theta)[:, None]
    cos.setflags(write=False)
    sin.setflags(write=False)
    return cos, sin


class HardFinger(PointContactModel):
    """Variables ``[f_x, f_y, f_z]`` (planar ``[f_t, f_n]``) with ``||f_t|| <= mu f_z``."""

    model = ContactModel.HARD_FINGER

    def roles(self, dim: int) -> VariableRoles:
        """Return the tangential and normal force variables."""
        return VariableRoles({0: 0, 2: 1}) if dim == 2 else VariableRoles({0: 0, 1: 1, 2: 2})

    def edge_forces(self, contact: 'Contact', cone_edges: int) -> FloatArray:
        """Return ``n + mu (cos theta_j t1 + sin theta_j t2)``; planar ``n +- mu t``."""
        from grasp_planner.core.wrench import check_cone_edges  # wrench imports the registry

        normal = contact.normal
        tangent = contact.rotation[:, 0]
        mu = contact.friction
        if contact.dim == 2:
            return np.array([normal + mu * tangent, normal - mu * tangent])
        cos, sin = edge_trig(check_cone_edges(cone_edges))
        t2 = contact.rotation[:, 1]
        return np.asarray(normal + mu * (cos * tangent + sin * t2), dtype=np.float64)

    def add_cone_rows(self, contact: 'Contact', start: int, rows: ConeRows) -> None:
        """Add the exact friction cone (mu = 0: the tangential forces fixed to 0)."""
        mu = contact.friction
        normal = start + self.roles(contact.dim).normal
        if contact.dim == 2:
            if mu > 0.0:
                rows.nonnegative.add([(normal, -mu), (start, 1.0)])
                rows.nonnegative.add([(normal, -mu), (start, -1.0)])
            else:
                rows.zero.add([(start, 1.0)])
        elif mu > 0.0:
            rows.add_cone([[(normal, -mu)], [(start, -1.0)], [(start + 1, -1.0)]])
        else:
            rows.zero.add([(start, 1.0)])
            rows.zero.add([(start + 1, 1.0)])

    def without_friction(self) -> ContactModel:
        """Return frictionless: a hard finger with mu = 0 has the frictionless cone."""
        return ContactModel.FRICTIONLESS

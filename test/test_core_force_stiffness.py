"""The critical stiffness of force targets (grasp_planner.core.force_stiffness), by hand."""

import math

from grasp_planner.core import InvalidInputError
from grasp_planner.core.force_stiffness import critical_stiffness
import numpy as np
import pytest

A = 0.03   # [m] lever of the contacts
F = 2.0    # [N] squeeze per contact


def tripod(radius=A):
    angles = np.radians([0.0, 120.0, 240.0])
    return np.stack([radius * np.cos(angles), radius * np.sin(angles), 0.0 * angles], axis=1)


def test_a_tripod_squeeze_needs_force_over_lever():
    # Three contacts at distance a squeezing with F toward the centre: S' = diag(1.5, 1.5, 3)
    # a^2 and G = diag(-1.5, -1.5, -3) F a, so K* = F / a about every axis.
    points = tripod()
    assert critical_stiffness(points, -F * points / A) == pytest.approx(F / A, rel=1e-12)
    # Twice the squeeze needs twice the stiffness, twice the lever half of it.
    assert critical_stiffness(points, -2.0 * F * points / A) == pytest.approx(2.0 * F / A)
    wide = tripod(2.0 * A)
    assert critical_stiffness(wide, -F * wide / (2.0 * A)) == pytest.approx(F / (2.0 * A))


def test_it_is_measured_about_the_centre_of_mass():
    points = tripod()
    shift = np.array([0.1, -0.2, 0.3])
    assert critical_stiffness(points + shift, -F * points / A, shift) == pytest.approx(F / A)
    # Forces with a resultant (the weight) depend on the point: the pinch below.
    forces = np.array([[-F, 0.0, 0.5], [F, 0.0, 0.5]])
    line = np.array([[A, 0.0, 0.0], [-A, 0.0, 0.0]])
    assert critical_stiffness(line, forces, [0.0, 0.0, -0.01]) \
        != critical_stiffness(line, forces, [0.0, 0.0, 0.01])


def test_no_squeeze_needs_no_stiffness_and_a_pull_stabilises():
    points = tripod()
    assert critical_stiffness(points, np.zeros((3, 3))) == 0.0
    assert critical_stiffness(points, F * points / A) == pytest.approx(-F / A)


def test_a_pinch_above_the_centre_of_mass_hangs_and_below_it_topples():
    # Two contacts on a line at height h, squeezing with F and each carrying half the weight
    # w: the springs do not resist the rotation about that line, the weight's share does
    # (a pendulum) when the line is above the centre of mass, and turns it over below.
    weight = 1.0
    forces = np.array([[-F, 0.0, weight / 2.0], [F, 0.0, weight / 2.0]])
    above = np.array([[A, 0.0, 0.01], [-A, 0.0, 0.01]])
    below = above * [1.0, 1.0, -1.0]
    assert math.isfinite(critical_stiffness(above, forces))
    assert critical_stiffness(below, forces) == math.inf


@pytest.mark.parametrize('positions, forces, center', [
    (np.zeros((3, 2)), np.zeros((3, 2)), np.zeros(3)),
    (np.zeros((3, 3)), np.zeros((2, 3)), np.zeros(3)),
    (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(3)),
    (np.zeros((3, 3)), np.full((3, 3), np.nan), np.zeros(3)),
    (np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(2)),
])
def test_bad_input_is_refused(positions, forces, center):
    with pytest.raises(InvalidInputError):
        critical_stiffness(positions, forces, center)

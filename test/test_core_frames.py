"""The grasp frame convention of grasp_planner.core.frames."""

import itertools

from grasp_factories import antipodal_pair, random_rotation, tripod
from grasp_planner.core import Contact, Grasp, InvalidInputError
from grasp_planner.core.frames import closing_frame, grasp_frame
import numpy as np
import pytest


def assert_rotation(rotation):
    assert rotation.shape == (3, 3)
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)


def contacts_at(points, normal=(0.0, 0.0, 1.0)):
    return Grasp([Contact(p, normal) for p in points])


def test_two_contacts_x_is_the_closing_direction_and_z_the_object_up():
    rotation, origin = grasp_frame(antipodal_pair(half_width=0.05))
    assert_rotation(rotation)
    # Contact 0 is at +x, contact 1 at -x: closing from 0 to 1 is -x.
    np.testing.assert_allclose(rotation[:, 0], [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rotation[:, 2], [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(origin, np.zeros(3), atol=1e-15)


def test_two_contacts_along_z_take_y_as_z_axis():
    rotation, _ = grasp_frame(contacts_at([[0, 0, 0.1], [0, 0, -0.1]]))
    assert_rotation(rotation)
    np.testing.assert_allclose(rotation[:, 0], [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(rotation[:, 2], [0.0, 1.0, 0.0], atol=1e-12)


def test_closing_frame_z_is_orthogonal_and_on_the_positive_side_of_its_axis():
    rng = np.random.default_rng(3)
    for _ in range(200):
        x_axis = rng.normal(size=3)
        x_axis /= np.linalg.norm(x_axis)
        rotation = closing_frame(x_axis)
        assert_rotation(rotation)
        np.testing.assert_allclose(rotation[:, 0], x_axis, atol=1e-12)
        axis = int(np.argmin(np.abs(x_axis)))
        assert rotation[axis, 2] > 0.8  # |x . e| <= 1/sqrt(3) keeps z close to e


def test_coincident_pair_falls_back_to_the_first_normal():
    grasp = Grasp([Contact([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
                   Contact([0.0, 0.0, 0.0], [0.0, -1.0, 0.0])])
    rotation, _ = grasp_frame(grasp)
    assert_rotation(rotation)
    np.testing.assert_allclose(rotation[:, 0], [0.0, 1.0, 0.0], atol=1e-12)


def test_tripod_z_follows_the_contact_order_and_x_points_to_contact_zero():
    grasp = tripod(radius=0.05)
    rotation, origin = grasp_frame(grasp)
    assert_rotation(rotation)
    np.testing.assert_allclose(origin, np.zeros(3), atol=1e-15)
    # The tripod's contacts run counter-clockwise about +z, contact 0 on +x.
    np.testing.assert_allclose(rotation[:, 2], [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(rotation[:, 0], [1.0, 0.0, 0.0], atol=1e-12)
    reversed_grasp = Grasp(list(reversed(grasp.contacts)))
    rotation_reversed, _ = grasp_frame(reversed_grasp)
    np.testing.assert_allclose(rotation_reversed[:, 2], [0.0, 0.0, -1.0], atol=1e-12)


def test_three_or_more_contacts_move_rigidly():
    rng = np.random.default_rng(7)
    for count in (3, 4, 6):
        points = rng.normal(size=(count, 3)) * 0.05
        grasp = contacts_at(points)
        rotation, origin = grasp_frame(grasp)
        assert_rotation(rotation)
        moving = random_rotation(rng)
        shift = rng.normal(size=3)
        moved_rotation, moved_origin = grasp_frame(grasp.moved(moving, shift))
        np.testing.assert_allclose(moved_rotation, moving @ rotation, atol=1e-9)
        np.testing.assert_allclose(moved_origin, moving @ origin + shift, atol=1e-12)


def test_plane_fit_of_four_coplanar_contacts():
    square = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float) * 0.04
    tilt = random_rotation(np.random.default_rng(11))
    points = square @ tilt.T + [0.1, 0.2, 0.3]
    rotation, origin = grasp_frame(contacts_at(points))
    np.testing.assert_allclose(origin, [0.1, 0.2, 0.3], atol=1e-12)
    np.testing.assert_allclose(rotation, tilt, atol=1e-9)


def test_first_contact_at_the_centroid_uses_the_next_one_for_x():
    points = [[0, 0, 0], [0.1, 0, 0], [-0.05, 0.1, 0], [-0.05, -0.1, 0]]
    rotation, origin = grasp_frame(contacts_at(points))
    np.testing.assert_allclose(origin, np.zeros(3), atol=1e-15)
    np.testing.assert_allclose(rotation[:, 0], [1.0, 0.0, 0.0], atol=1e-12)


def test_collinear_contacts_use_the_extreme_pair():
    points = [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.1, 0.0, 0.0]]
    rotation, origin = grasp_frame(contacts_at(points))
    assert_rotation(rotation)
    np.testing.assert_allclose(origin, [0.1, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(rotation[:, 0], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rotation[:, 2], [0.0, 0.0, 1.0], atol=1e-12)


def test_single_contact_is_its_contact_frame():
    contact = Contact([0.1, 0.0, 0.0], [-1.0, 0.0, 0.0], tangent=[0.0, 0.0, 1.0])
    rotation, origin = grasp_frame(Grasp([contact]))
    np.testing.assert_allclose(rotation, contact.rotation)
    np.testing.assert_allclose(origin, contact.position)


def test_every_permutation_gives_a_proper_rotation_and_the_same_origin():
    points = np.array([[0.05, 0.0, 0.01], [-0.02, 0.04, 0.0], [-0.03, -0.04, -0.01],
                       [0.0, 0.0, 0.03]])
    origins = []
    for order in itertools.permutations(range(4)):
        rotation, origin = grasp_frame(contacts_at(points[list(order)]))
        assert_rotation(rotation)
        origins.append(origin)
    np.testing.assert_allclose(origins, [points.mean(axis=0)] * len(origins), atol=1e-15)


def test_planar_grasp_is_refused():
    with pytest.raises(InvalidInputError, match='3D'):
        grasp_frame(Grasp([Contact([1.0, 0.0], [-1.0, 0.0]), Contact([-1.0, 0.0], [1.0, 0.0])]))

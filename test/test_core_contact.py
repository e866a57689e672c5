"""Contacts, grasps, friction cone edges, primitive wrenches and the grasp map."""

import dataclasses
import math

from grasp_factories import antipodal_pair, random_rotation, tripod
from grasp_planner.core import (
    cone_edge_forces,
    Contact,
    contact_primitive_wrenches,
    ContactModel,
    Grasp,
    grasp_map,
    InvalidInputError,
    line_contact,
    patch_contact,
    primitive_wrenches,
    wrench_basis,
)
from grasp_planner.core import contact as contact_module, mesh
from grasp_planner.core.wrench import contact_force_slices
import numpy as np
import pytest

HARD = ContactModel.HARD_FINGER
SOFT = ContactModel.SOFT_FINGER
FRICTIONLESS = ContactModel.FRICTIONLESS


def assert_frame(contact):
    """Columns (t1, t2, n) orthonormal, right-handed in 3D, n the normal, t1 the tangent."""
    rotation = contact.rotation
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(contact.dim), atol=1e-12)
    # The conventions (docs/core.md) fix t = rot90(n) in the plane: (t, n) has determinant -1.
    assert np.linalg.det(rotation) == pytest.approx(1.0 if contact.dim == 3 else -1.0)
    np.testing.assert_allclose(rotation[:, -1], contact.normal, atol=1e-15)
    np.testing.assert_allclose(rotation[:, 0], contact.tangent, atol=1e-15)
    if contact.dim == 3:
        np.testing.assert_allclose(rotation[:, 1], np.cross(contact.normal, contact.tangent),
                                   atol=1e-12)


# --- validation --------------------------------------------------------------------------------

@pytest.mark.parametrize('kwargs, field', [
    ({'position': [np.nan, 0, 0]}, 'position'),
    ({'position': [np.inf, 0, 0]}, 'position'),
    ({'position': [0, 0, 0, 0]}, 'position'),
    ({'position': 'abc'}, 'position'),
    ({'normal': [0, 0, 0]}, 'normal'),
    ({'normal': [0, 1]}, 'normal'),
    ({'normal': [0, np.nan, 1]}, 'normal'),
    ({'friction': -0.1}, 'friction'),
    ({'friction': float('nan')}, 'friction'),
    ({'friction': 'rough'}, 'friction'),
    ({'torsional_friction': -1e-3}, 'torsional_friction'),
    ({'model': 'sticky'}, 'model'),
    ({'tangent': [0, 0, 2]}, 'tangent'),
    ({'tangent': [1, 0]}, 'tangent'),
    ({'tangent': [np.nan, 0, 0]}, 'tangent'),
])
def test_contact_validation_names_the_field(kwargs, field):
    arguments = {'position': [0.0, 0.0, 0.1], 'normal': [0.0, 0.0, -1.0]}
    arguments.update(kwargs)
    with pytest.raises(InvalidInputError, match=field):
        Contact(**arguments)


def test_planar_contact_validation_names_the_field():
    with pytest.raises(InvalidInputError, match='soft_finger'):
        Contact([1.0, 0.0], [-1.0, 0.0], model='soft_finger')
    with pytest.raises(InvalidInputError, match='tangent'):
        Contact([1.0, 0.0], [-1.0, 0.0], tangent=[0.0, 1.0])


@pytest.mark.parametrize('args, kwargs, field', [
    ([[]], {}, 'contacts'),
    ([['not a contact']], {}, r'contacts\[0\]'),
    ([[Contact([0, 0, 1], [0, 0, -1]), Contact([1, 0], [-1, 0])]], {}, 'contacts'),
    ([[Contact([0, 0, 1], [0, 0, -1])]], {'center_of_mass': [0, 0]}, 'center_of_mass'),
    ([[Contact([0, 0, 1], [0, 0, -1])]], {'center_of_mass': [0, np.nan, 0]},
     'center_of_mass'),
    ([[Contact([0, 0, 1], [0, 0, -1])]], {'torque_scale': 0.0}, 'torque_scale'),
    ([[Contact([0, 0, 1], [0, 0, -1])]], {'torque_scale': -2.0}, 'torque_scale'),
    ([[Contact([0, 0, 1], [0, 0, -1])]], {'torque_scale': float('inf')}, 'torque_scale'),
    ([[Contact([0, 0, 1], [0, 0, -1])]], {'torque_scale': 'big'}, 'torque_scale'),
])
def test_grasp_validation_names_the_field(args, kwargs, field):
    with pytest.raises(InvalidInputError, match=field):
        Grasp(*args, **kwargs)


def test_the_cone_edge_functions_default_to_eight_edges():
    contact = Contact([0, 0, 0.1], [0, 0, -1], friction=0.5)
    np.testing.assert_array_equal(cone_edge_forces(contact), cone_edge_forces(contact, 8))
    assert cone_edge_forces(contact).shape == (8, 3)
    grasp = Grasp([contact, Contact([0, 0, -0.1], [0, 0, 1], friction=0.5)])
    assert primitive_wrenches(grasp)[0].shape == (16, 6)


@pytest.mark.parametrize('cone_edges', [2, 0, -3, 2.5, True])
def test_cone_edges_validation_names_the_field(cone_edges):
    contact = Contact([0, 0, 0.1], [0, 0, -1])
    with pytest.raises(InvalidInputError, match='cone_edges'):
        cone_edge_forces(contact, cone_edges)


@pytest.mark.parametrize('cone_edges', ['eight', None])
def test_non_numeric_cone_edges_name_the_field(cone_edges):
    contact = Contact([0, 0, 0.1], [0, 0, -1])
    with pytest.raises(InvalidInputError, match='cone_edges'):
        cone_edge_forces(contact, cone_edges)


def test_helper_validation_names_the_field():
    with pytest.raises(InvalidInputError, match='end_a'):
        line_contact([0, 0, 0], [0, 0, 0], [0, 0, 1])
    with pytest.raises(InvalidInputError, match='end_b'):
        line_contact([0, 0, 0], [0, 1], [0, 0, 1])
    with pytest.raises(InvalidInputError, match='vertices'):
        patch_contact([[0, 0, 0]], [0, 0, 1])
    with pytest.raises(InvalidInputError, match='vertices'):
        patch_contact([[0, 0, 0], [0, 0, 0], [0, 0, 0]], [0, 0, 1])
    with pytest.raises(InvalidInputError, match='vertices'):
        patch_contact([[0, 0, np.nan], [1, 0, 0]], [0, 0, 1])
    with pytest.raises(InvalidInputError, match='normal'):
        patch_contact([[0, 0, 0], [1, 0, 0]], [0, 0, 0])


@pytest.mark.parametrize('radius', [1e154, 1e30, 1.5e4])
def test_positions_beyond_ten_kilometres_are_refused_before_anything_overflows(radius):
    # A ring of candidates of radius 1e154 used to reach the search, where squared distances
    # overflow (a scipy ValueError from inside the k-d tree); now the contact itself refuses
    # the position, naming it, with the bound of mesh vertices.
    bound = contact_module.MAX_COORDINATE
    assert bound == mesh.MAX_COORDINATE == 1.0e4
    with pytest.raises(InvalidInputError, match='position.*10000 m'):
        Contact([radius, 0.0, 0.0], [-1.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match='position'):
        Contact([0.0, -radius], [0.0, 1.0])
    with pytest.raises(InvalidInputError, match='center_of_mass'):
        Grasp([Contact([0.05, 0.0, 0.0], [-1.0, 0.0, 0.0])], center_of_mass=[0.0, radius, 0.0])
    with pytest.raises(InvalidInputError, match='position'):
        line_contact([radius, 0.0, 0.0], [radius, 0.01, 0.0], [-1.0, 0.0, 0.0])
    edge = Contact([-bound, 0.0, 0.0], [1.0, 0.0, 0.0])
    assert edge.position[0] == -bound


def test_invalid_input_is_a_value_error():
    with pytest.raises(ValueError):
        Contact([0, 0, 0], [0, 0, 0])


# --- normals, tangents and frames --------------------------------------------------------------

def test_normal_is_normalized_on_entry():
    contact = Contact([0, 0, 0.1], [0, 0, -7.0])
    np.testing.assert_array_equal(contact.normal, [0, 0, -1.0])
    planar = Contact([1, 0], [-3.0, 4.0])
    np.testing.assert_allclose(planar.normal, [-0.6, 0.8])


def test_given_tangent_is_projected_orthogonal_to_the_normal():
    contact = Contact([0, 0, 0.1], [0, 0, -1], tangent=[2.0, 0.0, 5.0])
    np.testing.assert_allclose(contact.tangent, [1.0, 0.0, 0.0], atol=1e-15)
    assert_frame(contact)
    tilted = Contact([0, 0, 0], [1, 1, 0], tangent=[1, 0, 0])
    np.testing.assert_allclose(tilted.tangent, [1 / math.sqrt(2), -1 / math.sqrt(2), 0])
    assert_frame(tilted)


def test_default_tangent_is_deterministic_and_the_frame_orthonormal():
    rng = np.random.default_rng(0)
    normals = list(rng.normal(size=(50, 3))) + list(np.eye(3)) + list(-np.eye(3))
    for normal in normals:
        first = Contact([0.1, 0.2, 0.3], normal)
        second = Contact([-5.0, 1.0, 0.0], normal.copy(), friction=0.9, model='soft_finger')
        np.testing.assert_array_equal(first.tangent, second.tangent)
        assert abs(first.tangent @ first.normal) < 1e-12
        assert_frame(first)


def test_a_planar_contact_rebuilds_from_its_own_fields():
    # dataclasses.replace passes the computed tangent back in: a planar contact takes its own
    # (rot90 of the normal) and keeps its frame; the planner's contacts_with_parameters and a
    # friction margin rebuild contacts that way.
    contact = Contact([0.3, 0.1], [0.6, -0.8], friction=0.5)
    again = dataclasses.replace(contact, friction=0.2)
    assert again.friction == 0.2
    np.testing.assert_array_equal(again.rotation, contact.rotation)
    with pytest.raises(InvalidInputError, match='tangent'):
        dataclasses.replace(contact, tangent=-contact.tangent)


def test_planar_tangent_is_the_normal_rotated_by_90_degrees():
    contact = Contact([1.0, 0.0], [-1.0, 0.0])
    np.testing.assert_allclose(contact.tangent, [0.0, -1.0])
    assert_frame(contact)
    for angle in np.linspace(0.0, 6.0, 7):
        normal = np.array([np.cos(angle), np.sin(angle)])
        contact = Contact(-normal, normal)
        np.testing.assert_allclose(contact.tangent, [-normal[1], normal[0]])
        assert_frame(contact)


def test_contact_is_immutable():
    contact = Contact([0, 0, 0.1], [0, 0, -1])
    with pytest.raises(ValueError):
        contact.position[0] = 1.0
    with pytest.raises(ValueError):
        contact.rotation[0, 0] = 1.0
    with pytest.raises(AttributeError):
        contact.friction = 2.0


def test_model_accepts_enum_or_string():
    assert Contact([0, 0, 1], [0, 0, -1], model='frictionless').model is FRICTIONLESS
    assert Contact([0, 0, 1], [0, 0, -1], model=SOFT).model is SOFT
    assert Contact([0, 0, 1], [0, 0, -1]).model is HARD
    assert [Contact([0, 0, 1], [0, 0, -1], model=m).force_dim
            for m in (FRICTIONLESS, HARD, SOFT)] == [1, 3, 4]
    assert [Contact([0, 1], [0, -1], model=m).force_dim for m in (FRICTIONLESS, HARD)] == [1, 2]


def test_moved_carries_position_normal_and_tangent():
    rng = np.random.default_rng(1)
    rotation = random_rotation(rng)
    shift = np.array([0.1, -0.2, 0.3])
    contact = Contact([0.05, 0.0, 0.01], [-1.0, 0.2, 0.0], 0.4, SOFT, 0.01,
                      tangent=[0, 0, 1])
    moved = contact.moved(rotation, shift)
    np.testing.assert_allclose(moved.position, rotation @ contact.position + shift)
    np.testing.assert_allclose(moved.normal, rotation @ contact.normal, atol=1e-15)
    np.testing.assert_allclose(moved.tangent, rotation @ contact.tangent, atol=1e-15)
    assert (moved.friction, moved.model, moved.torsional_friction) == (0.4, SOFT, 0.01)
    grasp = Grasp([contact], [0.0, 0.01, 0.0], torque_scale=3.0).moved(rotation, shift)
    np.testing.assert_allclose(grasp.center_of_mass, rotation @ [0.0, 0.01, 0.0] + shift)
    assert grasp.torque_scale == 3.0


def test_grasp_properties():
    grasp = Grasp(tripod().contacts, center_of_mass=[0.0, 0.0, 0.01], torque_scale=20.0)
    assert (grasp.dim, grasp.wrench_dim, grasp.num_contacts) == (3, 6, 3)
    np.testing.assert_allclose(grasp.lever_arms, grasp.positions - [0.0, 0.0, 0.01])
    np.testing.assert_allclose(np.linalg.norm(grasp.normals, axis=1), 1.0)
    planar = Grasp([Contact([1, 0], [-1, 0]), Contact([-1, 0], [1, 0])])
    assert (planar.dim, planar.wrench_dim) == (2, 3)
    np.testing.assert_array_equal(planar.center_of_mass, [0.0, 0.0])


# --- line and patch helpers --------------------------------------------------------------------

def test_line_contact_is_two_point_contacts_at_the_ends():
    first, second = line_contact([0, -0.02, 0.05], [0, 0.02, 0.05], [0, 0, -2], 0.7, SOFT,
                                 0.003)
    np.testing.assert_array_equal(first.position, [0, -0.02, 0.05])
    np.testing.assert_array_equal(second.position, [0, 0.02, 0.05])
    for contact in (first, second):
        np.testing.assert_array_equal(contact.normal, [0, 0, -1])
        assert (contact.friction, contact.model, contact.torsional_friction) == (0.7, SOFT,
                                                                                 0.003)
    np.testing.assert_array_equal(first.tangent, second.tangent)


def test_patch_contact_keeps_the_convex_hull_vertices():
    corners = [[-1, -1, 0.2], [1, -1, 0.2], [1, 1, 0.2], [-1, 1, 0.2]]
    inner = [[0, 0, 0.2], [0.5, 0.5, 0.2], [1, 0, 0.2]]  # (1, 0) is on an edge
    contacts = patch_contact(corners + inner, [0, 0, -1], friction=0.3)
    kept = sorted(tuple(c.position) for c in contacts)
    assert kept == sorted(tuple(map(float, p)) for p in corners)
    assert all(c.friction == 0.3 for c in contacts)


def test_patch_contact_keeps_given_positions_off_the_plane():
    # A slightly non-planar patch: hull found in projection, positions kept as given.
    vertices = [[0, 0, 0.0], [1, 0, 0.01], [0, 1, -0.01], [0.2, 0.2, 0.0]]
    contacts = patch_contact(vertices, [0, 0, 1])
    assert sorted(tuple(c.position) for c in contacts) == sorted(
        tuple(map(float, v)) for v in vertices[:3])


def test_patch_contact_degenerate_shapes():
    segment = patch_contact([[0, 0, 0], [0.5, 0, 0], [1, 0, 0]], [0, 0, 1])
    assert sorted(tuple(c.position) for c in segment) == [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)]
    planar = patch_contact([[1, -1], [1, 0.2], [1, 1]], [-1, 0])
    assert sorted(tuple(c.position) for c in planar) == [(1.0, -1.0), (1.0, 1.0)]


# --- cone edges and primitive wrenches ---------------------------------------------------------

def test_cone_edges_have_unit_normal_component_and_start_at_t1():
    contact = Contact([0, 0, 0.1], [0, 0, -1], friction=0.4, tangent=[1, 0, 0])
    edges = cone_edge_forces(contact, 6)
    assert edges.shape == (6, 3)
    np.testing.assert_allclose(edges @ contact.normal, 1.0)
    tangential = edges - np.outer(edges @ contact.normal, contact.normal)
    np.testing.assert_allclose(np.linalg.norm(tangential, axis=1), 0.4)
    np.testing.assert_allclose(edges[0], contact.normal + 0.4 * contact.tangent)
    t2 = np.cross(contact.normal, contact.tangent)
    np.testing.assert_allclose(edges[1], contact.normal + 0.4 * (
        math.cos(math.pi / 3) * contact.tangent + math.sin(math.pi / 3) * t2))


def test_frictionless_and_planar_cone_edges():
    frictionless = Contact([0, 0, 0.1], [0, 0, -1], friction=0.9, model='frictionless')
    np.testing.assert_array_equal(cone_edge_forces(frictionless, 8), [[0, 0, -1]])
    planar = Contact([1, 0], [-1, 0], friction=0.5)
    # t = rot90(n) = (0, -1): edges n + mu t and n - mu t.
    np.testing.assert_allclose(cone_edge_forces(planar), [[-1, -0.5], [-1, 0.5]])


def test_primitive_wrench_by_hand():
    # Contact at p = (0.1, 0.2, 0) pushing -x, com c = (0, 0.1, 0): d = (0.1, 0.1, 0),
    # d x (-1, 0, 0) = (0, 0, 0.1); with lambda = 3 the torque is (0, 0, 0.3).
    contact = Contact([0.1, 0.2, 0.0], [-1, 0, 0], model='frictionless')
    wrench = contact_primitive_wrenches(contact, np.array([0, 0.1, 0]), torque_scale=3.0)
    np.testing.assert_allclose(wrench, [[-1, 0, 0, 0, 0, 0.3]], atol=1e-15)
    planar = Contact([0.1, 0.2], [-1, 0], model='frictionless')
    # planar torque d_x f_y - d_y f_x = 0.1 * 0 - 0.1 * (-1) = 0.1
    np.testing.assert_allclose(contact_primitive_wrenches(planar, np.array([0, 0.1])),
                               [[-1, 0, 0.1]])


def test_primitive_wrenches_stack_contacts_and_scale_torques():
    grasp = tripod(0.5)
    wrenches, owner = primitive_wrenches(grasp, 5)
    assert wrenches.shape == (15, 6)
    np.testing.assert_array_equal(owner, np.repeat([0, 1, 2], 5))
    scaled, _ = primitive_wrenches(grasp, 5, torque_scale=10.0)
    np.testing.assert_allclose(scaled[:, :3], wrenches[:, :3])
    np.testing.assert_allclose(scaled[:, 3:], 10.0 * wrenches[:, 3:])
    default, _ = primitive_wrenches(Grasp(grasp.contacts, torque_scale=10.0), 5)
    np.testing.assert_array_equal(default, scaled)
    # The torque part is always d x f.
    lever = grasp.lever_arms[owner]
    np.testing.assert_allclose(wrenches[:, 3:], np.cross(lever, wrenches[:, :3]))


def test_soft_finger_wrenches_add_plus_minus_torsion():
    gamma, lam = 0.02, 4.0
    soft = Contact([0.05, 0, 0], [-1, 0, 0], 0.5, SOFT, gamma)
    hard = Contact([0.05, 0, 0], [-1, 0, 0], 0.5, HARD)
    center = np.zeros(3)
    soft_w = contact_primitive_wrenches(soft, center, 8, lam)
    hard_w = contact_primitive_wrenches(hard, center, 8, lam)
    assert soft_w.shape == (16, 6)
    np.testing.assert_allclose(soft_w[:8, :3], hard_w[:, :3])
    np.testing.assert_allclose(soft_w[8:, :3], hard_w[:, :3])
    twist = np.broadcast_to(lam * gamma * soft.normal, (8, 3))
    np.testing.assert_allclose(soft_w[:8, 3:] - hard_w[:, 3:], twist)
    np.testing.assert_allclose(soft_w[8:, 3:] - hard_w[:, 3:], -twist)


# --- grasp map ---------------------------------------------------------------------------------

def contact_frame_edges(contact, cone_edges):
    """Edge forces in contact-frame variables, built from the convention, not the code."""
    mu = contact.friction
    if contact.model is FRICTIONLESS:
        return np.ones((1, 1))
    if contact.dim == 2:
        return np.array([[mu, 1.0], [-mu, 1.0]])  # [ft, fn]
    theta = 2 * np.pi * np.arange(cone_edges) / cone_edges
    edges = np.column_stack([mu * np.cos(theta), mu * np.sin(theta), np.ones(cone_edges)])
    if contact.model is SOFT:
        gamma = contact.torsional_friction
        return np.vstack([np.column_stack([edges, np.full(cone_edges, gamma)]),
                          np.column_stack([edges, np.full(cone_edges, -gamma)])])
    return edges


@pytest.mark.parametrize('contact', [
    Contact([0.03, -0.01, 0.02], [-1, 0.3, 0.1], 0.6, HARD),
    Contact([0.03, -0.01, 0.02], [-1, 0.3, 0.1], 0.6, FRICTIONLESS),
    Contact([0.03, -0.01, 0.02], [-1, 0.3, 0.1], 0.6, SOFT, 0.01, tangent=[0, 0, 1]),
    Contact([0.3, 0.1], [-1, 0.2], 0.4, HARD),
    Contact([0.3, 0.1], [-1, 0.2], 0.4, FRICTIONLESS),
])
def test_wrench_basis_maps_contact_frame_edges_to_primitive_wrenches(contact):
    center = np.full(contact.dim, 0.01)
    basis = wrench_basis(contact, center)
    expected = contact_primitive_wrenches(contact, center, 6, torque_scale=1.0)
    np.testing.assert_allclose((basis @ contact_frame_edges(contact, 6).T).T, expected,
                               atol=1e-15)
    assert basis.shape == (3 if contact.dim == 2 else 6, contact.force_dim)


def test_grasp_map_blocks_and_slices_agree_with_primitive_wrenches():
    rng = np.random.default_rng(2)
    contacts = [Contact(rng.normal(size=3) * 0.05, rng.normal(size=3), 0.5, model)
                for model in (HARD, FRICTIONLESS, SOFT, HARD)]
    contacts[2] = Contact(contacts[2].position, contacts[2].normal, 0.5, SOFT, 0.02)
    grasp = Grasp(contacts, center_of_mass=[0.01, 0.0, -0.01])
    matrix = grasp_map(grasp)
    slices = contact_force_slices(grasp.contacts)
    assert matrix.shape == (6, 3 + 1 + 4 + 3)
    assert [s.stop - s.start for s in slices] == [3, 1, 4, 3]
    wrenches, owner = primitive_wrenches(grasp, 4)
    for index, (contact, block) in enumerate(zip(grasp.contacts, slices)):
        mapped = (matrix[:, block] @ contact_frame_edges(contact, 4).T).T
        np.testing.assert_allclose(mapped, wrenches[owner == index], atol=1e-15)


def test_grasp_map_uses_physical_torques():
    grasp = Grasp(antipodal_pair().contacts, torque_scale=50.0)
    unscaled = Grasp(antipodal_pair().contacts)
    np.testing.assert_array_equal(grasp_map(grasp), grasp_map(unscaled))
    # A force along t1 at d = (h, 0, 0) gives the torque d x t1.
    contact = grasp.contacts[0]
    column = grasp_map(grasp)[:, 0]
    np.testing.assert_allclose(column[:3], contact.tangent)
    np.testing.assert_allclose(column[3:], np.cross(contact.position, contact.tangent))


def test_the_contact_frame_is_numpys_bit_for_bit():
    # Contact builds its frame with its own 3-vector cross product and norms (numpy's
    # functions cost more than the arithmetic): the same numbers as np.cross and
    # np.linalg.norm, on vectors of every scale.
    rng = np.random.default_rng(5)
    first = rng.normal(size=(5000, 3)) * 10.0 ** rng.integers(-12, 12, size=(5000, 1))
    second = rng.normal(size=(5000, 3))
    mine = np.array([contact_module.cross3(a, b) for a, b in zip(first, second)])
    np.testing.assert_array_equal(mine, np.cross(first, second))
    for position, normal in zip(rng.uniform(-1.0, 1.0, (300, 3)), rng.normal(size=(300, 3))):
        contact = Contact(position, normal, 0.5)
        unit = normal / np.linalg.norm(normal)
        np.testing.assert_array_equal(contact.normal, unit)
        np.testing.assert_array_equal(contact.rotation[:, 1],
                                      np.cross(contact.normal, contact.tangent))
        given = Contact(position, normal, 0.5, tangent=normal + rng.normal(size=3))
        projected = given.tangent  # unit and orthogonal to the normal
        np.testing.assert_allclose(projected @ given.normal, 0.0, atol=1e-14)
        np.testing.assert_allclose(np.linalg.norm(projected), 1.0, rtol=1e-15)

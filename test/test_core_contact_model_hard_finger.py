"""The hard finger contact model: a force in the Coulomb cone."""

import math

from grasp_planner.core import Contact, ContactModel
from grasp_planner.core.contact_models import ConeRows, model_of
from grasp_planner.core.wrench import cone_edge_forces
import numpy as np


def test_edges_have_unit_normal_component_and_the_friction_angle():
    contact = Contact([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], friction=0.5, tangent=[1.0, 0.0, 0.0])
    edges = cone_edge_forces(contact, 4)
    # theta_j = 0, pi/2, pi, 3 pi/2 from t1 = x, t2 = n x t1 = y.
    np.testing.assert_allclose(edges, [[0.5, 0.0, 1.0], [0.0, 0.5, 1.0], [-0.5, 0.0, 1.0],
                                       [0.0, -0.5, 1.0]], atol=1e-15)
    assert contact.force_dim == 3 and Contact([0.0, 0.0], [0.0, 1.0]).force_dim == 2
    planar = cone_edge_forces(Contact([0.0, 0.0], [0.0, 1.0], friction=0.5), 8)
    np.testing.assert_allclose(planar, [[-0.5, 1.0], [0.5, 1.0]])   # n +- mu rot90(n)


def test_cone_rows_are_one_second_order_cone_or_fixed_tangents():
    rows = ConeRows()
    model = model_of(ContactModel.HARD_FINGER)
    model.add_cone_rows(Contact([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], friction=0.5), 3, rows)
    (cone,) = rows.second_order
    # b - A x = (mu f_z, f_x, f_y) with the columns 3, 4, 5.
    assert list(zip(cone.rows, cone.cols, cone.vals)) == [(0, 5, -0.5), (1, 3, -1.0),
                                                          (2, 4, -1.0)]
    rows = ConeRows()
    model.add_cone_rows(Contact([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], friction=0.0), 0, rows)
    assert rows.zero.cols == [0, 1] and not rows.second_order
    assert model.without_friction() is ContactModel.FRICTIONLESS
    assert model.cone_friction(Contact([0.0, 0.0], [0.0, 1.0], friction=0.3)) == 0.3
    assert math.isclose(model.torsional_friction(
        Contact([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], torsional_friction=0.2)), 0.0)


def test_a_grasp_of_hard_fingers_has_the_wrenches_of_its_contacts_bit_for_bit():
    # primitive_wrenches computes a grasp of 3D hard fingers for all contacts at once; it
    # must give exactly the stacked wrenches of contact_primitive_wrenches, contact by contact.
    from grasp_planner.core import Grasp, primitive_wrenches
    from grasp_planner.core.wrench import contact_primitive_wrenches
    rng = np.random.default_rng(7)
    for _ in range(300):
        count = int(rng.integers(1, 6))
        contacts = [Contact(rng.uniform(-0.1, 0.1, 3), rng.normal(size=3),
                            float(rng.choice([0.0, rng.uniform(0.0, 1.5)])),
                            tangent=rng.normal(size=3) if rng.random() < 0.5 else None)
                    for _ in range(count)]
        grasp = Grasp(contacts, rng.uniform(-0.05, 0.05, 3), float(rng.uniform(0.5, 30.0)))
        edges = int(rng.integers(3, 17))
        scale = None if rng.random() < 0.5 else float(rng.uniform(0.1, 10.0))
        wrenches, owner = primitive_wrenches(grasp, edges, scale)
        used = grasp.torque_scale if scale is None else scale
        blocks = [contact_primitive_wrenches(c, grasp.center_of_mass, edges, used)
                  for c in contacts]
        np.testing.assert_array_equal(wrenches, np.vstack(blocks))
        np.testing.assert_array_equal(owner, np.repeat(np.arange(count), edges))
        assert wrenches.dtype == np.float64 and wrenches.flags.c_contiguous

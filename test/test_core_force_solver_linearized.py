"""ForceOptimizer(solver='linearized'): the linearized QP behind the optimizer's interface."""

from grasp_factories import antipodal_pair, tripod
from grasp_planner.core import (
    ForceOptimizer,
    InvalidInputError,
    optimize_forces_linearized,
    SolveStatus,
)
from grasp_planner.core.forces import ForceSolver
import numpy as np
import pytest


def test_solves_as_optimize_forces_linearized():
    grasp = tripod(0.5)
    optimizer = ForceOptimizer(grasp, 'min_sum_squares', 20.0, solver='linearized',
                               cone_edges=6)
    assert optimizer.solver is ForceSolver.LINEARIZED
    for wrench in ([0.0, 0.0, 9.81, 0.0, 0.0, 0.0], [0.5, -0.2, 4.0, 0.0, 0.01, 0.0]):
        mine = optimizer.solve(wrench)
        expected = optimize_forces_linearized(grasp, wrench, 6, 20.0)
        assert mine.ok and mine.solver in ('osqp', 'clarabel')
        np.testing.assert_array_equal(mine.forces, expected.forces)


@pytest.mark.parametrize('objective', ['min_max_force', 'feasibility'])
def test_refuses_another_objective(objective):
    with pytest.raises(InvalidInputError, match='linearized solves the objective'):
        ForceOptimizer(tripod(0.5), objective, solver='linearized')


def test_refuses_bad_cone_edges():
    with pytest.raises(InvalidInputError, match='cone_edges'):
        ForceOptimizer(tripod(0.5), 'min_sum_squares', solver='linearized', cone_edges=2)


def test_an_inaccurate_answer_under_a_lowered_bound_is_solved_again_with_the_full_bound(
        monkeypatch):
    # A 1 mN wrench against a 20 N bound: the first solve runs under the bound lowered to
    # BOUND_SCALE_LIMIT times the wrench's scale. OSQP is made to fail, and Clarabel, its
    # fallback, to end 'almost solved' there with forces far from the lowered bound: that answer
    # is not kept, the problem is solved again with the full bound.
    import clarabel
    from grasp_planner.core import _linearized
    from types import SimpleNamespace

    optimizer = ForceOptimizer(tripod(0.5), 'min_sum_squares', 20.0, solver='linearized')
    wrench = np.array([0.0, 0.0, 1e-3, 0.0, 0.0, 0.0])
    expected = optimizer.solve(wrench)
    assert expected.status is SolveStatus.OPTIMAL
    real_clarabel, bounds = _linearized._clarabel, []

    def osqp_stops(*args):
        info = SimpleNamespace(status='maximum iterations reached', iter=4000)
        return SimpleNamespace(x=None, extras={'info': info})

    def clarabel_first_almost(qp, equality_rhs, inequality_rhs):
        answer = real_clarabel(qp, equality_rhs, inequality_rhs)
        bounds.append(float(np.max(inequality_rhs[qp.bound_rows])))
        if len(bounds) == 1:
            return SimpleNamespace(status=clarabel.SolverStatus.AlmostSolved, x=answer.x,
                                   iterations=answer.iterations)
        return answer
    monkeypatch.setattr(_linearized, '_osqp', osqp_stops)
    monkeypatch.setattr(_linearized, '_clarabel', clarabel_first_almost)
    answer = optimizer.solve(wrench)
    assert len(bounds) == 2 and bounds[0] < bounds[1], bounds
    assert answer.status is SolveStatus.OPTIMAL and answer.solver == 'clarabel'
    np.testing.assert_allclose(answer.forces, expected.forces, rtol=1e-4, atol=1e-9)


@pytest.mark.parametrize('grasp', [tripod(0.5), tripod(1.2),
                                   antipodal_pair(0.8, model='soft_finger',
                                                  torsional_friction=0.02),
                                   antipodal_pair(0.1, model='soft_finger',
                                                  torsional_friction=1.0)],
                         ids=['tripod', 'tripod_high_friction', 'soft_pair',
                              'soft_pair_large_torsion'])
def test_the_qp_radius_bounds_every_force_the_cones_and_the_bound_allow(grasp):
    # An infeasibility certificate is accepted against ||x|| <= radius * bound: the radius must
    # bound every x the inequalities allow, or a feasible problem could be certified
    # infeasible. Maximize c . x over those inequalities in random unit directions c.
    from scipy.optimize import linprog

    optimizer = ForceOptimizer(grasp, 'min_sum_squares', 20.0, solver='linearized')
    qp = optimizer._backend._qp
    rows, rhs = qp.inequality.toarray(), qp.inequality_rhs
    bound = float(np.max(rhs[qp.bound_rows]))
    rng = np.random.default_rng(1)
    largest = 0.0
    for _ in range(60):
        direction = rng.standard_normal(qp.num_variables)
        direction /= np.linalg.norm(direction)
        answer = linprog(-direction, A_ub=rows, b_ub=rhs,
                         bounds=[(None, None)] * qp.num_variables, method='highs')
        assert answer.status == 0
        largest = max(largest, -answer.fun)
    assert largest <= qp.radius * bound * (1.0 + 1e-9)
    # And not vacuously: the forces reach half the radius (56 to 65 % here; with 1 - mu or
    # - gamma in place of + mu or + gamma the radius would be exceeded).
    assert largest > 0.5 * qp.radius * bound

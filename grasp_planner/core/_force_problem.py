"""
The force optimization problem (problem 5.5) as data: the one problem and solution type.

:func:`_layout` maps a grasp's stacked contact variables (the columns of
:func:`grasp_planner.core.wrench.grasp_map`) to the per-contact results, :func:`_build_socp`
writes the second-order cone program every backend solves (its cone rows come from the
contact models, :mod:`grasp_planner.core.contact_models`), and :func:`_make_solution` /
:func:`_checked` turn a backend's stacked answer into a :class:`ForceSolution`. The problem
itself is stated in :mod:`grasp_planner.core.forces`; the problem type of the backends,
:class:`grasp_planner.core._force_backend.ForceProblem`, is built from these.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import enum
import math
from typing import Any, Optional, Union

from grasp_planner.core._answer_check import ANSWER_TOLERANCE, answer_violation
from grasp_planner.core._typing import ArrayLike, FloatArray, IntArray
from grasp_planner.core.contact import Grasp
from grasp_planner.core.contact_models import ConeRows, model_of
from grasp_planner.core.errors import InvalidInputError
from grasp_planner.core.wrench import contact_force_slices, grasp_map
import numpy as np
import scipy.sparse as sparse


class SolveStatus(str, enum.Enum):
    """
    Outcome of a force optimization; compare with the enum or its string value.

    Only ``OPTIMAL`` means the forces solve the problem to the solver's tolerances.
    ``INACCURATE`` carries the solver's best (finite) point, accurate to the solver's reduced
    tolerances only. Every other status carries zero forces.
    """

    OPTIMAL = 'optimal'
    INACCURATE = 'inaccurate'
    INFEASIBLE = 'infeasible'
    MAX_ITERATIONS = 'max_iterations'
    NUMERICAL_ERROR = 'numerical_error'
    FAILED = 'failed'


class ForceObjective(str, enum.Enum):
    """The objective J of problem 5.5; the string values are accepted everywhere."""

    MIN_MAX_FORCE = 'min_max_force'
    MIN_SUM_SQUARES = 'min_sum_squares'
    FEASIBILITY = 'feasibility'


@dataclass(frozen=True, eq=False)
class ForceSolution:
    """
    Contact forces found by a force optimization, and how the solve went.

    Attributes
    ----------
    status : SolveStatus
        The source of truth (see also :attr:`ok`).
    forces : (k, 3) float [N]
        Per-contact forces in contact frames: columns x = t1, y = t2, z = inward normal
        component. Planar grasps use ``[f_t, 0, f_n]`` (t = rot90(n)); a frictionless contact
        ``[0, 0, f_n]``.
    torsion : (k,) float [N m]
        Torsion about each normal (0 unless soft finger).
    world_forces : (k, 3) float [N]
        The same forces in the object frame (planar: ``[f_x, f_y, 0]``).
    world_torsion : (k, 3) float [N m]
        The torsion as an object-frame torque ``tau_i n_i``.
    objective : float
        J evaluated at the returned forces: the optimum when ``ok``, 0.0 for the zero forces of
        a failed solve; never inf or NaN.
    residual : float
        ``||G f - w||`` of the returned forces (``||w||`` for zero forces).
    iterations : int
        Solver iterations.
    solve_time : float [s]
        Wall time: problem set-up and solve for :func:`optimize_forces` and
        :func:`optimize_forces_linearized`, data update and solve for
        :meth:`ForceOptimizer.solve`.
    solver : str
        The solver that answered: 'clarabel', 'interior_point' (:class:`ForceOptimizer`'s
        compiled method) or 'osqp' (:func:`optimize_forces_linearized`).

    Every array is finite and read-only. For 'min_max_force' the optimal forces of the
    contacts that are not the most loaded need not be unique: the solver returns one optimum.

    """

    status: SolveStatus
    forces: FloatArray
    torsion: FloatArray
    world_forces: FloatArray
    world_torsion: FloatArray
    objective: float
    residual: float
    iterations: int = 0
    solve_time: float = 0.0
    solver: str = 'clarabel'

    @property
    def ok(self) -> bool:
        """True when the status is ``OPTIMAL``."""
        return self.status is SolveStatus.OPTIMAL

    @property
    def max_contact_force(self) -> float:
        """Largest contact force magnitude ``max_i ||f_i||`` [N] (0.0 for zero forces)."""
        return float(np.sqrt(np.max(np.einsum('ij,ij->i', self.forces, self.forces))))

    @property
    def normal_forces(self) -> FloatArray:
        """(k,) float [N], normal components f_z."""
        return self.forces[:, 2]


def _check_objective(objective: Union[ForceObjective, str]) -> ForceObjective:
    try:
        return ForceObjective(objective)
    except ValueError as error:
        choices = ', '.join(o.value for o in ForceObjective)
        raise InvalidInputError(
            f'objective must be one of {choices}, got {objective!r}') from error


def _check_max_normal_force(max_normal_force: Optional[float]) -> Optional[float]:
    if max_normal_force is None:
        return None
    if isinstance(max_normal_force, bool):
        raise InvalidInputError(f'max_normal_force must be None or a number > 0, '
                                f'got {max_normal_force!r}')
    try:
        bound = float(max_normal_force)
    except (TypeError, ValueError) as error:
        raise InvalidInputError(f'max_normal_force must be None or a number > 0, '
                                f'got {max_normal_force!r}') from error
    if not math.isfinite(bound) or bound <= 0.0:
        raise InvalidInputError(f'max_normal_force must be None (unbounded) or finite and > 0, '
                                f'got {max_normal_force!r}')
    return bound


def _check_grasp(grasp: Grasp) -> Grasp:
    if not isinstance(grasp, Grasp):
        raise InvalidInputError(f'grasp must be a Grasp, got {type(grasp).__name__}')
    return grasp


#: Native float64 (a singleton: big-endian float64 is another dtype).
_FLOAT64 = np.dtype(np.float64)


#: ForceSolution's fields in the order of its constructor (:func:`_built_solution` sets them).
_SOLUTION_FIELDS = tuple(field.name for field in dataclasses.fields(ForceSolution))
_new_object = object.__new__


def _built_solution(status: SolveStatus, forces: FloatArray, torsion: FloatArray,
                    world_forces: FloatArray, world_torsion: FloatArray, objective: float,
                    residual: float, iterations: int, solve_time: float,
                    solver: str) -> ForceSolution:
    """
    Return ``ForceSolution(...)`` of these values (every field, in order) without its ``__init__``.

    A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__``, about as
    long as a repeated solve's own Python code; ForceSolution has no ``__post_init__``, so
    filling the instance's dictionary gives the same object (test_core_forces checks that the
    keywords here are the fields).
    """
    solution = _new_object(ForceSolution)
    solution.__dict__.update(
        status=status, forces=forces, torsion=torsion, world_forces=world_forces,
        world_torsion=world_torsion, objective=objective, residual=residual,
        iterations=iterations, solve_time=solve_time, solver=solver)
    return solution


def _check_wrench(wrench: ArrayLike, size: int) -> FloatArray:
    if type(wrench) is np.ndarray and wrench.dtype is _FLOAT64:
        array = wrench  # the common case, without asarray's dispatch (a repeated solve)
    else:
        try:
            array = np.asarray(wrench, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise InvalidInputError(f'wrench must be a numeric vector: {error}') from error
    if array.shape != (size,):
        raise InvalidInputError(f'wrench must have shape ({size},), got {array.shape}')
    # The sum (of Python floats: no numpy overflow warning) is finite when every entry is,
    # unless it overflows: then look closer.
    if not math.isfinite(sum(array.tolist())) and not np.isfinite(array).all():
        raise InvalidInputError(f'wrench must be finite, got {array.tolist()}')
    return array


@dataclass(frozen=True, eq=False)
class _Layout:
    """
    Index maps from a stacked contact-variable vector (grasp_map columns) to results.

    ``padded`` is the stacked vector with one trailing 0.0 appended, so absent components
    (tangential forces of a frictionless contact, planar y, non-soft torsion) gather zeros.
    """

    grasp_map: FloatArray          # (n, N)
    force_index: IntArray          # (k, 3) into padded
    torsion_index: IntArray        # (k,) into padded
    outputs: FloatArray            # (6k + n, N + 1): padded -> [world forces, torsion, G f]
    num_contacts: int              # k
    num_variables: int             # N
    friction: FloatArray           # (k,) mu_i
    torsional_friction: FloatArray  # (k,) gamma_i (0 unless soft finger)


def _layout(grasp: Grasp) -> _Layout:
    contacts = grasp.contacts
    slices = contact_force_slices(contacts)
    count = len(contacts)
    total = slices[-1].stop
    force_index = np.full((count, 3), total, dtype=np.intp)
    torsion_index = np.full(count, total, dtype=np.intp)
    rotations = np.zeros((count, 3, 3))
    normals = np.zeros((count, 3))
    for i, (contact, cols) in enumerate(zip(contacts, slices)):
        start = cols.start
        roles = model_of(contact).roles(contact.dim)
        for component, offset in roles.forces.items():
            force_index[i, component] = start + offset
        if roles.torsion is not None:
            torsion_index[i] = start + roles.torsion
        if contact.dim == 2:
            rotations[i, :2, 0] = contact.rotation[:, 0]
            rotations[i, :2, 2] = contact.rotation[:, 1]
            normals[i, :2] = contact.normal
        else:
            rotations[i] = contact.rotation
            normals[i] = contact.normal
    matrix = grasp_map(grasp)
    # One matrix maps the padded variables to world forces, world torsion and G f, so a
    # solution costs a single small product instead of one numpy call per output.
    outputs = np.zeros((6 * count + matrix.shape[0], total + 1))
    rows = np.arange(3 * count).reshape(count, 3)
    for j in range(3):
        np.add.at(outputs, (rows, force_index[:, j:j + 1]), rotations[:, :, j])
    np.add.at(outputs, (rows + 3 * count, torsion_index[:, np.newaxis]), normals)
    outputs[6 * count:, :total] = matrix
    outputs[:, total] = 0.0
    friction = np.array([contact.friction for contact in contacts])
    torsional = np.array([model_of(contact).torsional_friction(contact)
                          for contact in contacts])
    for array in (force_index, torsion_index, outputs, matrix, friction, torsional):
        array.setflags(write=False)
    return _Layout(matrix, force_index, torsion_index, outputs, count, total, friction,
                   torsional)


def _objective_value(objective: ForceObjective, forces: FloatArray) -> float:
    if objective is ForceObjective.FEASIBILITY:
        return 0.0
    squares = (forces * forces).sum(axis=1)
    if objective is ForceObjective.MIN_SUM_SQUARES:
        return float(squares.sum())
    return math.sqrt(float(squares.max()))


def _make_solution(layout: _Layout, objective: ForceObjective, status: SolveStatus,
                   padded: Optional[FloatArray], wrench: FloatArray, iterations: int,
                   solve_time: float, solver: str = 'clarabel') -> ForceSolution:
    """
    Assemble a ForceSolution from the padded stacked variables (None: zero forces).

    ``padded`` is the (N + 1,) stacked contact variables followed by a 0.0 (see _Layout).
    """
    zero = padded is None or not bool(np.isfinite(padded).all())
    if zero:
        if status in (SolveStatus.OPTIMAL, SolveStatus.INACCURATE):
            status = SolveStatus.NUMERICAL_ERROR
        padded = np.zeros(layout.num_variables + 1)
    assert padded is not None
    count = layout.num_contacts
    forces = padded[layout.force_index]
    torsion = padded[layout.torsion_index]
    mapped = layout.outputs @ padded
    world_forces = mapped[:3 * count].reshape(count, 3)
    world_torsion = mapped[3 * count:6 * count].reshape(count, 3)
    error = mapped[6 * count:] - wrench
    residual = math.sqrt(float(error @ error))
    value = 0.0 if zero else _objective_value(objective, forces)
    for array in (forces, torsion, world_forces, world_torsion):
        array.setflags(write=False)
    return ForceSolution(status, forces, torsion, world_forces, world_torsion, value, residual,
                         int(iterations), float(solve_time), solver)


def _checked(solution: ForceSolution, layout: _Layout, bound: Optional[float],
             wrench: FloatArray, min_normal_force: float = 0.0) -> ForceSolution:
    """
    Return the solution, with 'optimal' lowered to 'inaccurate' if its forces fail the check.

    The check (:func:`grasp_planner.core._answer_check.answer_violation`): ``G f = w``, the
    cones, torsion limits, the bound and the minimum normal force, to
    :data:`ANSWER_TOLERANCE` relative to the wrench and the forces.
    """
    if solution.status is not SolveStatus.OPTIMAL:
        return solution
    violation = answer_violation(layout.friction, layout.torsional_friction, solution.forces,
                                 solution.torsion, solution.residual, wrench, bound,
                                 min_normal_force)
    if violation <= ANSWER_TOLERANCE:
        return solution
    return dataclasses.replace(solution, status=SolveStatus.INACCURATE)


#: From this friction coefficient on, the interior point method of ForceOptimizer leaves out
#: the row f_z >= 0 that the friction cone implies (mu f_z >= ||f_t||): its iterates are inside
#: the cone, and a residual r of that cone bounds f_z below by -r / mu.
IMPLIED_NORMAL_FRICTION = 0.1


@dataclass(frozen=True, eq=False)
class _Socp:
    """
    Clarabel data of problem 5.5: min 1/2 x'Px + q'x s.t. b - A x in K.

    Rows are ordered zero cone (the n wrench rows first), nonnegative cone, then one second-order
    cone per friction cone and per epigraph constraint ``||f_i|| <= s``.
    """

    P: tuple[IntArray, IntArray, FloatArray]   # (V, V) upper triangle: unique triplets
    q: FloatArray          # (V,)
    A: tuple[IntArray, IntArray, FloatArray]   # (M, V): unique triplets
    b: FloatArray          # (M,) with zeros in the n wrench rows
    wrench_rows: int       # n
    zero_rows: int         # the n wrench rows and the rows fixing variables to 0
    nonnegative_rows: int
    soc_dims: tuple[int, ...]
    implied_rows: tuple[int, ...]   # nonnegative rows f_z >= 0 implied by a friction cone
    bound_rows: tuple[int, ...]        # rows of b holding max_normal_force
    normal_rows: tuple[int, ...]       # rows of b holding -min_normal_force (f_z >= F)
    cap_row: Optional[int]             # secondary problem: the zero row s = cap of b
    pattern: '_CscPattern'             # the CSC layout shared by the problems of a structure

    def csc_matrices(self) -> tuple[Any, Any]:
        """Return P and A as scipy CSC matrices (Clarabel's input)."""
        layout = self.pattern
        return layout.p_matrix, sparse.csc_matrix(
            (self.A[2][layout.order], layout.indices, layout.indptr),
            shape=(self.b.shape[0], self.q.shape[0]))

    @property
    def cones(self) -> list[Any]:
        """Clarabel's cone list of the rows (zero, nonnegative if any, second-order)."""
        import clarabel  # the Clarabel backend's import: not needed by the others

        cones: list[Any] = [clarabel.ZeroConeT(self.zero_rows)]
        if self.nonnegative_rows:
            cones.append(clarabel.NonnegativeConeT(self.nonnegative_rows))
        cones.extend(clarabel.SecondOrderConeT(dim) for dim in self.soc_dims)
        return cones


def _build_socp(grasp: Grasp, layout: _Layout, objective: ForceObjective,
                max_normal_force: Optional[float], secondary: bool = False) -> _Socp:
    """
    Return the SOCP of problem 5.5 (rows: docs/core.md).

    ``secondary``: the problem of the unique target instead (:class:`ForceProblem`): the
    epigraph rows ``||f_i|| <= s`` with s fixed by a zero row to the cap written into b per
    solve, and the objective ``sum_i ||f_i||^2 + (lambda tau_i)^2`` (lambda the grasp's
    torque scale), strictly convex in the contact variables.

    Every row but the n wrench rows depends only on the contacts' models, dimensions, friction
    and torsional friction and on the options, not on where the contacts are: that part comes
    from :func:`_socp_rows`, built once per such structure, and only the grasp map is new.
    """
    key = (tuple((c.model, c.dim, float(c.friction), float(c.torsional_friction))
                 for c in grasp.contacts),
           objective, max_normal_force, secondary, float(grasp.torque_scale) if secondary
           else None)
    rows = _SOCP_ROWS.get(key)
    if rows is None:
        rows = _socp_rows(grasp, layout, objective, max_normal_force, secondary)
        if len(_SOCP_ROWS) >= _SOCP_ROWS_LIMIT:
            _SOCP_ROWS.clear()
        _SOCP_ROWS[key] = rows
    matrix = layout.grasp_map
    a_matrix = (np.concatenate([rows.equality_rows, rows.A[0]]),
                np.concatenate([rows.equality_cols, rows.A[1]]),
                np.concatenate([matrix.reshape(-1), rows.A[2]]))
    return _Socp(rows.P, rows.q, a_matrix, rows.b, rows.wrench_rows, rows.zero_rows,
                 rows.nonnegative_rows, rows.soc_dims, rows.implied_rows, rows.bound_rows,
                 rows.normal_rows, rows.cap_row, rows.pattern)


#: The SOCP rows of each structure seen (:func:`_socp_rows`), at most this many kept.
_SOCP_ROWS_LIMIT = 256
_SOCP_ROWS: dict[Any, '_SocpRows'] = {}


@dataclass(frozen=True, eq=False)
class _CscPattern:
    """
    What :func:`_csc` derives from the triplets' positions alone, for one structure.

    ``p_matrix`` is P itself (it has no entry that depends on the positions); A's values in
    triplet order, taken at ``order``, are its CSC data for ``indices`` and ``indptr``.
    """

    p_matrix: Any
    order: IntArray
    indices: IntArray
    indptr: IntArray


@dataclass(frozen=True, eq=False)
class _SocpRows:
    """The rows of a :class:`_Socp` other than the wrench rows, and the wrench rows' pattern."""

    P: tuple[IntArray, IntArray, FloatArray]
    q: FloatArray
    A: tuple[IntArray, IntArray, FloatArray]   # the rows after the n wrench rows
    b: FloatArray
    equality_rows: IntArray                    # the (n, V) wrench rows' pattern, row-major
    equality_cols: IntArray
    wrench_rows: int
    zero_rows: int
    nonnegative_rows: int
    soc_dims: tuple[int, ...]
    implied_rows: tuple[int, ...]
    bound_rows: tuple[int, ...]
    normal_rows: tuple[int, ...]
    cap_row: Optional[int]
    pattern: _CscPattern


def _socp_rows(grasp: Grasp, layout: _Layout, objective: ForceObjective,
               max_normal_force: Optional[float], secondary: bool) -> _SocpRows:
    """Return the rows of :func:`_build_socp` that do not depend on the contacts' positions."""
    n = grasp.wrench_dim
    total = layout.num_variables
    epigraph = objective is ForceObjective.MIN_MAX_FORCE or secondary
    num_vars = total + 1 if epigraph else total
    s_col = total
    rows = ConeRows()
    zero = rows.zero
    nonneg = rows.nonnegative
    socs = rows.second_order
    implied: list[int] = []
    bounds: list[int] = []
    normals: list[int] = []
    for cols, contact in zip(contact_force_slices(grasp.contacts), grasp.contacts):
        start = cols.start
        model = model_of(contact)
        roles = model.roles(contact.dim)
        normal = start + roles.normal
        force_cols = [start + offset for offset in sorted(roles.forces.values())]
        model.add_cone_rows(contact, start, rows)
        # Explicit even where mu f_z >= ||f_t|| implies it: with a tiny mu the cone's tolerance
        # would let f_z go negative. The interior point method drops it where mu is not tiny.
        if model.frictional and contact.friction >= IMPLIED_NORMAL_FRICTION:
            implied.append(len(nonneg.rhs))
        normals.append(len(nonneg.rhs))
        nonneg.add([(normal, -1.0)])
        if max_normal_force is not None:
            bounds.append(len(nonneg.rhs))
            nonneg.add([(normal, 1.0)], max_normal_force)
        if epigraph:
            if len(force_cols) == 1:
                nonneg.add([(s_col, -1.0), (force_cols[0], 1.0)])
            else:
                rows.add_cone([[(s_col, -1.0)]] + [[(col, -1.0)] for col in force_cols])
    cap_row = None
    if secondary:
        cap_row = n + len(zero.rhs)
        zero.add([(s_col, 1.0)])

    eq_rows, eq_cols = np.nonzero(np.ones((n, total)))
    row_blocks = [np.asarray(zero.rows, dtype=np.intp) + n]
    col_blocks = [np.asarray(zero.cols, dtype=np.intp)]
    val_blocks = [np.asarray(zero.vals, dtype=np.float64)]
    rhs_blocks = [np.zeros(n), np.asarray(zero.rhs)]
    offset = n + len(zero.rhs)
    zero_rows = offset
    blocks = [nonneg] + socs
    for index, block in enumerate(blocks):
        if index == 0 and not block.rhs:
            continue
        row_blocks.append(np.asarray(block.rows, dtype=np.intp) + offset)
        col_blocks.append(np.asarray(block.cols, dtype=np.intp))
        val_blocks.append(np.asarray(block.vals, dtype=np.float64))
        rhs_blocks.append(np.asarray(block.rhs))
        offset += len(block.rhs)
    # Triplets: Clarabel gets CSC matrices (built only when a Clarabel solver is), the interior
    # point method dense ones.
    a_rest = (np.concatenate(row_blocks), np.concatenate(col_blocks),
              np.concatenate(val_blocks))
    q = np.zeros(num_vars)
    if epigraph and not secondary:
        q[s_col] = 1.0
    if objective is ForceObjective.MIN_SUM_SQUARES or secondary:
        squared = np.sort(layout.force_index[layout.force_index < total])
        weights = np.full(squared.shape, 2.0)
        if secondary:
            torsion = np.sort(layout.torsion_index[layout.torsion_index < total])
            squared = np.concatenate([squared, torsion])
            weights = np.concatenate([weights, np.full(torsion.shape,
                                                       2.0 * grasp.torque_scale ** 2)])
        p_matrix = (squared, squared, weights)
    else:
        p_matrix = (np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0))
    b = np.concatenate(rhs_blocks)
    # The CSC layout of A (the order _csc sorts its triplets in) and P, once per structure.
    order, indices, indptr = _csc_layout(np.concatenate([eq_rows, a_rest[0]]),
                                         np.concatenate([eq_cols, a_rest[1]]), num_vars)
    pattern = _CscPattern(_csc(*p_matrix, (num_vars, num_vars)), order, indices, indptr)
    # Shared by every problem of this structure: nothing may write to them.
    for array in (*p_matrix, q, *a_rest, b, eq_rows, eq_cols, order, indices, indptr):
        array.setflags(write=False)
    return _SocpRows(p_matrix, q, a_rest, b, eq_rows, eq_cols, n, zero_rows, len(nonneg.rhs),
                     tuple(len(cone.rhs) for cone in socs), tuple(implied),
                     tuple(zero_rows + row for row in bounds),
                     tuple(zero_rows + row for row in normals), cap_row, pattern)


def _dense(triplets: tuple[IntArray, IntArray, FloatArray], shape: tuple[int, int]) -> FloatArray:
    """Dense matrix from unique triplets."""
    matrix = np.zeros(shape)
    matrix[triplets[0], triplets[1]] = triplets[2]
    return matrix


def _csc_layout(rows: IntArray, cols: IntArray,
                columns: int) -> tuple[IntArray, IntArray, IntArray]:
    """Return (order, indices, indptr): the CSC layout of unique triplets at these positions."""
    order = np.lexsort((rows, cols))
    indptr = np.zeros(columns + 1, dtype=np.int64)
    np.cumsum(np.bincount(cols, minlength=columns), out=indptr[1:])
    return order, rows[order].astype(np.int64), indptr


def _csc(rows: IntArray, cols: IntArray, vals: FloatArray, shape: tuple[int, int]) -> Any:
    """CSC matrix from unique triplets, sorted here (cheaper than scipy's COO conversion)."""
    order, indices, indptr = _csc_layout(rows, cols, shape[1])
    return sparse.csc_matrix((vals[order], indices, indptr), shape=shape)

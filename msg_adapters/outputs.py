"""
Planner results to messages: grasp and contact PoseArrays, score and wrench tables.

Tables are std_msgs/Float64MultiArray in row-major order with a labelled 2-D layout (the
MultiArrayLayout convention): ``dim[0]`` labels the rows with ``size = rows`` and
``stride = rows * cols``; ``dim[1]`` labels the columns with their names, comma separated,
``size = cols`` and ``stride = cols``; ``data_offset`` elements precede the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence

from geometry_msgs.msg import PoseArray
from grasp_planner.core import Contact
from msg_adapters._typing import ArrayLike, FloatArray
from msg_adapters.errors import BAD_LAYOUT, NON_FINITE, RejectedInput, TOO_MANY_POINTS
from msg_adapters.frames import check_max_points, DEFAULT_MAX_POINTS
from msg_adapters.poses import contacts_to_pose_array
from msg_adapters.transforms import as_transform, TransformLike, transforms_to_poses
import numpy as np
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout

#: The first columns of ``~/grasp_scores``, in this order; more may follow.
SCORE_COLUMNS = ('score', 'epsilon', 'volume', 'force_closure', 'max_contact_force')
#: Row label of ``~/grasp_scores``.
SCORE_ROW_LABEL = 'grasps'
#: Columns of ``~/contact_wrenches``.
WRENCH_COLUMNS = ('fx', 'fy', 'fz', 'tx', 'ty', 'tz')
#: Row label of ``~/contact_wrenches``.
WRENCH_ROW_LABEL = 'contacts'


def ranked_grasps_to_pose_array(grasps: Sequence[Any], frames: Sequence[TransformLike],
                                header: Header,
                                object_transform: Optional[TransformLike] = None) -> PoseArray:
    """
    Build ``~/ranked_grasps``: one grasp frame per ranked grasp, best first.

    Parameters
    ----------
    grasps : sequence of RankedGrasp
        The ranking, best first (only its length is used).
    frames : sequence of Transform or (R, t)
        One grasp frame per grasp, in the object frame; the convention of the grasp frame is
        the caller's.

    header, object_transform
        The output header and ``T_header_object``, as
        :func:`msg_adapters.poses.contacts_to_pose_array` takes them.

    Raises
    ------
    ValueError
        when frames and grasps differ in number, or a frame is not a finite rigid transform.

    """
    if len(frames) != len(grasps):
        raise ValueError(f'{len(frames)} frames for {len(grasps)} grasps')
    msg = PoseArray(header=header)
    if frames:
        pairs = [as_transform(frame) for frame in frames]
        msg.poses = transforms_to_poses(object_transform,
                                        np.array([rotation for rotation, _ in pairs]),
                                        np.array([translation for _, translation in pairs]))
    return msg


def grasp_contacts_to_pose_array(grasps: Sequence[Any], header: Header,
                                 object_transform: Optional[TransformLike] = None) -> PoseArray:
    """
    Build ``~/grasp_contacts``: the contact frames of every ranked grasp, in order.

    Parameters
    ----------
    grasps : sequence of RankedGrasp or Grasp
        Each with ``.grasp.contacts`` (RankedGrasp) or ``.contacts`` (Grasp), best first.

    header, object_transform
        The output header and ``T_header_object``, as
        :func:`msg_adapters.poses.contacts_to_pose_array` takes them.

    Returns
    -------
    PoseArray with ``fingers`` poses per grasp, grasp after grasp (z = inward normal, x = t1)

    """
    contacts: list[Contact] = []
    for ranked in grasps:
        grasp = getattr(ranked, 'grasp', ranked)
        contacts.extend(grasp.contacts)
    return contacts_to_pose_array(contacts, header, object_transform)


def table_to_multiarray(values: ArrayLike, row_label: str,
                        column_labels: Sequence[str]) -> Float64MultiArray:
    """
    Build a labelled 2-D Float64MultiArray.

    Parameters
    ----------
    values : (rows, cols) float
        The table, finite.
    row_label : str
        Label of dim[0].
    column_labels : sequence of str
        The cols column names, joined with ',' into the label of dim[1].

    Raises
    ------
    ValueError
        for a shape that does not match the labels, a comma in a name, or non-finite values
        (the node never publishes NaN or Inf).

    """
    cols = len(column_labels)
    table = np.asarray(values, dtype=np.float64)
    if table.size == 0:
        table = table.reshape(0, cols)
    if table.ndim != 2 or table.shape[1] != cols:
        raise ValueError(f'values must have shape (rows, {cols}), got {table.shape}')
    if any(',' in name or not name for name in column_labels):
        raise ValueError(f'column names must be non-empty without commas: {column_labels}')
    if not np.all(np.isfinite(table)):
        raise ValueError('table values must be finite')
    rows = table.shape[0]
    layout = MultiArrayLayout(dim=[
        MultiArrayDimension(label=row_label, size=rows, stride=rows * cols),
        MultiArrayDimension(label=','.join(column_labels), size=cols, stride=cols),
    ], data_offset=0)
    msg = Float64MultiArray(layout=layout)
    msg.data = table.reshape(-1).tolist()
    return msg


def multiarray_to_table(msg: Float64MultiArray, *, row_label: str,
                        max_rows: int = DEFAULT_MAX_POINTS) -> tuple[tuple[str, ...], FloatArray]:
    """
    Parse a labelled 2-D Float64MultiArray written by :func:`table_to_multiarray`.

    Parameters
    ----------
    msg : std_msgs/Float64MultiArray
        A labelled 2-D table.
    row_label : str
        The expected label of dim[0].
    max_rows : int
        Largest accepted number of rows.

    Returns
    -------
    column names (cols,) and values (rows, cols) float

    Raises
    ------
    RejectedInput
        'bad_layout' for a layout that breaks the convention or disagrees with the data,
        'too_many_points' beyond max_rows, 'non_finite' for NaN or Inf.

    """
    check_max_points(max_rows)
    dims = list(msg.layout.dim)
    if len(dims) != 2:
        raise RejectedInput(BAD_LAYOUT, f'expected 2 layout dimensions, got {len(dims)}')
    if dims[0].label != row_label:
        raise RejectedInput(BAD_LAYOUT, f'dim[0].label is {dims[0].label!r}, expected '
                            f'{row_label!r}')
    rows, cols = int(dims[0].size), int(dims[1].size)
    columns = tuple(dims[1].label.split(','))
    if len(columns) != cols or not all(columns):
        raise RejectedInput(BAD_LAYOUT, f'dim[1].label {dims[1].label!r} does not name '
                            f'{cols} columns')
    if rows > max_rows:
        raise RejectedInput(TOO_MANY_POINTS, f'{rows} rows exceed max_rows {max_rows}')
    if int(dims[0].stride) != rows * cols or int(dims[1].stride) != cols:
        raise RejectedInput(BAD_LAYOUT, f'strides ({dims[0].stride}, {dims[1].stride}) do not '
                            f'match a {rows} x {cols} row-major table')
    offset = int(msg.layout.data_offset)
    if len(msg.data) != offset + rows * cols:
        raise RejectedInput(BAD_LAYOUT, f'data has {len(msg.data)} values, data_offset + rows '
                            f'x cols = {offset + rows * cols}')
    values = np.asarray(msg.data, dtype=np.float64)[offset:].reshape(rows, cols)
    if not np.all(np.isfinite(values)):
        raise RejectedInput(NON_FINITE, 'table holds NaN or Inf')
    return columns, values


def max_contact_force(solution: Any) -> float:
    """
    Return the largest contact force magnitude ``max_i |f_i|`` [N] of a ForceSolution.

    Parameters
    ----------
    solution : ForceSolution
        Or any object with ``.world_forces`` (k, 3) [N].

    """
    forces = np.asarray(solution.world_forces, dtype=np.float64).reshape(-1, 3)
    return float(np.max(np.linalg.norm(forces, axis=1))) if forces.shape[0] else 0.0


def scores_to_multiarray(grasps: Sequence[Any], max_contact_forces: ArrayLike,
                         extra_columns: Optional[Mapping[str, ArrayLike]] = None
                         ) -> Float64MultiArray:
    """
    Build ``~/grasp_scores``: one row per ranked grasp, columns :data:`SCORE_COLUMNS` + extra.

    Parameters
    ----------
    grasps : sequence of RankedGrasp
        Each with ``.score`` and ``.quality`` (``.epsilon``, ``.volume``, ``.force_closure``),
        best first.
    max_contact_forces : (rows,) float [N]
        The largest contact force of each grasp's force solution (see
        :func:`max_contact_force`); the caller chooses the value for grasps it did not solve,
        which must be finite.
    extra_columns : mapping of str to (rows,) float, or None
        Further columns, appended in mapping order.

    Raises
    ------
    ValueError
        for mismatched lengths or non-finite values.

    """
    rows = len(grasps)
    forces = np.asarray(max_contact_forces, dtype=np.float64).reshape(-1)
    if forces.shape != (rows,):
        raise ValueError(f'max_contact_forces has {forces.size} values for {rows} grasps')
    columns = [
        [float(g.score) for g in grasps],
        [float(g.quality.epsilon) for g in grasps],
        [float(g.quality.volume) for g in grasps],
        [1.0 if g.quality.force_closure else 0.0 for g in grasps],
        forces.tolist(),
    ]
    names = list(SCORE_COLUMNS)
    for name, column in (extra_columns or {}).items():
        values = np.asarray(column, dtype=np.float64).reshape(-1)
        if values.shape != (rows,):
            raise ValueError(f'extra column {name!r} has {values.size} values for {rows} grasps')
        names.append(name)
        columns.append(values.tolist())
    table = np.array(columns, dtype=np.float64).reshape(len(names), rows).T
    return table_to_multiarray(table, SCORE_ROW_LABEL, names)


@dataclass(frozen=True, eq=False)
class ScoreTable:
    """
    A parsed ``~/grasp_scores`` message.

    columns : column names, beginning with :data:`SCORE_COLUMNS`
    values : (rows, cols) float
    """

    columns: tuple[str, ...]
    values: FloatArray

    def column(self, name: str) -> FloatArray:
        """Return the (rows,) column called name; KeyError when absent."""
        if name not in self.columns:
            raise KeyError(name)
        return self.values[:, self.columns.index(name)]

    @property
    def score(self) -> FloatArray:
        """(rows,) ranking score."""
        return self.column('score')

    @property
    def epsilon(self) -> FloatArray:
        """(rows,) epsilon quality."""
        return self.column('epsilon')

    @property
    def volume(self) -> FloatArray:
        """(rows,) wrench hull volume."""
        return self.column('volume')

    @property
    def force_closure(self) -> np.ndarray:
        """(rows,) bool force closure flags."""
        return self.column('force_closure') > 0.5

    @property
    def max_contact_force(self) -> FloatArray:
        """(rows,) largest contact force [N]."""
        return self.column('max_contact_force')


def multiarray_to_scores(msg: Float64MultiArray,
                         max_rows: int = DEFAULT_MAX_POINTS) -> ScoreTable:
    """
    Parse ``~/grasp_scores``.

    Raises
    ------
    RejectedInput
        as :func:`multiarray_to_table`; 'bad_layout' when the columns do not begin with
        :data:`SCORE_COLUMNS`.

    """
    columns, values = multiarray_to_table(msg, row_label=SCORE_ROW_LABEL, max_rows=max_rows)
    if columns[:len(SCORE_COLUMNS)] != SCORE_COLUMNS:
        raise RejectedInput(BAD_LAYOUT, f'score columns {",".join(columns)!r} do not begin '
                            f'with {",".join(SCORE_COLUMNS)!r}')
    values.setflags(write=False)
    return ScoreTable(columns, values)


def force_solution_to_wrenches(solution: Any, grasp: Any,
                               object_transform: Optional[TransformLike] = None) -> FloatArray:
    """
    Return the per-contact target wrenches ``[fx fy fz tx ty tz]`` of a force solution.

    Parameters
    ----------
    solution : ForceSolution
        Or any object with ``.world_forces`` (k, 3) [N] in the object frame and ``.torsion``
        (k,) [N m].
    grasp : Grasp or RankedGrasp
        The grasp solved (``.contacts`` or ``.grasp.contacts``).
    object_transform : Transform or (R, t) or None
        ``T_world_object``; None keeps the object frame.

    Returns
    -------
    (k, 6) float: the force each finger applies at its contact, and the torque it applies
    about its contact point, which is the soft-finger torsion about the inward normal
    (0 for other models), in the world frame

    Raises
    ------
    ValueError
        for mismatched sizes or non-finite forces.

    """
    contacts = getattr(grasp, 'grasp', grasp).contacts
    forces = np.asarray(solution.world_forces, dtype=np.float64).reshape(-1, 3)
    torsion = np.asarray(solution.torsion, dtype=np.float64).reshape(-1)
    if forces.shape[0] != len(contacts) or torsion.shape[0] != len(contacts):
        raise ValueError(f'{forces.shape[0]} forces and {torsion.shape[0]} torsions for '
                         f'{len(contacts)} contacts')
    normals = np.array([c.normal for c in contacts], dtype=np.float64).reshape(-1, 3)
    transform = as_transform(object_transform)
    wrenches = np.hstack([transform.rotate(forces), transform.rotate(torsion[:, None] * normals)])
    if not np.all(np.isfinite(wrenches)):
        raise ValueError('contact wrenches must be finite')
    return wrenches


def contact_wrenches_to_multiarray(wrenches: ArrayLike) -> Float64MultiArray:
    """
    Build ``~/contact_wrenches`` from (k, 6) wrenches ``[fx fy fz tx ty tz]`` [N, N m].

    Raises
    ------
    ValueError
        for a wrong shape or non-finite values.

    """
    return table_to_multiarray(wrenches, WRENCH_ROW_LABEL, WRENCH_COLUMNS)


def multiarray_to_contact_wrenches(msg: Float64MultiArray,
                                   max_rows: int = DEFAULT_MAX_POINTS) -> FloatArray:
    """
    Parse ``~/contact_wrenches`` into (k, 6) wrenches ``[fx fy fz tx ty tz]``.

    Raises
    ------
    RejectedInput
        as :func:`multiarray_to_table`; 'bad_layout' unless the columns are exactly
        ``fx,fy,fz,tx,ty,tz``.

    """
    columns, values = multiarray_to_table(msg, row_label=WRENCH_ROW_LABEL, max_rows=max_rows)
    if columns != WRENCH_COLUMNS:
        raise RejectedInput(BAD_LAYOUT, f'wrench columns {",".join(columns)!r} are not '
                            f'{",".join(WRENCH_COLUMNS)!r}')
    return values

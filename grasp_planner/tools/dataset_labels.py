"""
The rows of the grasp database: labelling parameters, schema, seeds, and labelling one mesh.

:func:`label_object` is the pure function the tool runs per mesh (in this process or as a Ray
task) and :func:`database_schema` the layout of its table (docs/dataset.md);
:mod:`grasp_planner.tools.dataset` is the command line.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
import hashlib
import json
import os
from pathlib import Path
import tempfile
import time
from typing import Any, Optional
import warnings

from grasp_planner import __version__
from grasp_planner.core import (
    check_object_size,
    ContactModel,
    ForceObjective,
    ForceSolution,
    GraspPlannerError,
    InvalidInputError,
    load_object_model,
    load_quality_kernels,
)
from grasp_planner.core.frames import grasp_frame
from grasp_planner.core.robust import ROBUST_METRICS, Uncertainty
from grasp_planner.planning.force_targets import target_options
from grasp_planner.planning.inputs import STANDARD_GRAVITY
from grasp_planner.planning.parameters import ParameterValue, SPECS
from grasp_planner.planning.pipeline import (
    force_optimizers,
    ForceSettings,
    rank_candidates,
    RankingSettings,
    RobustSettings,
    sample_candidates,
    solve_forces,
    torque_scale_for,
)
import numpy as np
from scipy.spatial.transform import Rotation

try:
    import pyarrow as pa
    import pyarrow.parquet as pq
except ImportError:  # pragma: no cover - only without the 'dataset' extra
    pa = None
    pq = None

#: Version tag of the database layout, in the manifest and in every object file.
FORMAT = 'grasp_planner.dataset/1'
#: Key of the JSON document in each object file's Parquet key-value metadata.
METADATA_KEY = b'grasp_planner.dataset'
#: The node parameter (grasp_planner/planning/parameters.py) each labelling parameter is, by
#: field of LabelParameters: its type, default, range and choices come from that table, so that
#: a label is what the node computes with its defaults, except as OWN_DEFAULTS and OWN_BOUNDS
#: say.
NODE_PARAMETERS = {
    'fingers': 'fingers', 'candidates': 'mesh_candidates', 'grasps_per_object': 'max_grasps',
    'robust_samples': 'robust_samples', 'seed': 'mesh_seed', 'density': 'object_density',
    'friction': 'friction_coefficient', 'torsional_friction': 'torsional_friction',
    'cone_edges': 'cone_edges', 'metric': 'quality_metric', 'position_std': 'position_std',
    'normal_std': 'normal_std', 'friction_std': 'friction_std',
    'max_normal_force': 'max_normal_force', 'mesh_scale': 'mesh_scale',
    'friction_margin': 'friction_margin', 'min_normal_force': 'min_normal_force',
    'force_optimum_tolerance': 'force_optimum_tolerance',
}
#: The force target parameters, and the values that make the exact optimum.
TARGETS = {'friction_margin': 0.0, 'min_normal_force': 0.0, 'force_optimum_tolerance': 0.0}
#: Soft-finger torsional coefficient gamma [m] of two-finger grasps by default (the node's 0
#: is a hard finger; two fingers here are soft fingers).
DEFAULT_TORSIONAL_FRICTION = 0.005
#: Defaults of the dataset's own.
OWN_DEFAULTS: dict[str, ParameterValue] = {'torsional_friction': DEFAULT_TORSIONAL_FRICTION}
#: Ranges of the dataset's own, (low, high or None for none, low excluded): a grasp needs
#: candidates, and no message limits their number (the node's max_candidates); 0 robust
#: samples leave the robust columns null; the seed is the base of a SeedSequence of 63 bits,
#: recorded in the manifest; soft fingers need gamma > 0.
OWN_BOUNDS: dict[str, tuple[float, Optional[float], bool]] = {
    'candidates': (1, None, False),
    'robust_samples': (0, SPECS['robust_samples'].bounds[1], False),
    'seed': (0, 2 ** 63 - 1, False),
    'torsional_friction': (0.0, SPECS['torsional_friction'].bounds[1], True),
}
#: Objective of the force optimization.
FORCE_OBJECTIVE = ForceObjective.MIN_MAX_FORCE.value

#: Error stages. 'discover', 'load' and 'label' are the mesh's fault (a bad file, a mesh the
#: core rejects): a rerun skips them while the mesh is unchanged. 'internal' (an unexpected
#: exception: a bug or the environment) and 'worker' (a task Ray lost) are retried by a rerun.
STAGES = ('discover', 'load', 'label', 'internal', 'worker')
RETRIED_STAGES = ('internal', 'worker')


def label_default(name: str) -> ParameterValue:
    """Return the default of a labelling parameter: the node's, or the dataset's own."""
    return OWN_DEFAULTS.get(name, SPECS[NODE_PARAMETERS[name]].default)


def label_bounds(name: str) -> Optional[tuple[float, Optional[float], bool]]:
    """Return the range (low, high or None, low excluded) of a labelling parameter, or None."""
    if name in OWN_BOUNDS:
        return OWN_BOUNDS[name]
    bounds = SPECS[NODE_PARAMETERS[name]].bounds
    return None if bounds is None else (bounds[0], bounds[1], False)


def label_choices(name: str) -> tuple[str, ...]:
    """Return the choices of a labelling parameter: the node's nominal metrics for 'metric'."""
    return tuple(c for c in SPECS[NODE_PARAMETERS[name]].choices if c not in ROBUST_METRICS)


@dataclass(frozen=True)
class LabelParameters:
    """
    Everything the rows of a database depend on (the manifest's ``parameters``).

    Each field is a node parameter (:data:`NODE_PARAMETERS`): its default is the node's
    (:func:`label_default`), its type is checked against the table on import.

    Parameters
    ----------
    fingers : int
        Contacts per grasp, >= 1; 2 means soft fingers on antipodal pairs.
    candidates : int
        Candidates sampled per object (for 2 fingers, ``candidates // 2`` antipodal pairs;
        fewer when the sampler runs out of attempts).
    grasps_per_object : int
        The best this many force-closure grasps of an object are kept, >= 1.
    robust_samples : int
        Samples of the noise model per grasp; 0 leaves the robust columns null.
    seed : int
        Base seed >= 0 of the whole database.
    density : float
        Density [kg/m^3] giving the mass of a watertight mesh.
    friction : float
        Coulomb coefficient mu of every contact.
    torsional_friction : float
        Soft-finger coefficient gamma [m]; set to 0 for other finger counts than two (hard
        fingers), so that it never tells two databases of hard fingers apart.
    cone_edges : int
        Edges m of the linearized friction cones of the quality metrics.
    metric : str
        Ranking metric, one of the node's nominal metrics (:func:`label_choices`).
    position_std : float
        Noise model: contact position standard deviation [m].
    normal_std : float
        Noise model: contact normal standard deviation [rad].
    friction_std : float
        Noise model: friction coefficient standard deviation.
    max_normal_force : float
        Bound [N] on every contact normal force in the force optimization; 0 = unbounded.
    mesh_scale : float
        Factor taking the mesh coordinates to meters (0.001 for millimetres); a mesh larger
        than a graspable object after it is recorded as failed, naming ``--mesh-scale``.
    friction_margin, min_normal_force, force_optimum_tolerance : float
        The node's force targets (docs/core.md, "Targets that survive execution"); all 0 is
        the exact min-max optimum, what databases made before these options hold.

    """

    fingers: int = label_default('fingers')
    candidates: int = label_default('candidates')
    grasps_per_object: int = label_default('grasps_per_object')
    robust_samples: int = label_default('robust_samples')
    seed: int = label_default('seed')
    density: float = label_default('density')
    friction: float = label_default('friction')
    torsional_friction: float = label_default('torsional_friction')
    cone_edges: int = label_default('cone_edges')
    metric: str = label_default('metric')
    position_std: float = label_default('position_std')
    normal_std: float = label_default('normal_std')
    friction_std: float = label_default('friction_std')
    max_normal_force: float = label_default('max_normal_force')
    mesh_scale: float = label_default('mesh_scale')
    friction_margin: float = label_default('friction_margin')
    min_normal_force: float = label_default('min_normal_force')
    force_optimum_tolerance: float = label_default('force_optimum_tolerance')

    def __post_init__(self) -> None:
        if self.fingers != 2:
            object.__setattr__(self, 'torsional_friction', 0.0)

    @property
    def contact_model(self) -> ContactModel:
        """Soft fingers for two fingers, hard fingers otherwise."""
        return ContactModel.SOFT_FINGER if self.fingers == 2 else ContactModel.HARD_FINGER

    @property
    def uncertainty(self) -> Uncertainty:
        """The noise model of the robust quality."""
        return Uncertainty(self.position_std, self.normal_std, self.friction_std)

    def ranking_settings(self, robust_seed: int) -> RankingSettings:
        """
        Return the pipeline's ranking settings: by ``metric``, robust scores in its order.

        The robust quality (with ``robust_samples`` > 0) is that of every kept grasp, seeded
        per grasp from ``robust_seed`` (:func:`object_seeds`).
        """
        robust = RobustSettings(self.uncertainty, self.robust_samples, self.grasps_per_object,
                                robust_seed) if self.robust_samples > 0 else None
        return RankingSettings(self.fingers, self.cone_edges, self.metric,
                               self.grasps_per_object, robust)

    def force_settings(self) -> ForceSettings:
        """Return the pipeline's force settings: the exact cones, the targets, by Clarabel."""
        return ForceSettings(FORCE_OBJECTIVE, self.max_normal_force, 'clarabel',
                             self.cone_edges, tuple(target_options(self).items()))

    def as_dict(self) -> dict[str, Any]:
        """Return the parameters and the contact model they imply, JSON-ready."""
        result = asdict(self)
        result['contact_model'] = self.contact_model.value
        result['force_objective'] = FORCE_OBJECTIVE
        result['gravity'] = [0.0, 0.0, -STANDARD_GRAVITY]
        if self.mesh_scale == 1.0:
            del result['mesh_scale']  # databases made before the option resume unchanged
        if all(result[name] == value for name, value in TARGETS.items()):
            for name in TARGETS:  # the exact optimum, as before the target options
                del result[name]
        return result


def _check_against_the_table() -> None:
    """Refuse a LabelParameters field that is not a node parameter of the same type."""
    names = [item.name for item in fields(LabelParameters)]
    if names != list(NODE_PARAMETERS):
        raise TypeError(f'LabelParameters fields {names} differ from NODE_PARAMETERS')
    for item in fields(LabelParameters):
        kind = SPECS[NODE_PARAMETERS[item.name]].value_type
        if item.type not in (kind, kind.__name__):
            raise TypeError(f'LabelParameters.{item.name}: {item.type}, the node parameter '
                            f'{NODE_PARAMETERS[item.name]} is {kind.__name__}')


_check_against_the_table()


def _field(name: str, kind: Any, description: str, nullable: bool = False) -> Any:
    return pa.field(name, kind, nullable=nullable,
                    metadata={b'description': description.encode()})


def database_schema() -> Any:
    """
    Return the pyarrow schema of the object files (one row per ranked grasp).

    The descriptions are in each field's metadata (``field.metadata[b'description']``) and in
    the schema table of docs/dataset.md. Lists of positions, normals and forces are flattened
    ``fingers x 3`` values in contact order, object frame.
    """
    floats = pa.list_(pa.float64())
    return pa.schema([
        _field('object_id', pa.string(), 'mesh file stem'),
        _field('mesh_sha256', pa.string(), 'SHA-256 of the mesh file bytes, hex'),
        _field('grasp_rank', pa.int32(), '0 = best by the ranking metric'),
        _field('contact_indices', pa.list_(pa.int32()),
               "indices of the contacts into the object's candidate set"),
        _field('contact_positions', floats, 'fingers x 3 contact points, object frame [m]'),
        _field('contact_normals', floats, 'fingers x 3 unit inward normals, object frame'),
        _field('grasp_frame', floats,
               'grasp frame pose in the object frame: x, y, z [m], qx, qy, qz, qw (qw >= 0)'),
        _field('epsilon', pa.float64(), 'largest ball radius in the grasp wrench hull'),
        _field('volume', pa.float64(), 'volume of the grasp wrench hull'),
        _field('p_force_closure', pa.float64(),
               'fraction of noise-model samples in force closure', nullable=True),
        _field('p_low', pa.float64(), '95% Wilson interval of p_force_closure, low',
               nullable=True),
        _field('p_high', pa.float64(), '95% Wilson interval of p_force_closure, high',
               nullable=True),
        _field('epsilon_mean', pa.float64(), 'mean epsilon over the samples', nullable=True),
        _field('epsilon_quantile', pa.float64(),
               '10% quantile of epsilon over the samples (robust epsilon)', nullable=True),
        _field('force_feasible', pa.bool_(),
               'the force optimization against gravity found optimal forces'),
        _field('max_contact_force', pa.float64(),
               'largest contact force magnitude of the optimal forces [N]; null if infeasible',
               nullable=True),
        _field('contact_forces', floats,
               'fingers x 3 optimal contact forces, object frame [N]; null if infeasible',
               nullable=True),
        _field('object_mass', pa.float64(), 'object mass [kg]'),
        _field('torque_scale', pa.float64(), 'lambda = 1 / object radius [1/m] of the metrics'),
        _field('fingers', pa.int32(), 'contacts per grasp'),
        _field('contact_model', pa.string(), 'hard_finger or soft_finger'),
        _field('friction', pa.float64(), 'Coulomb friction coefficient mu'),
        _field('torsional_friction', pa.float64(), 'soft-finger coefficient gamma [m]'),
        _field('cone_edges', pa.int32(), 'friction cone edges of the metrics'),
        _field('seed', pa.int64(), 'base seed of the database'),
    ])


def object_seeds(seed: int, mesh_sha256: str) -> tuple[int, int]:
    """
    Derive an object's candidate and robust-sampling seeds from the base seed and its hash.

    ``numpy.random.SeedSequence(seed, spawn_key=<the hash as eight 32-bit words>)``, its first
    two 64-bit words shifted to 63 bits: the same (seed, mesh bytes) always give the same
    seeds, whatever the object's name, position in MESH_DIR or worker.

    Parameters
    ----------
    seed : int
        Base seed >= 0.
    mesh_sha256 : str
        SHA-256 of the mesh bytes, 64 hex digits.

    Returns
    -------
    candidate_seed : int, seed of the candidate sampler
    robust_seed : int, base seed of the robust quality (per grasp via ``grasp_seed``)

    """
    digest = bytes.fromhex(mesh_sha256)
    words = tuple(int.from_bytes(digest[i:i + 4], 'big') for i in range(0, len(digest), 4))
    state = np.random.SeedSequence(seed, spawn_key=words).generate_state(2, dtype=np.uint64)
    return int(state[0] >> np.uint64(1)), int(state[1] >> np.uint64(1))


@dataclass(frozen=True, eq=False)
class ObjectResult:
    """
    The outcome of labelling one mesh: its table or its error.

    Attributes
    ----------
    object_id : str
        The mesh file stem.
    path : str
        The mesh file name in MESH_DIR.
    mesh_sha256 : str or None
        SHA-256 of the file bytes (None when the file could not be read).
    table : pyarrow.Table or None
        The rows (possibly none: an object without force-closure grasps), None on error.
    stage : str
        Where an error arose (one of :data:`STAGES`), '' on success.
    reason : str
        The error message, '' on success.
    seconds : float
        Labelling wall time [s] (not part of the database).
    cpu_seconds : float
        Labelling CPU time [s] of the worker process.
    worker : int
        Process id of the worker that labelled it.

    """

    object_id: str
    path: str
    mesh_sha256: Optional[str]
    table: Any = None
    stage: str = ''
    reason: str = ''
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    worker: int = 0

    @property
    def ok(self) -> bool:
        """True when the object was labelled."""
        return self.table is not None

    @property
    def grasps(self) -> int:
        """Number of rows."""
        return 0 if self.table is None else self.table.num_rows

    def error_record(self) -> dict[str, Any]:
        """Return the JSON record of ``_errors.jsonl``."""
        return {'object_id': self.object_id, 'path': self.path,
                'mesh_sha256': self.mesh_sha256, 'stage': self.stage, 'reason': self.reason}


def _grasp_row(rank: int, item: Any, solution: ForceSolution) -> dict[str, Any]:
    grasp = item.grasp
    rotation, origin = grasp_frame(grasp)
    quaternion = Rotation.from_matrix(rotation).as_quat(canonical=True)
    row: dict[str, Any] = {
        'grasp_rank': rank,
        'contact_indices': [int(i) for i in item.contact_indices],
        'contact_positions': grasp.positions.reshape(-1).tolist(),
        'contact_normals': grasp.normals.reshape(-1).tolist(),
        'grasp_frame': origin.tolist() + quaternion.tolist(),
        'epsilon': float(item.quality.epsilon),
        'volume': float(item.quality.volume),
    }
    robust = getattr(item, 'robust', None)
    if robust is not None:
        row.update(p_force_closure=float(robust.p_force_closure),
                   p_low=float(robust.p_interval[0]), p_high=float(robust.p_interval[1]),
                   epsilon_mean=float(robust.epsilon_mean),
                   epsilon_quantile=float(robust.epsilon_quantile))
    else:
        row.update(p_force_closure=None, p_low=None, p_high=None, epsilon_mean=None,
                   epsilon_quantile=None)
    row['force_feasible'] = bool(solution.ok)
    row['max_contact_force'] = float(solution.max_contact_force) if solution.ok else None
    row['contact_forces'] = solution.world_forces.reshape(-1).tolist() if solution.ok \
        else None
    return row


def _load_model(name: str, data: bytes, density: float,
                scale: float = 1.0) -> tuple[Any, list[str]]:
    """Load a mesh from its bytes; return the model and the warnings of loading it."""
    with tempfile.TemporaryDirectory(prefix='grasp_planner_dataset_') as directory:
        # load_object_model reads files: the bytes go to a file of the same name (its
        # extension is the format), and that temporary path becomes the name in messages.
        temporary = Path(directory) / name
        temporary.write_bytes(data)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            try:
                model = load_object_model(temporary, density=density, scale=scale)
                check_object_size(model, scale_hint='pass --mesh-scale 0.001')
            except InvalidInputError as error:
                raise InvalidInputError(str(error).replace(str(temporary), name)) from error
        return model, [str(w.message).replace(str(temporary), name) for w in caught]


def label_object(path: str, data: bytes, params: LabelParameters) -> ObjectResult:
    """
    Label one mesh: its ranked grasps with robust quality and forces against gravity.

    A pure function of ``(path's name, data, params)``, run in this process or as a Ray task;
    it never raises for a bad mesh: the error comes back in the result.

    Parameters
    ----------
    path : str
        The mesh file name (its stem is the object id, its extension the format).
    data : bytes
        The file's bytes.
    params : LabelParameters
        The labelling parameters.

    Returns
    -------
    ObjectResult
        The object's table (with its Parquet metadata) or its error.

    """
    # Every process of a run (this one, each Ray worker) evaluates on the same path: the
    # compiled hull, or qhull in all of them where numba cannot load it.
    load_quality_kernels()
    start, cpu_start = time.perf_counter(), time.process_time()
    name = Path(path).name
    object_id = Path(name).stem
    sha = hashlib.sha256(data).hexdigest()
    candidate_seed, robust_seed = object_seeds(params.seed, sha)

    def failed(stage: str, reason: str) -> ObjectResult:
        return ObjectResult(object_id, name, sha, None, stage, reason,
                            time.perf_counter() - start, time.process_time() - cpu_start,
                            os.getpid())

    try:
        model, mesh_warnings = _load_model(name, data, params.density, params.mesh_scale)
    except GraspPlannerError as error:
        return failed('load', str(error))
    except Exception as error:  # noqa: B902 - any failure is recorded, not raised
        return failed('internal', f'{type(error).__name__}: {error}')
    try:
        # The planning pipeline of the node (grasp_planner.planning.pipeline): candidates on
        # the model, the ranking with the robust scores, the forces against gravity.
        candidates = sample_candidates(model, params.fingers, params.candidates,
                                       candidate_seed, params.friction, params.contact_model,
                                       params.torsional_friction)
        scale = torque_scale_for(0.0, model, candidates, model.center_of_mass)
        ranked = rank_candidates(candidates, model.center_of_mass, scale,
                                 params.ranking_settings(robust_seed))
        wrench = np.array([0.0, 0.0, model.mass * STANDARD_GRAVITY, 0.0, 0.0, 0.0])
        solutions = solve_forces(force_optimizers(ranked, params.force_settings()), wrench)
        rows = [_grasp_row(rank, item, solution)
                for rank, (item, solution) in enumerate(zip(ranked, solutions))]
    except GraspPlannerError as error:
        return failed('label', f'{type(error).__name__}: {error}')
    except Exception as error:  # noqa: B902 - any failure is recorded, not raised
        return failed('internal', f'{type(error).__name__}: {error}')
    common = {
        'object_id': object_id, 'mesh_sha256': sha, 'object_mass': float(model.mass),
        'torque_scale': float(model.auto_torque_scale), 'fingers': params.fingers,
        'contact_model': params.contact_model.value, 'friction': params.friction,
        'torsional_friction': params.torsional_friction, 'cone_edges': params.cone_edges,
        'seed': params.seed,
    }
    metadata = {
        'format': FORMAT, 'object_id': object_id, 'path': name, 'mesh_sha256': sha,
        'parameters': params.as_dict(), 'grasp_planner_version': __version__,
        'object': {
            'mass': float(model.mass), 'volume': model.volume, 'radius': float(model.radius),
            'center_of_mass': model.center_of_mass.tolist(), 'faces': int(len(model.faces)),
            'candidates': len(candidates), 'candidate_seed': candidate_seed,
            'robust_seed': robust_seed,
        },
        'warnings': mesh_warnings,
    }
    schema = database_schema().with_metadata(
        {METADATA_KEY: json.dumps(metadata, sort_keys=True).encode()})
    columns = {column: [row[column] if column in row else common[column] for row in rows]
               for column in schema.names}
    table = pa.Table.from_pydict(columns, schema=schema)
    return ObjectResult(object_id, name, sha, table, '', '', time.perf_counter() - start,
                        time.process_time() - cpu_start, os.getpid())

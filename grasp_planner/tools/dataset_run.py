"""
Running the labelling: finding the meshes, the tasks in this process or on Ray, the summary.

:func:`run` labels MESH_DIR into DB_DIR for the command line of
:mod:`grasp_planner.tools.dataset`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import hashlib
import logging
import os
from pathlib import Path
import sys
import time
from typing import Any, Iterable, Iterator, Optional, Sequence, TextIO

from grasp_planner.core.mesh import SUPPORTED_EXTENSIONS
from grasp_planner.tools.dataset_labels import (
    label_object,
    LabelParameters,
    ObjectResult,
    pa,
    RETRIED_STAGES,
)
from grasp_planner.tools.dataset_sim import label_and_simulate, SimulatedLabelParameters
from grasp_planner.tools.dataset_store import (
    _write_json,
    Database,
    ERRORS_NAME,
    recorded_mesh,
    SUMMARY_NAME,
    UsageError,
)


class IncompleteRun(Exception):
    """The run could not go on (Ray failed to start); main() prints it and returns 1."""


# --- Meshes and tasks --------------------------------------------------------------------


@dataclass(frozen=True)
class MeshTask:
    """A mesh to label: its object id, file and hash (None when it could not be read)."""

    object_id: str
    path: Path
    mesh_sha256: Optional[str]


def find_meshes(mesh_dir: Path) -> list[Path]:
    """
    Return the mesh files of a directory (top level, supported extensions), sorted by name.

    Parameters
    ----------
    mesh_dir : Path
        MESH_DIR.

    """
    return sorted((p for p in mesh_dir.iterdir()
                   if p.is_file() and not p.name.startswith('.')
                   and p.suffix.lower() in SUPPORTED_EXTENSIONS), key=lambda p: p.name)


def _discover(paths: Sequence[Path], database: Database,
              ) -> tuple[list[MeshTask], list[ObjectResult], int]:
    """Return the meshes to label, the discovery errors and the number already done."""
    tasks: list[MeshTask] = []
    errors: list[ObjectResult] = []
    done = 0
    owners = _object_id_owners(paths, database)
    for path in paths:
        object_id = path.stem
        try:
            sha: Optional[str] = hashlib.sha256(path.read_bytes()).hexdigest()
        except OSError as error:
            errors.append(ObjectResult(object_id, path.name, None, stage='load',
                                       reason=f'{path.name}: cannot read the file: {error}'))
            continue
        if owners[object_id] != path.name:
            errors.append(ObjectResult(
                object_id, path.name, sha, stage='discover',
                reason=f'{path.name}: object id {object_id!r} (the file stem) is already '
                       f"{owners[object_id]}'s; not labelled: rename one of them"))
            continue
        if object_id.startswith('_'):
            errors.append(ObjectResult(
                object_id, path.name, sha, stage='discover',
                reason=f'{path.name}: object ids may not begin with "_" (Parquet readers skip '
                       'such files); rename the mesh'))
        elif database.is_done(object_id, sha, path.name):
            done += 1
        else:
            tasks.append(MeshTask(object_id, path, sha))
    return tasks, errors, done


def _object_id_owners(paths: Sequence[Path], database: Database) -> dict[str, str]:
    """
    Return, per object id, the mesh file name that owns it.

    Meshes of one stem (box.stl and box.ply) would share an object file. The one whose labels
    the database already holds keeps the id, so a rerun never replaces a finished object;
    otherwise the first by name. The others are refused as discovery errors.
    """
    by_id: dict[str, list[str]] = {}
    for path in paths:
        by_id.setdefault(path.stem, []).append(path.name)
    owners = {}
    for object_id, names in by_id.items():
        recorded = None
        if len(names) > 1 and database.object_path(object_id).exists():
            recorded = recorded_mesh(database.object_path(object_id))[1]
        owners[object_id] = recorded if recorded in names else names[0]
    return owners


def _in_process_results(tasks: Sequence[MeshTask],
                        params: LabelParameters) -> Iterator[ObjectResult]:
    for task in tasks:
        yield _label_task(task, params)


def _label_task(task: MeshTask, params: LabelParameters) -> ObjectResult:
    try:
        data = task.path.read_bytes()
    except OSError as error:
        return ObjectResult(task.object_id, task.path.name, None, stage='load',
                            reason=f'{task.path.name}: cannot read the file: {error}')
    return labeller(params)(task.path.name, data, params)


def labeller(params: LabelParameters) -> Any:
    """Return the task function of the parameters: with the simulation labels or without."""
    return label_and_simulate if isinstance(params, SimulatedLabelParameters) else label_object


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as error:
        raise UsageError('Ray is not installed: pip install "grasp_planner[dataset]", or run '
                         'in this process with --workers 0') from error
    return ray


@dataclass
class RayConnection:
    """How this run uses Ray: whether it started Ray, and the task concurrency."""

    started: bool
    cpus: int
    window: int
    description: str


def connect_ray(workers: Optional[int], address: Optional[str],
                object_store_mb: Optional[int]) -> RayConnection:
    """
    Connect to Ray: reuse a connection of this process, join ``address``, or start locally.

    Parameters
    ----------
    workers : int or None
        Worker processes of a local instance (None: one per core); with ``address``, the
        most tasks in flight (None: twice the cluster's CPUs).
    address : str or None
        Address of a running cluster ('auto', 'HOST:6379', 'ray://HOST:10001').
    object_store_mb : int or None
        Object store size [MB] of a local instance (None: Ray's default).

    Raises
    ------
    IncompleteRun
        when Ray cannot start or the cluster cannot be reached.

    """
    ray = _import_ray()
    if ray.is_initialized():
        cpus = max(1, int(ray.cluster_resources().get('CPU', 1)))
        window = workers if workers else 2 * cpus
        return RayConnection(False, cpus, window, f"Ray (this process's connection, {cpus} "
                             'CPUs)')
    options: dict[str, Any] = {'log_to_driver': False, 'logging_level': logging.WARNING}
    try:
        if address:
            ray.init(address=address, **options)
        else:
            if object_store_mb:
                options['object_store_memory'] = object_store_mb * 1024 * 1024
            # 'local' always starts a new instance, never a cluster left running here.
            ray.init(address='local', num_cpus=workers or os.cpu_count() or 1,
                     include_dashboard=False, **options)
    except Exception as error:  # noqa: B902 - Ray raises many types on start-up
        raise IncompleteRun(f'Ray did not start ({type(error).__name__}: {error})') from error
    cpus = max(1, int(ray.cluster_resources().get('CPU', 1)))
    if address:
        return RayConnection(True, cpus, workers or 2 * cpus,
                             f'Ray cluster {address} ({cpus} CPUs)')
    return RayConnection(True, cpus, 2 * cpus,
                         f'Ray, local, {cpus} worker{"s" if cpus > 1 else ""}')


def _ray_results(tasks: Sequence[MeshTask], params: LabelParameters,
                 window: int) -> Iterator[ObjectResult]:
    """Run the tasks on Ray, at most ``window`` in flight; yield results as they finish."""
    ray = _import_ray()
    remote = ray.remote(num_cpus=1, max_retries=2)(labeller(params))
    queue = iter(tasks)
    pending: dict[Any, MeshTask] = {}

    def submit() -> None:
        while len(pending) < window:
            task = next(queue, None)
            if task is None:
                return
            try:
                data = task.path.read_bytes()
            except OSError:
                pending[ray.put(_label_task(task, params))] = task
                continue
            pending[remote.remote(task.path.name, data, params)] = task

    submit()
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            task = pending.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except ray.exceptions.RayError as error:
                result = ObjectResult(task.object_id, task.path.name, task.mesh_sha256,
                                      stage='worker',
                                      reason=f'{type(error).__name__}: {error}'.strip())
            submit()
            yield result
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)


# --- Progress and summary ----------------------------------------------------------------


class Progress:
    """
    A progress line on a terminal (one line per object otherwise): objects done, grasps/s.

    Parameters
    ----------
    total : int
        Objects to label in this run.
    stream : text file
        Where to write (stderr).
    enabled : bool
        False writes nothing.

    """

    def __init__(self, total: int, stream: TextIO, enabled: bool = True) -> None:
        self.total = total
        self.stream = stream
        self.enabled = enabled and total > 0
        self.tty = bool(getattr(stream, 'isatty', lambda: False)())
        self.start = time.monotonic()
        self.done = 0
        self.grasps = 0
        self.errors = 0

    def update(self, result: ObjectResult) -> None:
        """Count a finished object and redraw."""
        self.done += 1
        self.grasps += result.grasps
        self.errors += 0 if result.ok else 1
        if not self.enabled:
            return
        elapsed = max(time.monotonic() - self.start, 1e-9)
        rate = self.grasps / elapsed
        if self.tty:
            width = 24
            filled = int(width * self.done / self.total)
            bar = '#' * filled + '-' * (width - filled)
            self.stream.write(f'\r[{bar}] {self.done}/{self.total} objects, {self.grasps} '
                              f'grasps, {rate:.1f} grasps/s, {self.errors} errors')
            if self.done == self.total:
                self.stream.write('\n')
        else:
            outcome = f'{result.grasps} grasps in {result.seconds:.1f} s' if result.ok \
                else f'error ({result.stage}): {result.reason}'
            self.stream.write(f'[{self.done}/{self.total}] {result.object_id}: {outcome}; '
                              f'{rate:.1f} grasps/s\n')
        self.stream.flush()

    def close(self) -> None:
        """End an unfinished progress line."""
        if self.enabled and self.tty and self.done < self.total:
            self.stream.write('\n')
            self.stream.flush()


@dataclass
class Summary:
    """
    Counts and throughput of one run (``_summary.json``).

    Attributes
    ----------
    meshes : int
        Mesh files found in MESH_DIR.
    already_done : int
        Objects skipped as done by an earlier run.
    labelled : int
        Objects labelled now.
    errors : int
        Objects that failed now.
    retried_errors : int
        Of those, the ones a rerun retries (stages 'internal' and 'worker').
    grasps : int
        Rows written now.
    seconds : float
        Wall time of the labelling [s], from the first task to the last result.
    cpu_seconds : float
        CPU time [s] the tasks took, summed over the workers.
    startup_seconds : float
        Wall time before it [s] (Ray start-up, hashing the meshes).
    executor : str
        'in-process' or a description of the Ray connection.
    workers : int
        Concurrent workers (1 in process, the cluster's CPUs on Ray).
    worker_processes : int
        Distinct processes that labelled objects.
    objects_per_minute : float
        labelling tasks finished / seconds x 60 (meshes refused before labelling, such as a
        duplicate object id, are no work done; 0 when no task ran).
    grasps_per_minute : float
        grasps / seconds x 60.
    database_objects : int
        Object files in DB_DIR after the run.
    database_errors : int
        Records in the errors file after the run.
    tasks_finished : int
        Labelling tasks that finished now (labelled or failed): the work the rates are over.

    """

    meshes: int = 0
    already_done: int = 0
    labelled: int = 0
    errors: int = 0
    retried_errors: int = 0
    grasps: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    startup_seconds: float = 0.0
    executor: str = 'in-process'
    workers: int = 1
    worker_processes: int = 0
    objects_per_minute: float = 0.0
    grasps_per_minute: float = 0.0
    database_objects: int = 0
    database_errors: int = 0
    tasks_finished: int = 0
    pids: set[int] = field(default_factory=set, repr=False)

    def add(self, result: ObjectResult, task: bool = True) -> None:
        """Count a finished object (task: False for a mesh refused before labelling)."""
        self.tasks_finished += int(task)
        if result.ok:
            self.labelled += 1
            self.grasps += result.grasps
        else:
            self.errors += 1
            self.retried_errors += int(result.stage in RETRIED_STAGES)
        self.cpu_seconds += result.cpu_seconds
        if result.worker:
            self.pids.add(result.worker)

    def finish(self, seconds: float, database: Database) -> None:
        """Set the rates and the database counts."""
        self.seconds = seconds
        worked = seconds > 0 and self.tasks_finished > 0
        self.objects_per_minute = 60.0 * self.tasks_finished / seconds if worked else 0.0
        self.grasps_per_minute = 60.0 * self.grasps / seconds if worked else 0.0
        self.worker_processes = len(self.pids)
        self.database_objects = sum(1 for _ in database.directory.glob('*.parquet'))
        self.database_errors = len(database.errors)

    def as_dict(self) -> dict[str, Any]:
        """Return the JSON document of ``_summary.json``."""
        result = asdict(self)
        result.pop('pids')
        return result


def format_summary(summary: Summary, database: Path) -> str:
    """Return the summary printed at the end of a run."""
    rates = (f'{summary.objects_per_minute:.1f} objects/min, '
             f'{summary.grasps_per_minute:.1f} grasps/min' if summary.tasks_finished
             else 'nothing labelled')
    lines = [
        f'grasp_planner_dataset: {summary.meshes} meshes, {summary.already_done} already done, '
        f'{summary.labelled} labelled now, {summary.errors} failed now',
        f'  {summary.grasps} grasps in {summary.seconds:.1f} s ({summary.executor}; start-up '
        f'{summary.startup_seconds:.1f} s): {rates}, {summary.cpu_seconds:.1f} CPU s in tasks',
        f'  database {database}: {summary.database_objects} objects, '
        f'{summary.database_errors} errors in {ERRORS_NAME}',
    ]
    if summary.retried_errors:
        lines.append(f'  {summary.retried_errors} objects failed for reasons other than their '
                     f'mesh (see {ERRORS_NAME}); rerun the same command to retry them')
    return '\n'.join(lines)


def run(mesh_dir: Path, out: Path, params: LabelParameters, workers: Optional[int] = None,
        ray_address: Optional[str] = None, object_store_mb: Optional[int] = None,
        progress: Optional[TextIO] = None) -> Summary:
    """
    Label MESH_DIR into the database DB_DIR, resuming an earlier run of the same parameters.

    Parameters
    ----------
    mesh_dir : Path
        Directory of meshes.
    out : Path
        DB_DIR.
    params : LabelParameters
        Labelling parameters.
    workers : int or None
        0 runs in this process; otherwise on Ray (see :func:`connect_ray`).
    ray_address : str or None
        Cluster to join.
    object_store_mb : int or None
        Object store of a local Ray instance [MB].
    progress : text file or None
        Where the progress goes; None for none.

    Returns
    -------
    Summary
        Also written to ``DB_DIR/_summary.json``.

    Raises
    ------
    UsageError
        for a bad MESH_DIR or DB_DIR (see :class:`Database`).
    IncompleteRun
        when Ray cannot start.

    """
    if pa is None:
        raise UsageError('pyarrow is not installed: pip install "grasp_planner[dataset]"')
    if not mesh_dir.is_dir():
        raise UsageError(f'MESH_DIR {mesh_dir}: no such directory')
    paths = find_meshes(mesh_dir)
    if not paths:
        raise UsageError(f'MESH_DIR {mesh_dir}: no mesh files '
                         f'({", ".join(SUPPORTED_EXTENSIONS)})')
    start = time.monotonic()
    database = Database(out, params)
    ray_module = None
    connection: Optional[RayConnection] = None
    try:
        tasks, discovery_errors, done = _discover(paths, database)
        summary = Summary(meshes=len(paths), already_done=done)
        for result in discovery_errors:
            database.write_result(result)
            summary.add(result, task=False)
        results: Iterable[ObjectResult]
        if workers == 0 or not tasks:
            results = _in_process_results(tasks, params)
        else:
            connection = connect_ray(workers, ray_address, object_store_mb)
            ray_module = _import_ray() if connection.started else None
            summary.executor, summary.workers = connection.description, connection.cpus
            results = _ray_results(tasks, params, connection.window)
        database.ensure_errors_file()
        labelling = time.monotonic()
        summary.startup_seconds = labelling - start
        bar = Progress(len(tasks), progress or sys.stderr, progress is not None)
        try:
            for result in results:
                database.write_result(result)
                summary.add(result)
                bar.update(result)
        finally:
            bar.close()
        summary.finish(time.monotonic() - labelling, database)
        _write_json(out / SUMMARY_NAME, summary.as_dict())
        return summary
    finally:
        if ray_module is not None:
            ray_module.shutdown()
        database.close()

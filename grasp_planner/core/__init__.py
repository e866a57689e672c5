"""
The numerical core of grasp_planner: no ROS imports, numpy, scipy and solvers only.

Conventions (stated once here and in docs/core.md, used by every module):

- SI units (m, N, N m, kg); right-handed frames; quaternions (x, y, z, w).
- A wrench is force first, then torque: ``[fx, fy, fz, tx, ty, tz]``; planar ``[fx, fy, tz]``.
- Normals point INTO the object. A contact frame has z along the inward normal n, x along the
  first tangent t1 and y = t2 = n x t1. Planar contacts have the tangent t = rot90(n).
- Linearized cone edges have unit normal component:
  ``f_ij = n_i + mu_i (cos theta_j t1_i + sin theta_j t2_i)``, ``theta_j = 2 pi j / m``.
  A frictionless contact has the single edge n_i; a planar frictional contact n_i +- mu_i t_i.
- A soft finger adds torsion ``|tau_n| <= gamma f_z``: each edge appears twice with torque
  parts ``lambda (d_i x f_ij +- gamma_i n_i)``.
- ``d_i = p_i - c`` with c the centre of mass; all geometry is in the object frame.
- ``torque_scale`` (lambda) scales torques in the quality metrics only; force optimization
  uses physical torques.
- ``epsilon`` is 0.0 when not in force closure, ``volume`` 0.0 for a degenerate hull; no metric
  is ever NaN.
"""

from grasp_planner.core.contact import (
    Contact,
    ContactModel,
    Grasp,
    line_contact,
    patch_contact,
)
from grasp_planner.core.errors import (
    GraspPlannerError,
    InvalidInputError,
    SearchCancelled,
    SolverError,
)
from grasp_planner.core.forces import (
    force_kernel_state,
    ForceObjective,
    ForceOptimizer,
    ForceSolution,
    load_force_kernel,
    optimize_forces,
    optimize_forces_linearized,
    SolveStatus,
)
from grasp_planner.core.mesh import (
    check_object_size,
    demo_object_path,
    load_demo_object,
    load_object_model,
    MeshTolerances,
    MeshWarning,
    object_model_from_arrays,
    ObjectModel,
    sample_antipodal_pairs,
    sample_surface_contacts,
    sample_surface_points,
)
from grasp_planner.core.quality import (
    evaluate_grasp,
    evaluate_wrenches,
    GraspQuality,
    gws_epsilon,
    load_quality_kernels,
    QualityTolerances,
)
from grasp_planner.core.robust import (
    grasp_seed,
    perturbed_grasps,
    ROBUST_METRICS,
    robust_quality,
    robust_rerank,
    RobustQuality,
    RobustRankedGrasp,
    Uncertainty,
    wilson_interval,
)
from grasp_planner.core.robust_model import (
    ModelRobustQuality,
    robust_quality_with_model,
)
from grasp_planner.core.search import (
    rank_grasps,
    rank_grasps_exhaustive,
    rank_grasps_sampled,
    RankedGrasp,
    unique_candidate_indices,
)
from grasp_planner.core.wrench import (
    cone_edge_forces,
    contact_primitive_wrenches,
    grasp_map,
    primitive_wrenches,
    wrench_basis,
)

__all__ = [
    'check_object_size',
    'cone_edge_forces',
    'Contact',
    'contact_primitive_wrenches',
    'ContactModel',
    'demo_object_path',
    'evaluate_grasp',
    'evaluate_wrenches',
    'force_kernel_state',
    'ForceObjective',
    'ForceOptimizer',
    'ForceSolution',
    'Grasp',
    'grasp_map',
    'grasp_seed',
    'GraspPlannerError',
    'GraspQuality',
    'gws_epsilon',
    'InvalidInputError',
    'line_contact',
    'load_demo_object',
    'load_force_kernel',
    'load_object_model',
    'load_quality_kernels',
    'MeshTolerances',
    'MeshWarning',
    'ModelRobustQuality',
    'object_model_from_arrays',
    'ObjectModel',
    'optimize_forces',
    'optimize_forces_linearized',
    'patch_contact',
    'perturbed_grasps',
    'primitive_wrenches',
    'QualityTolerances',
    'rank_grasps',
    'rank_grasps_exhaustive',
    'rank_grasps_sampled',
    'RankedGrasp',
    'ROBUST_METRICS',
    'robust_quality',
    'robust_quality_with_model',
    'robust_rerank',
    'RobustQuality',
    'RobustRankedGrasp',
    'sample_antipodal_pairs',
    'sample_surface_contacts',
    'sample_surface_points',
    'SearchCancelled',
    'SolverError',
    'SolveStatus',
    'Uncertainty',
    'unique_candidate_indices',
    'wilson_interval',
    'wrench_basis',
]

"""
Pure conversions between ROS 2 messages and the core types of grasp_planner.

No node and no rclpy.node here: message packages, numpy and :mod:`grasp_planner.core` only.
Conventions (units, quaternion order, wrench order, inward normals, contact frames) are those
stated in :mod:`grasp_planner.core` (and docs/core.md). Every parser raises
:class:`RejectedInput` with a short ``reason_code`` (see :data:`REASON_CODES`) and bounds the
sizes it accepts with a ``max_points`` (or ``max_rows``) argument.
"""

from msg_adapters.cdr import pose_array_length
from msg_adapters.cloud import (
    arrays_to_cloud,
    CLOUD_FIELDS,
    cloud_to_arrays,
    cloud_to_contacts,
    cloud_to_points,
    CloudArrays,
    CloudPoints,
    contacts_to_cloud,
    NORMAL_TOLERANCE,
    points_to_cloud,
)
from msg_adapters.diagnostics import diagnostic_array, diagnostic_status, LEVELS
from msg_adapters.errors import REASON_CODES, RejectedInput
from msg_adapters.frames import (
    check_contact_parameters,
    contacts_from_arrays,
    DEFAULT_MAX_POINTS,
    to_object_frame,
)
from msg_adapters.markers import cone_triangles, grasp_markers, MARKER_NAMESPACES, rank_color
from msg_adapters.mesh import arrays_to_mesh, mesh_to_arrays
from msg_adapters.outputs import (
    contact_wrenches_to_multiarray,
    force_solution_to_wrenches,
    grasp_contacts_to_pose_array,
    max_contact_force,
    multiarray_to_contact_wrenches,
    multiarray_to_scores,
    multiarray_to_table,
    ranked_grasps_to_pose_array,
    SCORE_COLUMNS,
    SCORE_ROW_LABEL,
    scores_to_multiarray,
    ScoreTable,
    table_to_multiarray,
    WRENCH_COLUMNS,
    WRENCH_ROW_LABEL,
)
from msg_adapters.poses import contacts_to_pose_array, pose_array_to_contacts, poses_to_arrays
from msg_adapters.sync import ApproximateSync, seconds_to_ns, stamp_to_ns, SyncedPair
from msg_adapters.transforms import (
    as_transform,
    matrices_to_quaternions,
    matrix_to_quaternion,
    normalize_quaternion,
    pose_stamped_to_transform,
    pose_to_transform,
    quaternion_to_matrix,
    QUATERNION_TOLERANCE,
    quaternions_to_matrices,
    Transform,
    transform_to_pose,
    transforms_to_poses,
)
from msg_adapters.wrench import wrench_stamped_to_array, wrench_to_array

__all__ = [
    'ApproximateSync',
    'CLOUD_FIELDS',
    'CloudArrays',
    'DEFAULT_MAX_POINTS',
    'LEVELS',
    'MARKER_NAMESPACES',
    'NORMAL_TOLERANCE',
    'QUATERNION_TOLERANCE',
    'REASON_CODES',
    'RejectedInput',
    'SCORE_COLUMNS',
    'SCORE_ROW_LABEL',
    'ScoreTable',
    'SyncedPair',
    'Transform',
    'WRENCH_COLUMNS',
    'WRENCH_ROW_LABEL',
    'arrays_to_cloud',
    'arrays_to_mesh',
    'as_transform',
    'check_contact_parameters',
    'cloud_to_arrays',
    'cloud_to_contacts',
    'cloud_to_points',
    'CloudPoints',
    'cone_triangles',
    'contact_wrenches_to_multiarray',
    'contacts_from_arrays',
    'contacts_to_cloud',
    'points_to_cloud',
    'contacts_to_pose_array',
    'diagnostic_array',
    'diagnostic_status',
    'force_solution_to_wrenches',
    'grasp_contacts_to_pose_array',
    'grasp_markers',
    'matrices_to_quaternions',
    'matrix_to_quaternion',
    'max_contact_force',
    'mesh_to_arrays',
    'multiarray_to_contact_wrenches',
    'multiarray_to_scores',
    'multiarray_to_table',
    'normalize_quaternion',
    'pose_array_length',
    'pose_array_to_contacts',
    'pose_stamped_to_transform',
    'pose_to_transform',
    'poses_to_arrays',
    'quaternion_to_matrix',
    'quaternions_to_matrices',
    'rank_color',
    'ranked_grasps_to_pose_array',
    'scores_to_multiarray',
    'seconds_to_ns',
    'stamp_to_ns',
    'table_to_multiarray',
    'to_object_frame',
    'transform_to_pose',
    'transforms_to_poses',
    'wrench_stamped_to_array',
    'wrench_to_array',
]

# Preset: a parallel-jaw gripper with two soft (rubber-padded) fingers.
# Two soft fingers can hold an object in force closure because each pad also resists torsion
# about its normal; two hard fingers cannot (the object spins about the line between them).
# Use with: ros2 run grasp_planner grasp_planner_node --ros-args \
#   --params-file config/grasp_planner.yaml --params-file config/parallel_jaw.yaml
# Keys not listed keep their defaults (config/grasp_planner.yaml, docs/node.md).
grasp_planner:
  ros__parameters:
    # One contact per jaw.
    fingers: 2
    # Pads that resist torsion about the normal: |tau_n| <= torsional_friction * f_n.
    contact_model: 'soft_finger'
    # Rubber on common object materials.
    friction_coefficient: 0.8
    # Torsion coefficient [m], of the order of the pad's contact radius.
    torsional_friction: 0.01
    # Continuous grip force of a typical electric parallel gripper [N] (per jaw).
    max_normal_force: 70.0
    # Pairs of candidates only: the search is cheap, keep more of them.
    max_candidates: 128

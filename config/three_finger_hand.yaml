# Preset: a three-fingered hand with rigid fingertips (point contacts with friction).
# Three hard fingers are the fewest that hold a 3D object in force closure.
# Use with: ros2 run grasp_planner grasp_planner_node --ros-args \
#   --params-file config/grasp_planner.yaml --params-file config/three_finger_hand.yaml
# Keys not listed keep their defaults (config/grasp_planner.yaml, docs/node.md).
grasp_planner:
  ros__parameters:
    # One contact per fingertip.
    fingers: 3
    # Rigid fingertips: point contacts with Coulomb friction, no torsion.
    contact_model: 'hard_finger'
    # Silicone-coated fingertips on common object materials.
    friction_coefficient: 0.6
    # Largest fingertip normal force of a small dexterous hand [N].
    max_normal_force: 15.0
    # Minimize the largest fingertip force (the default, stated because hands are weak).
    force_objective: 'min_max_force'
    # Finer cones for the quality metrics (force optimization uses exact cones anyway).
    cone_edges: 12

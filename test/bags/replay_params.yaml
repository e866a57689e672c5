# Node parameters of every replay of the fixture bags, written by test/bags/make_fixtures.py.
# Pinned, so that a change of a default does not move the golden outputs unannounced;
# planning_timeout is generous, so that a slow or busy machine never discards a plan.
grasp_planner:
  ros__parameters:
    world_frame: world
    object_frame: object
    fingers: 3
    contact_model: hard_finger
    friction_coefficient: 0.5
    torsional_friction: 0.0
    cone_edges: 8
    torque_scale: 0.0
    quality_metric: epsilon
    force_objective: min_max_force
    max_normal_force: 0.0
    friction_margin: 0.3
    min_normal_force: 1.0
    force_optimum_tolerance: 0.05
    fingertip_stiffness: 300.0
    object_mass: 0.5
    max_candidates: 64
    max_grasps: 3
    sync_slop: 0.1
    max_input_age: 1.0
    planning_timeout: 60.0
    bandit_enabled: false

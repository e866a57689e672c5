# Node parameters of every replay of the fixture bags (test/bags/make_fixtures.py).
grasp_planner:
  ros__parameters:
    world_frame: world
    object_frame: object
    fingers: 3
    contact_model: hard_finger
    friction_coefficient: 0.5
    cone_edges: 8
    quality_metric: epsilon
    force_objective: min_max_force
    max_grasps: 3

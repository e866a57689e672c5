"""grasp_planner: force-closure grasp planning and grasp force optimization for ROS 2."""

__version__ = '0.1.0'

"""Robot models: a URDF loaded with pinocchio, checked against its robot file, limits merged."""

from motionspec.robot.model import RobotModel, load_robot_model

__all__ = ["RobotModel", "load_robot_model"]

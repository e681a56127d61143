"""Physics twins simulated by pymunk, independent of the chapter's equations of motion."""

from nonholonomic_envs.physics.space_robot import PymunkSpaceRobot, SpaceRobotPhysics

__all__ = ["PymunkSpaceRobot", "SpaceRobotPhysics"]

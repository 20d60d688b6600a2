"""Collision checking (coal through pinocchio) of WAM configurations against a scene."""

from .checker import CollisionChecker, Contact, ObstacleProbe, coal_shape

__all__ = ["CollisionChecker", "Contact", "ObstacleProbe", "coal_shape"]

"""Collision checking (coal through pinocchio) of WAM configurations against a scene."""

from .checker import BoxProbe, CollisionChecker, Contact, ObstacleProbe, coal_shape

__all__ = ["BoxProbe", "CollisionChecker", "Contact", "ObstacleProbe", "coal_shape"]

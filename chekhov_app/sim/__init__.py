"""Simulation: the MuJoCo world of robot and scene (``world``) and the torque-driven WAM plant.

Public surface: ``Plant`` and its value objects ``Contact``, ``Clearance``, ``Saturation``;
``build_world`` / ``build_world_spec`` for code that only needs the compiled world.
"""

from .plant import Clearance, Contact, Plant, Saturation
from .world import build_world, build_world_spec, mocap_body_name

__all__ = ["Clearance", "Contact", "Plant", "Saturation", "build_world", "build_world_spec", "mocap_body_name"]

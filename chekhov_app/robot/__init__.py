"""The Barrett WAM: one MJCF (assets/wam/wam.xml) -> pinocchio model, limits, IK, collision geometry.

Public surface: ``load_robot``, ``Robot``, ``IKResult``, ``Limits``, ``TorqueAccelerationBound``,
``HOME_Q``, ``JOINT_NAMES``, ``DEFAULT_MJCF_PATH``; ``MAX_ABS`` and ``MAX_RESTARTS`` bound arguments.
"""

from __future__ import annotations

from .dynamics import TorqueAccelerationBound
from ._checks import MAX_ABS
from .ik import MAX_RESTARTS, POSITION_TOLERANCE_M, ROTATION_TOLERANCE_RAD, IKResult
from .limits import Limits
from .mjcf import DEFAULT_MJCF_PATH, JOINT_NAMES
from .model import HOME_Q, LINK_BODIES, Robot, load_robot

__all__ = [
    "DEFAULT_MJCF_PATH",
    "HOME_Q",
    "IKResult",
    "JOINT_NAMES",
    "LINK_BODIES",
    "Limits",
    "MAX_ABS",
    "MAX_RESTARTS",
    "POSITION_TOLERANCE_M",
    "ROTATION_TOLERANCE_RAD",
    "Robot",
    "TorqueAccelerationBound",
    "load_robot",
]

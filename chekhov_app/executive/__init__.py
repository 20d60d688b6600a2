"""The motion executive: state estimation and tube tracking (monitoring and escalation build on these).

Public surface: ``StateEstimator`` / ``Estimate`` (encoders + torque -> filtered q, q̇ and the
disturbance the model does not explain) and ``TubeController`` / ``Command`` (computed torque on the
tube's reference, clipped to the torque limits).
"""

from .controller import KD_DEFAULT, KP_DEFAULT, Command, TubeController
from .estimator import BANDWIDTH_RAD_S, Estimate, StateEstimator, steady_state_gain

__all__ = ["BANDWIDTH_RAD_S", "Command", "Estimate", "KD_DEFAULT", "KP_DEFAULT", "StateEstimator",
           "TubeController", "steady_state_gain"]

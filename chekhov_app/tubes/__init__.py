"""Flow tubes of roadmap edges: regions, duration sets, control-policy data and certificates.

A tube F(R_i, R_g, D) (Chekhov paper, Def. 2) says: from any state in the start box R_i the tube's
reference (a profile along the straight segment q_a → q_b plus a decaying residual, follower.py)
tracked by computed torque reaches the goal box R_g at any chosen duration in D, within the
certified corridor around the segment. Nodes size both boxes (``RegionSpec``) so that the vertex
invariant R_g(in) ⊂ R_i(out) holds by construction. See docs/tubes.md.
"""

from chekhov_app.tubes.build import (InverseDynamics, build_tube, build_tube_chunk, build_tubes, duration_bounds,
                                    follower_for, motion_energy)
from chekhov_app.tubes.builder import TubeBuilder
from chekhov_app.tubes.certificate import CertificateResult, WorstStart, certify, worst_start
from chekhov_app.tubes.follower import MODES, Plan, Reference, SegmentFollower
from chekhov_app.tubes.generator import ReferenceGenerator, profile_segments
from chekhov_app.tubes.profiles import (Segments, compose_segments, corridor_ratio, evaluate_segments, line_range,
                                       segment_extremes, segment_peaks, within_limits)
from chekhov_app.tubes.reference import reference, sample_reference, tube_generator
from chekhov_app.tubes.regions import STATE_DIM, Region, RegionSpec, vertex_invariant_violations
from chekhov_app.tubes.spec import (OBJECTIVES, CertificateSpec, ControllerSpec, DurationPolicy, ReferenceSpec,
                                    TubeSpec)
from chekhov_app.tubes.tube import COLUMNS, Certificate, FlowTube, TubeTable, Weights, failure_bound

__all__ = [
    "COLUMNS", "MODES", "OBJECTIVES", "STATE_DIM",
    "Certificate", "CertificateResult", "CertificateSpec", "ControllerSpec", "DurationPolicy", "FlowTube",
    "InverseDynamics", "Plan", "Reference", "ReferenceGenerator", "ReferenceSpec", "Region", "RegionSpec",
    "SegmentFollower", "TubeBuilder", "TubeSpec", "TubeTable", "Weights", "WorstStart",
    "build_tube", "build_tube_chunk", "build_tubes", "certify", "duration_bounds", "failure_bound", "follower_for",
    "motion_energy", "profile_segments", "reference", "sample_reference", "tube_generator",
    "Segments", "compose_segments", "corridor_ratio", "evaluate_segments", "line_range", "segment_extremes",
    "segment_peaks", "vertex_invariant_violations", "within_limits", "worst_start",
]

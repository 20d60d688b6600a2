"""Flow tubes of roadmap edges: regions, duration sets, control-policy data and certificates.

A tube F(R_i, R_g, D) (Chekhov paper, Def. 2) says: from any state in the start box R_i the Ruckig
reference tracked by computed torque reaches the goal box R_g at any chosen duration in D. Nodes
size both boxes (``RegionSpec``) so that the vertex invariant R_g(in) ⊂ R_i(out) holds by
construction. See docs/tubes.md.
"""

from chekhov_app.tubes.build import (InverseDynamics, build_tube, build_tube_chunk, build_tubes, duration_bounds,
                                    motion_energy)
from chekhov_app.tubes.certificate import CertificateResult, certify, worst_start
from chekhov_app.tubes.generator import ReferenceGenerator, profile_segments
from chekhov_app.tubes.profiles import (Segments, corridor_ratio, envelope_radius, evaluate_segments,
                                       segment_extremes)
from chekhov_app.tubes.reference import reference, sample_reference, tube_generator
from chekhov_app.tubes.regions import STATE_DIM, Region, RegionSpec, vertex_invariant_violations
from chekhov_app.tubes.spec import OBJECTIVES, CertificateSpec, ControllerSpec, DurationPolicy, TubeSpec
from chekhov_app.tubes.tube import COLUMNS, Certificate, FlowTube, TubeTable, Weights, failure_bound

__all__ = [
    "COLUMNS", "OBJECTIVES", "STATE_DIM",
    "Certificate", "CertificateResult", "CertificateSpec", "ControllerSpec", "DurationPolicy", "FlowTube",
    "InverseDynamics", "ReferenceGenerator", "Region", "RegionSpec", "TubeSpec", "TubeTable", "Weights",
    "build_tube", "build_tube_chunk", "build_tubes", "certify", "duration_bounds", "failure_bound",
    "motion_energy", "profile_segments", "reference", "sample_reference", "tube_generator",
    "Segments", "corridor_ratio", "envelope_radius", "evaluate_segments", "segment_extremes",
    "vertex_invariant_violations", "worst_start",
]

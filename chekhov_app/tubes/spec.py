"""Settings of tube construction, one frozen object per concern, bundled in ``TubeSpec``.

Each default is argued in its docstring; docs/tubes.md has the measured consequences.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from chekhov_app.tubes.regions import RegionSpec

OBJECTIVES = ("duration", "path_length", "energy")


def _number(name: str, value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"tube_spec.{name}: expected a number, got {value!r}") from None


def _positive(name: str, value, *, allow_zero: bool = False) -> float:
    value = _number(name, value)
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise ValueError(f"tube_spec.{name}: must be a finite number {'>=' if allow_zero else '>'} 0 ({value})")
    return value


@dataclass(frozen=True)
class DurationPolicy:
    """How D = [T_lo, T_hi] and the scheduler's nominal duration follow from the reference's minimum times.

    - ``T_lo = (1 + margin_rel) · max_{x0 ∈ R_i} T_min(x0) + margin_s``. The max is exact (the line's
      minimum and the residual's box corners, see certificate.py); the 2 % and 4 ms (two 2 ms control
      cycles) are slack for a segment that starts a cycle late and for the tracking error the
      computed-torque loop carries into the edge.
    - ``T_hi = max(t_hi_factor · T_min(centre), T_lo + t_hi_min_slack_s)``. Rest-to-rest targets are
      reachable for every T >= T_min (the arm may arrive and wait), so the upper end is a policy,
      not a feasibility limit. Factor 3 matches the scheduling example of flow-tubes.md §4 and lets a
      segment absorb a hold of twice its own length; the 1 s floor gives short edges enough room
      for the 0.3–2 s timing-delay tests. The corridor does not depend on T (the residual is
      time-optimal whatever the duration), so a longer T_hi costs no clearance.
    - ``nominal = min(nominal_factor · T_lo, T_hi)``: 1.3 leaves the controller authority at every
      start in R_i (at T_lo it has none), the low end of the 1.3–1.5 preference in flow-tubes.md §4.
    """

    margin_rel: float = 0.02
    margin_s: float = 0.004
    t_hi_factor: float = 3.0
    t_hi_min_slack_s: float = 1.0
    nominal_factor: float = 1.3

    def __post_init__(self) -> None:
        _positive("margin_rel", self.margin_rel, allow_zero=True)
        _positive("margin_s", self.margin_s, allow_zero=True)
        _positive("t_hi_min_slack_s", self.t_hi_min_slack_s, allow_zero=True)
        for name in ("t_hi_factor", "nominal_factor"):
            if not _number(name, getattr(self, name)) >= 1.0:
                raise ValueError(f"tube_spec.{name}: must be >= 1 ({getattr(self, name)})")


@dataclass(frozen=True)
class ControllerSpec:
    """Computed-torque PD that tracks the tube's reference inside the tube (track-and-reset policy).

    τ = M(q)(q̈_ref + Kp e + Kd ė) + h(q, q̇): the error is then a decoupled LTI system per joint with
    natural frequency ω and damping ζ, Kp = ω², Kd = 2ζω. ω = 10 rad/s, ζ = 1 (no overshoot): at the
    goal-box edge (0.01 rad, 0.05 rad/s) the feedback asks 100·0.01 + 20·0.05 = 2 rad/s², about the
    acceleration headroom left by planning at 60–70 % of the torque-derived bound, and ω·dt = 0.02 at
    the 2 ms control step is far from discrete-time instability. Re-seed the reference from the
    measured (q, q̇) and the *reference* q̈ only when |e|∞ > 0.02 rad (2× the goal box): per-cycle
    re-seeding amplified sensor noise ~100× in our tests (flow-tubes.md §6). Starting values for the
    executive, which owns the closed loop and may retune them in MuJoCo.
    """

    natural_frequency_rad_s: float = 10.0
    damping_ratio: float = 1.0
    reseed_threshold_rad: float = 0.02

    def __post_init__(self) -> None:
        for name in ("natural_frequency_rad_s", "damping_ratio", "reseed_threshold_rad"):
            _positive(name, getattr(self, name))

    def gains(self, ndof: int) -> tuple[np.ndarray, np.ndarray]:
        w = self.natural_frequency_rad_s
        return np.full(ndof, w * w), np.full(ndof, 2.0 * self.damping_ratio * w)


@dataclass(frozen=True)
class ReferenceSpec:
    """The residual's share R of the joint limits in the segment-following reference (follower.py).

    The line along the segment gets the rest, F − R, until the residual is at rest, then all of F.
    R is the same in every joint because the start box it absorbs is (±0.03 rad, ±0.15 rad/s in
    every joint). The deviation from the segment is at most the start offset plus the residual's
    stopping distance from 0.15 rad/s: 0.03 + ≈0.019 = 0.049 rad with these values (the jerk-limited
    stop from v needs v·(v/a + a/j)/2). More R narrows the corridor but slows the line's first
    ≈0.75 s: on the default scene T_lo rose ≈7 % (median) over the old time-synchronised reference
    with these values, ≈8 % with (1.0, 10), ≈5 % with (0.7, 10) for 0.051 rad (docs/tubes.md).
    ``residual_velocity_rad_s`` must exceed the start box's velocity half-width, so a start in R_i is
    within R (checked when tubes are built); the line barely moves before the switch, so its
    velocity share costs almost nothing.
    """

    residual_velocity_rad_s: float = 0.2
    residual_acceleration_rad_s2: float = 0.8
    residual_jerk_rad_s3: float = 12.0

    def __post_init__(self) -> None:
        for name in ("residual_velocity_rad_s", "residual_acceleration_rad_s2", "residual_jerk_rad_s3"):
            _positive(name, getattr(self, name))

    def shares(self) -> tuple[float, float, float]:
        return self.residual_velocity_rad_s, self.residual_acceleration_rad_s2, self.residual_jerk_rad_s3


@dataclass(frozen=True)
class CertificateSpec:
    """Size of the per-edge certificate and the corridor rule (certificate.py has the method).

    ``n_durations`` durations evenly over D (ends included) at which all 2^14 vertices of R_i are
    checked exactly (one line solve each, plus the 4 corner residuals shared by all durations);
    ``n_random`` random (x0, T) pairs through the same code path as ``reference`` for the
    rule-of-three bound (3/16 per edge, 3/(16·edges) pooled, ``TubeTable.pooled_failure_bound``).
    The corridor is the exact largest residual over R_i (it does not depend on T), times
    ``corridor_safety`` (1: nothing is sampled, so there is no gap to cover). ``corridor_cap_rad``
    (optional) makes a wider corridor a certificate failure, for a caller that knows the clearance
    it can afford. ``random_time_samples`` instants per random trajectory for its corridor check.
    """

    n_durations: int = 6
    n_random: int = 16
    corridor_safety: float = 1.0
    corridor_cap_rad: float | None = None
    random_time_samples: int = 64
    duration_tol_s: float = 1e-6
    end_tol: float = 1e-6

    def __post_init__(self) -> None:
        for name, low in (("n_durations", 2), ("n_random", 1), ("random_time_samples", 2)):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
                raise ValueError(f"tube_spec.{name}: must be an integer >= {low} ({value!r})")
        if not _number("corridor_safety", self.corridor_safety) >= 1.0:
            raise ValueError(f"tube_spec.corridor_safety: must be >= 1 ({self.corridor_safety})")
        if self.corridor_cap_rad is not None:
            _positive("corridor_cap_rad", self.corridor_cap_rad)
        _positive("duration_tol_s", self.duration_tol_s)
        _positive("end_tol", self.end_tol)


@dataclass(frozen=True)
class TubeSpec:
    """Everything per-edge construction needs besides the limits; plain-dict round trip for workers."""

    regions: RegionSpec = field(default_factory=RegionSpec)
    durations: DurationPolicy = field(default_factory=DurationPolicy)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    certificate: CertificateSpec = field(default_factory=CertificateSpec)
    reference: ReferenceSpec = field(default_factory=ReferenceSpec)

    def __post_init__(self) -> None:
        for name, cls in (("regions", RegionSpec), ("durations", DurationPolicy),
                          ("controller", ControllerSpec), ("certificate", CertificateSpec),
                          ("reference", ReferenceSpec)):
            if not isinstance(getattr(self, name), cls):
                got = type(getattr(self, name)).__name__
                raise ValueError(f"tube_spec.{name}: expected a {cls.__name__}, got {got}")

    def to_dict(self) -> dict:
        return {"regions": self.regions.to_dict(), "durations": asdict(self.durations),
                "controller": asdict(self.controller), "certificate": asdict(self.certificate),
                "reference": asdict(self.reference)}

    @classmethod
    def from_dict(cls, d) -> "TubeSpec":
        return cls(RegionSpec.from_dict(d["regions"]), DurationPolicy(**d["durations"]),
                   ControllerSpec(**d["controller"]), CertificateSpec(**d["certificate"]),
                   ReferenceSpec(**d.get("reference", {})))

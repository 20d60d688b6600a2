"""The WAM as one object: MJCF text -> pinocchio kinematics, dynamics, IK and collision geometry.

MuJoCo (``Robot.mjspec()``) and pinocchio (``Robot.model``) are always built from the same XML text,
``Robot.mjcf_xml``, so the simulated plant and the planner's model cannot drift apart.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping

import mujoco
import numpy as np
import pinocchio as pin

from ..errors import SceneError, brief, real_floats
from ._checks import MAX_ABS, NDOF, joint_matrix, joint_vector, pose_matrix
from .dynamics import TorqueAccelerationBound, torque_acceleration_bound
from .ik import (MAX_POSITION_TOLERANCE_M, MAX_RESTARTS, MAX_ROTATION_TOLERANCE_RAD, POSITION_TOLERANCE_M,
                 ROTATION_TOLERANCE_RAD, IKResult, IKSolver)
from .limits import Limits
from .mjcf import DEFAULT_MJCF_PATH, JOINT_NAMES, robot_xml

if TYPE_CHECKING:
    from ..collision import CollisionChecker

#: libbarrett's home pose (folded), with J4 = 3.14 clamped to the manual's 3.1 rad upper limit.
HOME_Q = np.array([0.0, -1.9, 0.0, 3.1, 0.0, 0.0, 0.0])
HOME_Q.setflags(write=False)

#: Bodies in chain order; index = link number (0 = the fixed base). The hand is rigid on link 7.
LINK_BODIES = ("wam_base", "link1", "link2", "link3", "link4", "link5", "link6", "link7")
HAND_BODY = "hand"
#: Empty identity body around wam_base that carries the mount pose into pinocchio (see wam.xml).
MOUNT_WRAPPER = "wam_mount"
#: IK seed when the caller gives none: elbow and wrist bent, away from the straight-up singularity.
NEUTRAL_Q = np.array([0.0, 0.6, 0.0, 1.6, 0.0, 0.6, 0.0])
NEUTRAL_Q.setflags(write=False)


class Robot:
    """Pinocchio model of the WAM plus the text it came from. Not thread-safe: every query reuses
    ``self.data``; give each thread its own ``robot.clone()``."""

    def __init__(self, mjcf_xml: str, limits: Limits):
        if not isinstance(limits, Limits):
            raise ValueError(f"limits: expected a Limits, got {type(limits).__name__}")
        self.mjcf_xml = mjcf_xml
        self.limits = limits
        self.model_hash = hashlib.sha256(
            (mjcf_xml + "\n" + json.dumps(limits.as_dict(), sort_keys=True)).encode("utf-8")
        ).hexdigest()
        with tempfile.TemporaryDirectory(prefix="chekhov_wam_") as tmp:
            path = Path(tmp) / "wam.xml"
            path.write_text(mjcf_xml, encoding="utf-8")
            model = pin.buildModelFromMJCF(str(path))
            self._geometry = pin.buildGeomFromMJCF(model, str(path), pin.GeometryType.COLLISION)
        names = tuple(model.names[1:])
        if model.nq != NDOF or names != JOINT_NAMES:
            raise ValueError(f"mjcf_xml: expected revolute joints {JOINT_NAMES}, got {names}")
        if not (
            np.array_equal(model.lowerPositionLimit, limits.position_lower)
            and np.array_equal(model.upperPositionLimit, limits.position_upper)
        ):
            raise ValueError("mjcf_xml: joint ranges differ from limits.position_lower/upper (use load_robot)")
        model.velocityLimit = limits.velocity.copy()
        model.effortLimit = limits.torque.copy()
        self.model = model
        self.data = model.createData()
        self._frame_ids = {
            f.name: i
            for i, f in enumerate(model.frames)
            if f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME) and f.name != MOUNT_WRAPPER
        }
        self.geom_links: Mapping[str, int] = self._map_geoms()
        self._ik = IKSolver(model, self.data, limits.position_lower, limits.position_upper)
        self._reach = self._reach_model()

    # ------------------------------------------------------------------ construction helpers
    def _map_geoms(self) -> dict[str, int]:
        link_of_body = {b: i for i, b in enumerate(LINK_BODIES)} | {HAND_BODY: NDOF}
        out = {}
        for g in self._geometry.geometryObjects:
            body = self.model.frames[g.parentFrame].name
            if body not in link_of_body or not g.name.startswith(body + "_"):
                raise ValueError(f"mjcf_xml: collision geom {g.name!r} on body {body!r} is not named <body>_<part>")
            out[g.name] = link_of_body[body]
        return out

    def _reach_model(self) -> tuple[np.ndarray, float, dict[int, np.ndarray]]:
        """Shoulder point, shoulder-to-wrist-centre reach, and each link-7 frame's offset to the wrist
        centre: enough to reject far poses without iterating."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.zeros(NDOF))
        origin = {name: data.oMf[self._frame_ids[name]].translation.copy() for name in ("link1", "link3", "link5")}
        shoulder = origin["link1"]  # DH frame 1 origin: the J1 and J2 axes meet here
        reach = float(
            np.linalg.norm(origin["link3"] - shoulder)  # shoulder -> J4 axis (DH frame 3 origin)
            + np.linalg.norm(origin["link5"] - origin["link3"])  # J4 axis -> wrist centre (DH frame 5)
        )
        wrist = origin["link5"]  # the J5, J6, J7 axes meet here
        offsets = {
            fid: data.oMf[fid].actInv(wrist).copy()
            for fid in self._frame_ids.values()
            if self.model.frames[fid].parentJoint == NDOF
        }
        return shoulder, reach, offsets

    def clone(self) -> "Robot":
        """An independent Robot (own pinocchio data and IK scratch) from the same text and limits."""
        return Robot(self.mjcf_xml, self.limits)

    # ------------------------------------------------------------------ descriptive
    @property
    def joint_names(self) -> tuple[str, ...]:
        return JOINT_NAMES

    @property
    def home_q(self) -> np.ndarray:
        return HOME_Q

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Frames accepted by fk / jacobian / ik: the bodies (wam_base, link1..7, hand), flange, tool."""
        return tuple(self._frame_ids)

    @property
    def armature(self) -> np.ndarray:
        return self.model.armature.copy()

    @property
    def damping(self) -> np.ndarray:
        """Viscous joint damping [N m s/rad] of the simulated plant (not in inverse_dynamics)."""
        return self.model.damping.copy()

    @property
    def frictionloss(self) -> np.ndarray:
        """Dry joint friction [N m] of the simulated plant (not in inverse_dynamics)."""
        return self.model.friction.copy()

    def frame_id(self, frame: str) -> int:
        try:
            return self._frame_ids[frame]
        except (KeyError, TypeError):
            raise ValueError(f"frame: unknown frame {brief(frame)}; expected one of {sorted(self._frame_ids)}") from None

    def mjspec(self) -> mujoco.MjSpec:
        """A fresh MjSpec of the robot alone, for the world builder to add scene geometry to."""
        return mujoco.MjSpec.from_string(self.mjcf_xml)

    def mujoco_model(self) -> mujoco.MjModel:
        return mujoco.MjModel.from_xml_string(self.mjcf_xml)

    def geometry_model(self) -> pin.GeometryModel:
        """A fresh copy of the arm's collision geometry (capsules, boxes, cylinders as coal shapes),
        each object attached to its joint; ``geom_links[name]`` gives its link number (hand -> 7)."""
        return self._geometry.clone()

    def checker(self, scene: Any, **kwargs: Any) -> "CollisionChecker":
        from ..collision import CollisionChecker

        return CollisionChecker(self, scene, **kwargs)

    # ------------------------------------------------------------------ kinematics
    def fk(self, q: object, frame: str = "tool") -> np.ndarray:
        """World pose (4x4) of ``frame`` at configuration q [rad]."""
        fid = self.frame_id(frame)
        qv = joint_vector(q, "q")
        pin.forwardKinematics(self.model, self.data, qv)
        return pin.updateFramePlacement(self.model, self.data, fid).homogeneous

    def fk_batch(self, Q: object, frame: str = "tool") -> np.ndarray:
        """(N, 4, 4) world poses of ``frame`` for each row of Q (N, 7)."""
        fid = self.frame_id(frame)
        Qm = joint_matrix(Q, "Q")
        out = np.empty((Qm.shape[0], 4, 4))
        model, data = self.model, self.data
        for k, qk in enumerate(Qm):
            pin.forwardKinematics(model, data, qk)
            out[k] = pin.updateFramePlacement(model, data, fid).homogeneous
        return out

    def jacobian(self, q: object, frame: str = "tool") -> np.ndarray:
        """6x7 frame Jacobian, LOCAL_WORLD_ALIGNED: rows (v_x, v_y, v_z, w_x, w_y, w_z) of the frame
        origin, in world axes."""
        fid = self.frame_id(frame)
        qv = joint_vector(q, "q")
        return pin.computeFrameJacobian(self.model, self.data, qv, fid, pin.LOCAL_WORLD_ALIGNED).copy()

    # ------------------------------------------------------------------ dynamics (rigid body + armature)
    def gravity(self, q: object) -> np.ndarray:
        """Joint torques [N m] that hold q against gravity."""
        return pin.computeGeneralizedGravity(self.model, self.data, joint_vector(q, "q")).copy()

    def inverse_dynamics(self, q: object, v: object, a: object) -> np.ndarray:
        """tau = M(q) a + C(q, v) v + g(q) [N m], M including rotor armature. Joint damping and
        frictionloss are plant losses left out here (see ``damping``, ``frictionloss``)."""
        qv, vv, av = joint_vector(q, "q"), joint_vector(v, "v"), joint_vector(a, "a")
        return pin.rnea(self.model, self.data, qv, vv, av).copy()

    def mass_matrix(self, q: object) -> np.ndarray:
        """Joint-space inertia M(q) (7x7, symmetric, armature on the diagonal)."""
        M = pin.crba(self.model, self.data, joint_vector(q, "q"))
        return np.triu(M) + np.triu(M, 1).T

    def torque_acceleration_bound(
        self,
        n_samples: int = 2000,
        seed: int = 0,
        *,
        torque_nm: object = None,
        velocity_fraction: float = 1.0,
        payload_kg: float = 0.0,
    ) -> TorqueAccelerationBound:
        """Estimate of the joint accelerations the torque limits allow after gravity, Coriolis and
        friction (see ``TorqueAccelerationBound``); ``torque_nm`` defaults to ``limits.torque``.

        ``payload_kg`` adds a point mass at the tool point (on a copy of the model) to ask how the
        bound shrinks with a real hand or a grasped part; the model itself carries no hand mass.
        """
        tau = None if torque_nm is None else joint_vector(torque_nm, "torque_nm")
        if isinstance(payload_kg, bool) or not isinstance(payload_kg, (int, float)) or not payload_kg >= 0 or not math.isfinite(payload_kg):
            raise ValueError(f"payload_kg: expected a finite mass >= 0, got {brief(payload_kg)}")
        model, data = self.model, self.data
        if payload_kg > 0:
            model = self.model.copy()
            tool = model.frames[self.frame_id("tool")]
            model.inertias[tool.parentJoint] = model.inertias[tool.parentJoint] + pin.Inertia(
                float(payload_kg), tool.placement.translation, np.zeros((3, 3))
            )
            data = model.createData()
        return torque_acceleration_bound(
            model, data, self.limits, n_samples, seed, torque_nm=tau, velocity_fraction=velocity_fraction
        )

    # ------------------------------------------------------------------ inverse kinematics
    def ik(
        self,
        pose: object,
        seed: object = None,
        *,
        frame: str = "tool",
        restarts: int = 20,
        check: Callable[[np.ndarray], bool] | None = None,
        rng: np.random.Generator | None = None,
        max_iterations: int = 100,
        position_tolerance_m: float = POSITION_TOLERANCE_M,
        rotation_tolerance_rad: float = ROTATION_TOLERANCE_RAD,
    ) -> IKResult:
        """Joint configuration within the limits that puts ``frame`` at ``pose`` (4x4, world).

        The first attempt starts at ``seed`` (clipped into the limits; default NEUTRAL_Q), then up to
        ``restarts`` attempts from uniform random configurations drawn from ``rng`` (default: a fixed
        seed, so results are reproducible). ``check(q)`` returns True when q is acceptable.
        """
        fid = self.frame_id(frame)
        target = pin.SE3(pose_matrix(pose, "pose"))
        seeds = [NEUTRAL_Q if seed is None else joint_vector(seed, "seed")]
        if not _is_integer(restarts) or not 0 <= restarts <= MAX_RESTARTS:
            raise ValueError(f"restarts: expected an integer in [0, {MAX_RESTARTS}], got {brief(restarts)}")
        if not _is_integer(max_iterations) or max_iterations < 1:
            raise ValueError(f"max_iterations: expected a positive integer, got {brief(max_iterations)}")
        for name, tol, most in (("position_tolerance_m", position_tolerance_m, MAX_POSITION_TOLERANCE_M),
                                ("rotation_tolerance_rad", rotation_tolerance_rad, MAX_ROTATION_TOLERANCE_RAD)):
            if not (_is_real(tol) and 0 < tol <= most):  # NaN fails the comparison
                raise ValueError(f"{name}: expected a number in (0, {most:g}], got {brief(tol)}")
        if check is not None and not callable(check):
            raise ValueError(f"check: expected a callable q -> bool, got {type(check).__name__}")
        if rng is None:
            rng = np.random.default_rng(0)
        elif not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng: expected a numpy Generator, got {type(rng).__name__}")
        far = self._beyond_reach(fid, target)
        if far is not None:
            return IKResult(False, None, "unreachable", far, math.inf, 0)
        return self._ik.solve(
            fid,
            target,
            seeds,
            int(restarts),
            rng,
            check,
            max_iterations=int(max_iterations),
            position_tolerance_m=float(position_tolerance_m),
            rotation_tolerance_rad=float(rotation_tolerance_rad),
        )

    def _beyond_reach(self, fid: int, target: pin.SE3) -> float | None:
        """Distance [m] by which the wrist centre the pose implies lies beyond the arm's reach, or None."""
        shoulder, reach, offsets = self._reach
        offset = offsets.get(fid)
        if offset is None:
            return None
        excess = float(np.linalg.norm(target.act(offset) - shoulder)) - reach
        return excess if excess > 1e-6 else None


def load_robot(scene: Any = None, *, mjcf_path: str | Path | None = None) -> Robot:
    """Build the Robot for a scene (duck-typed; ``None`` = the asset's defaults).

    Reads ``scene.robot.mount_position`` (world xyz of the base plate's bottom face [m]),
    ``scene.robot.mount_yaw`` [rad] and ``scene.robot.limits`` (a Limits) when present.
    """
    cfg = getattr(scene, "robot", None) if scene is not None else None
    position = getattr(cfg, "mount_position", None)
    yaw = getattr(cfg, "mount_yaw", None)
    limits = getattr(cfg, "limits", None)
    if position is not None:
        try:
            position = real_floats(position)
        except (TypeError, ValueError):
            raise SceneError(f"expected 3 numbers, got {brief(position)}", field="robot.mount_position") from None
        if position.shape != (3,) or not (np.all(np.isfinite(position)) and np.abs(position).max() <= MAX_ABS):
            raise SceneError(f"expected 3 finite numbers within {MAX_ABS:g} m, got {brief(position.tolist())}",
                             field="robot.mount_position")
    if yaw is not None:
        if not (_is_real(yaw) and math.isfinite(yaw) and abs(yaw) <= MAX_ABS):
            raise SceneError(f"expected a finite angle within {MAX_ABS:g} rad, got {brief(yaw)}", field="robot.mount_yaw")
        yaw = float(yaw)
    if limits is None:
        limits = Limits()
    elif not isinstance(limits, Limits):
        raise SceneError(f"expected a Limits, got {type(limits).__name__}", field="robot.limits")
    path = DEFAULT_MJCF_PATH if mjcf_path is None else Path(mjcf_path)
    xml = robot_xml(path, limits, position, yaw)
    try:
        mujoco.MjModel.from_xml_string(xml)
    except ValueError as err:
        raise ValueError(f"mjcf_path: MuJoCo rejects {path}: {err}") from None
    return Robot(xml, limits)


def _is_real(x: object) -> bool:
    """A real number (Python, numpy, Fraction), not a bool."""
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def _is_integer(x: object) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, (bool, np.bool_))

"""The simulated WAM: MuJoCo physics of the arm in its scene, driven by joint torques at 1 kHz.

The plant is built from the same world spec the collision layer is judged against (``world.py``) plus
three things a running scenario needs that an MjModel cannot grow without a recompile:

* **Obstacle slots.** Every mocap box (the scene's movable boxes and ``spare_slots`` extra ones) is a
  slot whose size, pose and collision flags are edited in place; ``add_obstacle`` fills a free slot,
  ``remove_obstacle`` parks it (collision off, 50 m below the floor). Filling a slot took ~40 µs
  (mostly input checks) where ``MjSpec.recompile`` took ~0.9 ms and hands out a new model and data,
  which would invalidate every copy a predictor holds; 8 parked slots cost ~0.2 µs per step.
* **Brakes.** One joint equality constraint per joint (inactive), engaged at the current angles by
  ``freeze``/``delay``: a stiff soft constraint, so the arm stops within a few ms and creeps by well
  under a milliradian while the motors push at full torque.
* **Model error.** Link masses and inertias of the *plant* scaled (the controller's pinocchio model
  is not told), as in ``chekhov_app.scene.ModelError``.

Pushes are ``xfrc_applied`` wrenches (world frame, at the body COM) that end by themselves. Joint
damping and dry friction come from the MJCF (``robot.damping``, ``robot.frictionloss``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, NamedTuple, Sequence

import mujoco
import numba
import numpy as np

from ..robot.limits import NDOF, finite_vector
from .world import FLOOR_NAME, MOVABLE_RGBA, build_world_spec, mocap_body_name

SPARE_SLOTS = 8
NOISE_BLOCK = 256  # encoder noise draws made at once
CLEARANCE_EPS_M = 1e-6  # the smallest cap handed to mj_geomDistance (a cap <= 0 is not what it is made for)
PARK_POSITION = (0.0, 0.0, -50.0)
SPARE_PREFIX = "spare_slot"
BRAKE_SOLREF = (0.004, 1.0)  # time constant 4 ms (>= 2 steps, MuJoCo's stability rule), critically damped
BRAKE_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
HOLD_MODES = ("brake", "last_torque")
_EPS_S = 1e-9


class Contact(NamedTuple):
    """One MuJoCo contact between the arm and an obstacle; ``distance_m`` < 0 is penetration."""

    robot_geom: str
    obstacle_geom: str
    distance_m: float


class Clearance(NamedTuple):
    """Smallest arm-to-obstacle distance, capped at the query's margin (then no pair is named)."""

    distance_m: float
    robot_geom: str | None
    obstacle_geom: str | None


class Saturation(NamedTuple):
    """Torque saturation: the last command's joints at (or clipped to) their limit, and how many
    physics steps ran with at least one such joint."""

    joints: tuple[bool, ...]
    saturated_steps: int
    steps: int

    @property
    def any(self) -> bool:
        return any(self.joints)

    @property
    def fraction(self) -> float:
        return self.saturated_steps / self.steps if self.steps else 0.0


@dataclass
class _Slot:
    body: int
    mocap: int
    geom: int
    name: str | None  # None = free (parked)


@dataclass
class _Push:
    body: int
    wrench: np.ndarray
    until_s: float


@dataclass
class _Motion:
    t0: float
    t1: float
    p0: np.ndarray
    p1: np.ndarray
    q0: np.ndarray
    q1: np.ndarray


@numba.njit(cache=True)
def _clip_torque(tau, limit, out, saturated):
    """out = tau clipped to +-limit; returns -1 if tau is not finite (out untouched), else how many joints
    saturate. ``out`` may be the live ``MjData.ctrl``: nothing is written unless every torque is finite.

    A joint commanded exactly at its limit counts: a controller that clips first still saturates the motor."""
    for j in range(tau.shape[0]):
        if not math.isfinite(tau[j]):
            return -1
    n = 0
    for j in range(tau.shape[0]):
        t = tau[j]
        s = abs(t) >= limit[j]
        saturated[j] = s
        n += s
        out[j] = min(max(t, -limit[j]), limit[j])
    return n


@numba.njit(cache=True)
def _clearance_bounds(rg, og, kind, pair_ok, xpos, xmat, rbound, size, contype, conaffinity, margin,
                      out_bound, out_r, out_o):
    """Lower bounds on the distance of every (arm geom, obstacle geom) pair below ``margin``: into out_*, the
    number of them returned. The arm geom is its bounding sphere (centre geom_xpos, radius rbound); the obstacle
    is a plane (kind 1: height above it), a box (kind 2: sphere to the box itself) or its bounding sphere."""
    n = 0
    for i in range(rg.shape[0]):
        r = rg[i]
        cx, cy, cz = xpos[r, 0], xpos[r, 1], xpos[r, 2]
        rr = rbound[r]
        for j in range(og.shape[0]):
            o = og[j]
            if not pair_ok[i, j] or (contype[o] | conaffinity[o]) == 0:
                continue
            dx, dy, dz = cx - xpos[o, 0], cy - xpos[o, 1], cz - xpos[o, 2]
            if kind[j] == 1:  # plane: its normal is the frame's z axis (column 2 of the row-major xmat)
                b = dx * xmat[o, 2] + dy * xmat[o, 5] + dz * xmat[o, 8] - rr
            elif kind[j] == 2:  # box: coordinates in its frame (R^T d), outside the half sizes
                acc = 0.0
                for k in range(3):
                    loc = abs(dx * xmat[o, k] + dy * xmat[o, 3 + k] + dz * xmat[o, 6 + k]) - size[o, k]
                    if loc > 0.0:
                        acc += loc * loc
                b = math.sqrt(acc) - rr
            else:
                b = math.sqrt(dx * dx + dy * dy + dz * dz) - rr - rbound[o]
            if b < margin:
                out_bound[n] = b
                out_r[n] = r
                out_o[n] = o
                n += 1
    return n


def _number(value, name: str, *, lo: float = -math.inf, positive: bool = False) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(x) or x < lo or (positive and x <= 0):
        bound = "> 0" if positive else f">= {lo:g}"
        raise ValueError(f"{name}: expected a finite number {bound}, got {value!r}")
    return x


def _unit_quat(wxyz, name: str) -> np.ndarray:
    qv = np.array(finite_vector(wxyz, name, 4), dtype=float)
    n = float(np.linalg.norm(qv))
    if n < 1e-9:
        raise ValueError(f"{name}: quaternion must not be zero")
    return qv / n


def _slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    dot = float(q0 @ q1)
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        out = q0 + s * (q1 - q0)
    else:
        theta = math.acos(dot)
        out = (math.sin((1.0 - s) * theta) * q0 + math.sin(s * theta) * q1) / math.sin(theta)
    return out / np.linalg.norm(out)


class Plant:
    """MuJoCo WAM in its scene. Not thread-safe: one owner steps it (the executive's loop).

    ``model_error``: body name -> mass scale (link1..link7, hand), or 7 link scales; plant only.
    ``noise_rad``: standard deviation of the encoder noise (``encoders()``), drawn from ``seed``.
    """

    def __init__(self, robot, scene=None, *, seed: int = 0, model_error: Mapping[str, float] | Sequence[float] | None = None,
                 noise_rad: float = 0.0, spare_slots: int = SPARE_SLOTS):
        if isinstance(spare_slots, bool) or not isinstance(spare_slots, (int, np.integer)) or not 0 <= spare_slots <= 256:
            raise ValueError(f"spare_slots: expected an integer in 0..256, got {spare_slots!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
        self.robot = robot
        self.limits = robot.limits
        static = scene.static if scene is not None else ()
        movable = scene.movable if scene is not None else ()
        base_dir = scene.path.parent if scene is not None and getattr(scene, "path", None) is not None else None
        spec = build_world_spec(robot, static, movable, base_dir=base_dir)
        for k in range(int(spare_slots)):
            body = spec.worldbody.add_body(name=f"{SPARE_PREFIX}{k}", mocap=True, pos=list(PARK_POSITION))
            body.add_geom(name=f"{SPARE_PREFIX}{k}_box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.05, 0.05],
                          contype=0, conaffinity=0, rgba=[*MOVABLE_RGBA[:3], 0.0])
        for j in robot.joint_names:
            spec.add_equality(name=f"brake_{j}", type=mujoco.mjtEq.mjEQ_JOINT, name1=j,
                              objtype=mujoco.mjtObj.mjOBJ_JOINT, active=0,
                              solref=list(BRAKE_SOLREF), solimp=list(BRAKE_SOLIMP))
        m = spec.compile()
        self._m, self._d = m, mujoco.MjData(m)
        if m.nu != NDOF:
            raise ValueError(f"robot: expected {NDOF} motors in the world, got {m.nu}")
        self._ctrl = self._d.ctrl  # live views: MjData arrays never move
        self._qpos = self._d.qpos[:NDOF]
        self._qvel = self._d.qvel[:NDOF]
        self.dt_s = float(m.opt.timestep)
        self._rng = np.random.default_rng(int(seed))
        self._noise_buf = np.empty((0, NDOF))  # unit normals drawn ahead for encoders()
        self._noise_k = 0
        self.noise_rad = noise_rad

        self._qadr = np.array([m.joint(j).qposadr[0] for j in robot.joint_names])
        self._vadr = np.array([m.joint(j).dofadr[0] for j in robot.joint_names])
        self._act = np.array([m.actuator(a).id for a in robot.actuator_names])
        if not (np.array_equal(self._qadr, np.arange(NDOF)) and np.array_equal(self._vadr, np.arange(NDOF))
                and np.array_equal(self._act, np.arange(NDOF))):
            raise ValueError(f"robot: the world must start with the arm's {NDOF} joints and motors {', '.join(robot.actuator_names)}")
        self._brakes = np.array([m.equality(f"brake_{j}").id for j in robot.joint_names])
        self._torque = np.array(self.limits.torque, dtype=float)

        # ---- geometry roles
        root = m.body(robot.mount_body).id
        self._link_bodies = robot.link_bodies
        self._robot_bodies = {name: m.body(name).id for name in (*robot.link_bodies[1:], *robot.hand_bodies)}
        self._slots: list[_Slot] = []
        for box in movable:
            b = m.body(mocap_body_name(box.name)).id
            self._slots.append(_Slot(b, int(m.body_mocapid[b]), m.geom(f"obstacle_{box.name}").id, box.name))
        for k in range(int(spare_slots)):
            b = m.body(f"{SPARE_PREFIX}{k}").id
            self._slots.append(_Slot(b, int(m.body_mocapid[b]), m.geom(f"{SPARE_PREFIX}{k}_box").id, None))
        self._slot_of_geom = {s.geom: s for s in self._slots}
        self._static_names = {ob.name for ob in static}
        self._static_geoms = {m.geom(f"obstacle_{n}").id: f"obstacle_{n}" for n in self._static_names}
        self._static_geoms[m.geom(FLOOR_NAME).id] = FLOOR_NAME
        robot_geoms = [g for g in range(m.ngeom) if m.body_rootid[m.geom_bodyid[g]] == root]
        self._robot_geom_names = {g: m.geom(g).name for g in robot_geoms}
        obstacle_geoms = sorted([*self._static_geoms, *self._slot_of_geom])
        # clearance pairs as a (robot x obstacle) grid; geoms welded to one body (the base on the table) pair not
        self._rg = np.array(robot_geoms, dtype=int)
        self._og = np.array(obstacle_geoms, dtype=int)
        weld = m.body_weldid[m.geom_bodyid]
        self._pair_ok = weld[self._rg][:, None] != weld[self._og][None, :]
        gtype = m.geom_type[self._og]
        self._og_kind = np.where(gtype == int(mujoco.mjtGeom.mjGEOM_PLANE), 1,
                                 np.where(gtype == int(mujoco.mjtGeom.mjGEOM_BOX), 2, 0)).astype(np.int64)
        # live views (MjModel/MjData arrays never move; slot edits write into them) and the bound kernel's output
        self._views = {"xpos": self._d.geom_xpos, "xmat": self._d.geom_xmat, "rbound": m.geom_rbound,
                       "size": m.geom_size, "contype": m.geom_contype, "conaffinity": m.geom_conaffinity}
        npairs = self._rg.size * self._og.size
        self._bounds_out = (np.empty(npairs), np.empty(npairs, dtype=np.int64), np.empty(npairs, dtype=np.int64))
        self._role = np.zeros(m.ngeom, dtype=np.int8)
        self._role[robot_geoms] = 1
        self._role[obstacle_geoms] = 2
        floor = m.geom(FLOOR_NAME).id  # obstacles collide like the floor (world.py: contype 2, conaffinity 1)
        self._active_contype, self._active_conaffinity = int(m.geom_contype[floor]), int(m.geom_conaffinity[floor])

        # ---- model error (plant only)
        self._nominal_mass = m.body_mass.copy()
        self._nominal_inertia = m.body_inertia.copy()
        self.set_model_error(model_error)

        # ---- run-time state
        self._pushes: list[_Push] = []
        self._motions: dict[str, _Motion] = {}
        self._hold_mode: str | None = None
        self._hold_until = -math.inf
        self._hold_tau = np.zeros(NDOF)
        self._cmd = np.zeros(NDOF)
        self._sat = np.zeros(NDOF, dtype=bool)
        self._sat_steps = 0
        self._steps = 0
        _clip_torque(self._cmd, self._torque, self._cmd, self._sat)  # numba: load the kernels now, not in step 1
        self.reset(robot.home_q)
        self.clearance(0.1)

    # ------------------------------------------------------------------ configuration
    @property
    def noise_rad(self) -> float:
        return self._noise

    @noise_rad.setter
    def noise_rad(self, value: float) -> None:
        self._noise = _number(value, "noise_rad", lo=0.0)

    def set_model_error(self, model_error: Mapping[str, float] | Sequence[float] | None) -> None:
        """Scale link masses (and inertias, same density) from the nominal model; None restores it."""
        m = self._m
        m.body_mass[:] = self._nominal_mass
        m.body_inertia[:] = self._nominal_inertia
        if model_error is None:
            return
        if isinstance(model_error, Mapping):
            items = list(model_error.items())
        else:
            scales = finite_vector(model_error, "model_error", NDOF, "link mass scales")
            items = list(zip(self._link_bodies[1:], scales))
        for name, scale in items:
            if name not in self._robot_bodies:
                raise ValueError(f"model_error: unknown body {name!r}; expected one of {sorted(self._robot_bodies)}")
            s = _number(scale, f"model_error[{name!r}]", positive=True)
            b = self._robot_bodies[name]
            m.body_mass[b] = self._nominal_mass[b] * s
            m.body_inertia[b] = self._nominal_inertia[b] * s

    @property
    def mj_model(self) -> mujoco.MjModel:
        """The live MjModel, for viewers and predictors that copy it; do not step it yourself."""
        return self._m

    @property
    def mj_data(self) -> mujoco.MjData:
        return self._d

    # ------------------------------------------------------------------ state
    def reset(self, q, qd=None) -> None:
        """Arm at rest (or ``qd``) at q, t = 0; pushes, holds and obstacle motions end. The world
        (obstacle poses, added boxes, model error) stays as it is."""
        q = finite_vector(q, "q")
        lo, hi = self.limits.position_lower, self.limits.position_upper
        bad = np.flatnonzero((q < lo - 1e-9) | (q > hi + 1e-9))
        if bad.size:
            j = int(bad[0])
            raise ValueError(f"q[{j}]: {q[j]:g} is outside the joint limits [{lo[j]:g}, {hi[j]:g}]")
        qd = np.zeros(NDOF) if qd is None else finite_vector(qd, "qd")
        m, d = self._m, self._d
        mocap_pos, mocap_quat = d.mocap_pos.copy(), d.mocap_quat.copy()
        mujoco.mj_resetData(m, d)
        d.mocap_pos[:], d.mocap_quat[:] = mocap_pos, mocap_quat
        d.qpos[:NDOF] = q
        d.qvel[:NDOF] = qd
        d.eq_active[self._brakes] = 0
        self._pushes.clear()
        self._motions.clear()
        self._hold_mode, self._hold_until = None, -math.inf
        self._cmd[:] = 0.0
        self._sat[:] = False
        self._sat_steps = self._steps = 0
        mujoco.mj_forward(m, d)

    @property
    def t(self) -> float:
        return float(self._d.time)

    @property
    def q(self) -> np.ndarray:
        """True joint angles [rad] (a copy)."""
        return self._qpos.copy()

    @property
    def qd(self) -> np.ndarray:
        """True joint velocities [rad/s] (a copy)."""
        return self._qvel.copy()

    def encoders(self) -> np.ndarray:
        """Measured joint angles: q plus Gaussian noise of ``noise_rad`` (fresh draw per call).

        The unit normals are drawn NOISE_BLOCK calls at a time: the same stream, value for value, as one draw
        per call (numpy fills an array draw by draw), at a tenth of the cost in the 1 kHz loop."""
        q = self._qpos.copy()
        if self._noise > 0.0:
            k = self._noise_k
            if k >= len(self._noise_buf):
                self._noise_buf = self._rng.standard_normal((NOISE_BLOCK, NDOF))
                k = 0
            q += self._noise * self._noise_buf[k]
            self._noise_k = k + 1
        return q

    @property
    def applied_tau(self) -> np.ndarray:
        """Torque the motors applied in the last step [N m]: the clipped command, or what a hold
        substituted (zero while the drive is paused, the held torque under ``last_torque``)."""
        return self._ctrl.copy()

    @property
    def saturation(self) -> Saturation:
        return Saturation(tuple(bool(x) for x in self._sat), self._sat_steps, self._steps)

    @property
    def held(self) -> str | None:
        """The active hold ("brake", "last_torque", "paused") or None."""
        return self._hold_mode

    # ------------------------------------------------------------------ stepping
    def step(self, tau, n_steps: int = 1) -> None:
        """Apply ``tau`` [N m] (clipped to ``limits.torque``) for ``n_steps`` physics steps of ``dt_s``."""
        if type(n_steps) is not int or n_steps < 1:
            if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
                raise ValueError(f"n_steps: expected a positive integer, got {n_steps!r}")
            n_steps = int(n_steps)
        if type(tau) is not np.ndarray or tau.shape != (NDOF,) or tau.dtype != np.float64:
            tau = np.ascontiguousarray(tau, dtype=float)
            if tau.shape != (NDOF,):
                raise ValueError(f"tau: expected {NDOF} joint torques, got shape {tau.shape}")
        m, d = self._m, self._d
        if not (self._pushes or self._motions or self._hold_mode):  # nothing changes within the chunk
            clipped = _clip_torque(tau, self._torque, self._ctrl, self._sat)  # straight into the motors
            if clipped < 0:
                raise ValueError(f"tau: values must be finite ({tau.tolist()})")
            mujoco.mj_step(m, d, n_steps)
        else:
            cmd = self._cmd
            clipped = _clip_torque(tau, self._torque, cmd, self._sat)
            if clipped < 0:
                raise ValueError(f"tau: values must be finite ({tau.tolist()})")
            left = int(n_steps)
            while left:
                k = self._apply_events(left)
                if self._hold_mode is None or self._hold_mode == "brake":
                    self._ctrl[:] = cmd
                mujoco.mj_step(m, d, k)
                left -= k
        self._steps += n_steps
        if clipped:
            self._sat_steps += n_steps

    def _apply_events(self, left: int) -> int:
        """Bring pushes, holds and obstacle motions up to the current time; return how many steps
        may run before the next change (1 while an obstacle moves)."""
        d = self._d
        now = d.time
        horizon = left
        if self._pushes:
            if any(p.until_s <= now + _EPS_S for p in self._pushes):
                self._pushes = [p for p in self._pushes if p.until_s > now + _EPS_S]
                self._rebuild_wrenches()
            for p in self._pushes:
                horizon = min(horizon, self._steps_until(p.until_s))
        if self._hold_mode is not None:
            if self._hold_until <= now + _EPS_S:
                self._release_hold()
            else:
                horizon = min(horizon, self._steps_until(self._hold_until))
        if self._motions:
            for name in list(self._motions):
                mo = self._motions[name]
                s = 1.0 if mo.t1 <= mo.t0 else min(1.0, max(0.0, (now - mo.t0) / (mo.t1 - mo.t0)))
                slot = self._slot(name)
                d.mocap_pos[slot.mocap] = mo.p0 + s * (mo.p1 - mo.p0)
                d.mocap_quat[slot.mocap] = _slerp(mo.q0, mo.q1, s)
                if s >= 1.0:
                    del self._motions[name]
            if self._motions:
                horizon = 1
        return max(1, horizon)

    def _steps_until(self, t_s: float) -> int:
        return max(1, math.ceil((t_s - self._d.time) / self.dt_s - 1e-6))

    def _rebuild_wrenches(self) -> None:
        xfrc = self._d.xfrc_applied
        xfrc[:] = 0.0
        for p in self._pushes:
            xfrc[p.body] += p.wrench

    # ------------------------------------------------------------------ disturbances
    def push(self, body: str | int, force_xyz, torque_xyz=(0.0, 0.0, 0.0), duration_s: float = 0.1) -> None:
        """Wrench on an arm body from now for ``duration_s``: force [N] at its COM and torque [N m],
        both world frame. ``body``: a name (link1..link7, hand) or a link number 1..7."""
        if isinstance(body, (int, np.integer)) and not isinstance(body, bool):
            if not 1 <= int(body) <= NDOF:
                raise ValueError(f"body: link number must be 1..{NDOF}, got {body}")
            body = self._link_bodies[int(body)]
        if body not in self._robot_bodies:
            raise ValueError(f"body: unknown arm body {body!r}; expected one of {sorted(self._robot_bodies)} or 1..7")
        wrench = np.concatenate([finite_vector(force_xyz, "force_xyz", 3), finite_vector(torque_xyz, "torque_xyz", 3)])
        duration_s = _number(duration_s, "duration_s", positive=True)
        self._pushes.append(_Push(self._robot_bodies[body], wrench, self.t + duration_s))
        self._rebuild_wrenches()

    def freeze(self, duration_s: float, *, mode: str = "brake") -> None:
        """Hold the arm for ``duration_s`` from now.

        ``brake`` (``scene.Freeze``: someone holds the arm): every joint is locked where it is by a
        stiff constraint while the motors keep applying the controller's commands against it.
        ``last_torque``: the drives stop listening and keep their last torque (the arm is not locked
        and drifts wherever that torque takes it).
        """
        if mode not in HOLD_MODES:
            raise ValueError(f"mode: expected one of {list(HOLD_MODES)}, got {mode!r}")
        self._start_hold(mode, _number(duration_s, "duration_s", positive=True))

    def delay(self, duration_s: float) -> None:
        """Park the arm for ``duration_s``: drives paused (zero torque) and every joint braked where it is.

        The executive-level ``scene.Delay`` (a withheld dispatch) needs no plant action; this is the
        plant-side hold for a dispatcher that waits with the arm parked. Unlike ``freeze`` no motor
        torque acts against the brakes while it lasts.
        """
        self._start_hold("paused", _number(duration_s, "duration_s", positive=True))

    def _start_hold(self, mode: str, duration_s: float) -> None:
        m, d = self._m, self._d
        if mode in ("brake", "paused"):
            m.eq_data[self._brakes, 0] = d.qpos[:NDOF] - m.qpos0[:NDOF]
            d.eq_active[self._brakes] = 1
        else:
            d.eq_active[self._brakes] = 0
        self._hold_tau[:] = self._ctrl
        if mode == "paused":
            self._ctrl[:] = 0.0
        elif mode == "last_torque":
            self._ctrl[:] = self._hold_tau
        self._hold_mode = mode
        self._hold_until = self.t + duration_s

    def _release_hold(self) -> None:
        self._d.eq_active[self._brakes] = 0
        self._hold_mode, self._hold_until = None, -math.inf

    # ------------------------------------------------------------------ obstacles
    @property
    def obstacle_names(self) -> tuple[str, ...]:
        """Static obstacles, then the movable/added boxes present now."""
        return (*sorted(self._static_names), *[s.name for s in self._slots if s.name is not None])

    def _slot(self, name: str) -> _Slot:
        for s in self._slots:
            if s.name == name:
                return s
        if name in self._static_names:
            raise ValueError(f"name: {name!r} is a static obstacle; only movable or added boxes can change")
        present = [s.name for s in self._slots if s.name is not None]
        raise ValueError(f"name: no movable obstacle named {name!r} (present: {', '.join(present) or 'none'})")

    def obstacle_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(position [m], wxyz) of a movable or added box now."""
        slot = self._slot(name)
        return self._d.mocap_pos[slot.mocap].copy(), self._d.mocap_quat[slot.mocap].copy()

    def add_obstacle(self, box) -> None:
        """Place a ``scene.Box`` in a free slot (collides from the next step on)."""
        for attr in ("name", "size", "position", "wxyz"):
            if not hasattr(box, attr):
                raise ValueError(f"box: expected a scene Box (name, size, position, wxyz), got {type(box).__name__}")
        name = str(box.name)
        if name in self._static_names or any(s.name == name for s in self._slots):
            raise ValueError(f"box.name: {name!r} is already an obstacle; pick a new name")
        half = finite_vector(box.size, "box.size", 3) / 2.0
        if np.any(half <= 0):
            raise ValueError(f"box.size: extents must be > 0 ({list(box.size)})")
        pos = finite_vector(box.position, "box.position", 3)
        quat = _unit_quat(box.wxyz, "box.wxyz")
        free = next((s for s in self._slots if s.name is None), None)
        if free is None:
            raise ValueError(f"box: no free obstacle slot left (spare_slots={len(self._slots)} in use); "
                             "remove one or build the plant with more spare_slots")
        m, d = self._m, self._d
        g = free.geom
        m.geom_size[g] = half
        m.geom_rbound[g] = float(np.linalg.norm(half))
        m.geom_aabb[g] = [0.0, 0.0, 0.0, *half]
        m.geom_contype[g] = self._active_contype
        m.geom_conaffinity[g] = self._active_conaffinity
        m.body_contype[free.body] = self._active_contype  # the broadphase filters bodies first
        m.body_conaffinity[free.body] = self._active_conaffinity
        m.geom_rgba[g] = MOVABLE_RGBA
        d.mocap_pos[free.mocap] = pos
        d.mocap_quat[free.mocap] = quat
        free.name = name

    def remove_obstacle(self, name: str) -> None:
        """Take a movable or added box out of the world (its slot becomes free)."""
        slot = self._slot(name)
        m, d = self._m, self._d
        m.geom_contype[slot.geom] = m.body_contype[slot.body] = 0
        m.geom_conaffinity[slot.geom] = m.body_conaffinity[slot.body] = 0
        m.geom_rgba[slot.geom, 3] = 0.0
        d.mocap_pos[slot.mocap] = PARK_POSITION
        self._motions.pop(name, None)
        slot.name = None

    def move_obstacle(self, name: str, position, wxyz=None, duration_s: float = 0.0) -> None:
        """Move a movable or added box to ``position`` (``wxyz``: None keeps its rotation), jumping
        (``duration_s`` = 0) or on a straight line over ``duration_s`` of simulated time."""
        slot = self._slot(name)
        p1 = np.array(finite_vector(position, "position", 3))
        d = self._d
        q0 = d.mocap_quat[slot.mocap].copy()
        q1 = q0 if wxyz is None else _unit_quat(wxyz, "wxyz")
        duration_s = _number(duration_s, "duration_s", lo=0.0)
        if duration_s == 0.0:
            self._motions.pop(name, None)
            d.mocap_pos[slot.mocap] = p1
            d.mocap_quat[slot.mocap] = q1
            return
        self._motions[name] = _Motion(self.t, self.t + duration_s, d.mocap_pos[slot.mocap].copy(), p1, q0, q1)

    # ------------------------------------------------------------------ collision queries
    def _geom_label(self, g: int) -> str | None:
        if self._role[g] == 1:
            return self._robot_geom_names[g]
        if g in self._static_geoms:
            return self._static_geoms[g]
        slot = self._slot_of_geom.get(g)
        return None if slot is None or slot.name is None else f"obstacle_{slot.name}"

    def robot_obstacle_contacts(self) -> list[Contact]:
        """MuJoCo's contacts between the arm and obstacles (floor included) at the current state.

        The fixed base plate standing on the table is no contact: MuJoCo never collides geoms welded
        to the same (static) body, and the base and the static scene are both welded to the world.
        Recomputes the collision pass (``mj_fwdPosition``, ~10 us); a loop that steps the plant every cycle
        reads ``step_contacts`` instead, which is free.
        """
        mujoco.mj_fwdPosition(self._m, self._d)
        return self.step_contacts()

    @property
    def in_contact(self) -> bool:
        """Whether the last step's collision pass found any contact (one int read: the per-cycle check).

        Every contact in this world involves the arm: obstacles and the floor are welded to the world (MuJoCo
        never collides two world-welded bodies) and the arm's geoms do not collide with each other."""
        return self._d.ncon > 0

    def step_contacts(self) -> list[Contact]:
        """Arm-obstacle contacts of the last step, as MuJoCo's collision pass found them at the state that step
        started from (``mj_step`` runs it before integrating): no recomputation, so checking every cycle is free."""
        d = self._d
        out: list[Contact] = []
        n = d.ncon
        if n == 0:
            return out
        geoms = d.contact.geom[:n]
        dist = d.contact.dist[:n]
        roles = self._role[geoms]
        for k in np.flatnonzero(roles[:, 0] != roles[:, 1]):
            g1, g2 = int(geoms[k, 0]), int(geoms[k, 1])
            if roles[k, 0] == 0 or roles[k, 1] == 0:
                continue
            r, o = (g1, g2) if roles[k, 0] == 1 else (g2, g1)
            label = self._geom_label(o)
            if label is not None:
                out.append(Contact(self._robot_geom_names[r], label, float(dist[k])))
        return out

    def clearance(self, margin_m: float) -> Clearance:
        """Smallest distance between an arm geom and an obstacle, via ``mj_geomDistance``.

        Pairs that cannot come closer than ``margin_m`` are skipped, so the result is exact below the margin and
        ``Clearance(margin_m, None, None)`` means "at least margin_m". The bound is the distance between the
        bounding spheres, or for a box obstacle the arm geom's bounding sphere to the box itself: with spheres
        alone the table's (1.1 m radius) let every arm geom through (~200 us a call in numpy; ~10-35 us now). The
        exact queries then run nearest bound first, each capped at the best distance so far, and stop at the first
        bound >= max(best, 0); pairs that may overlap are always queried (a bound says nothing of the depth).
        Pairs welded to the same body (the base plate on the table) are not pairs.
        """
        margin_m = _number(margin_m, "margin_m", positive=True)
        m, d = self._m, self._d
        mujoco.mj_kinematics(m, d)
        v = self._views
        n = _clearance_bounds(self._rg, self._og, self._og_kind, self._pair_ok, v["xpos"], v["xmat"], v["rbound"],
                              v["size"], v["contype"], v["conaffinity"], margin_m, *self._bounds_out)
        best = Clearance(margin_m, None, None)
        bound, rs, os_ = (a[:n] for a in self._bounds_out)
        for k in np.argsort(bound, kind="stable").tolist():
            # a bound >= 0 is a true lower bound (the geom's sphere lies outside); below 0 the geoms may overlap by
            # more than any bound says (a link deep in the table), so those pairs are always queried
            if bound[k] >= max(best.distance_m, 0.0):
                break
            r, o = int(rs[k]), int(os_[k])
            dist = mujoco.mj_geomDistance(m, d, r, o, max(best.distance_m, CLEARANCE_EPS_M), None)
            if dist < best.distance_m:
                best = Clearance(float(dist), self._robot_geom_names[r], self._geom_label(o))
        return best

    def min_clearance_m(self, margin_m: float) -> float:
        """``clearance(margin_m).distance_m``: capped at margin_m, negative when penetrating."""
        return self.clearance(margin_m).distance_m

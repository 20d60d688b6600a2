"""A plant without dynamics, for the UI's preview: the arm is exactly where the executive's reference puts it.

The preview used to be a second driver that played plans by itself (and so needed a second planner in the UI).
Now it is this plant under the same executive and session as the MuJoCo one: the executive dispatches, monitors
and replans as always, and the plant follows the reference it is handed each cycle (``follow``): the arm is where the
reference was one control cycle ago, exactly (the state after a step is the command of that step). It cannot be pushed (no dynamics to push: ``pushable = False``); ``freeze`` holds the arm
where it is, so the executive sees the arm fall behind and escalates as it would on the real plant. It has no
contact model: no contacts, and an unbounded clearance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..robot.limits import NDOF

DT_S = 0.001  # the executive's control period


@dataclass
class _Glide:
    t0: float
    t1: float
    p0: np.ndarray
    p1: np.ndarray
    wxyz: np.ndarray


class KinematicPlant:
    """The plant interface the executive drives (``t``, ``q``, ``encoders``, ``step`` ...), kinematically."""

    kinematic = True
    pushable = False

    def __init__(self, robot, scene=None, *, dt_s: float = DT_S):
        self.robot = robot
        self.dt_s = float(dt_s)
        self._t = 0.0
        self._q = np.zeros(NDOF)
        self._qd = np.zeros(NDOF)
        self._next: tuple[np.ndarray, np.ndarray] | None = None
        self._tau = np.zeros(NDOF)
        self._hold_until = -math.inf
        self._boxes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._glides: dict[str, _Glide] = {}
        self._static = tuple(sorted(o.name for o in getattr(scene, "static", ()) or ()))
        self.noise_rad = 0.0  # accepted, never applied: the preview measures exactly

    # ------------------------------------------------------------------ state
    def reset(self, q, qd=None) -> None:
        self._q = np.array(q, float).reshape(NDOF)
        self._qd = np.zeros(NDOF) if qd is None else np.array(qd, float).reshape(NDOF)
        self._next = None

    @property
    def t(self) -> float:
        return self._t

    @property
    def q(self) -> np.ndarray:
        return self._q.copy()

    @property
    def qd(self) -> np.ndarray:
        return self._qd.copy()

    def encoders(self) -> np.ndarray:
        return self._q.copy()

    @property
    def applied_tau(self) -> np.ndarray:
        return self._tau.copy()

    @property
    def held(self) -> str | None:
        return "brake" if self._t < self._hold_until else None

    # ------------------------------------------------------------------ stepping
    def follow(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Where the next step puts the arm (the executive's reference at this cycle)."""
        self._next = (q, qd)

    def step(self, tau, n_steps: int = 1) -> None:
        """One control period per step: the arm takes the pose it was told to follow (held: stays put)."""
        self._tau = np.asarray(tau, float).copy()
        self._t += self.dt_s * int(n_steps)
        if self._t < self._hold_until or self._next is None:
            self._qd = np.zeros(NDOF)
        else:
            q, qd = self._next
            self._q = np.array(q, float)
            self._qd = np.array(qd, float)
        self._next = None
        for name, g in list(self._glides.items()):
            s = min(max((self._t - g.t0) / max(g.t1 - g.t0, 1e-12), 0.0), 1.0)
            self._boxes[name] = (g.p0 + s * (g.p1 - g.p0), g.wxyz if s >= 1.0 else self._boxes[name][1])
            if s >= 1.0:
                del self._glides[name]

    def freeze(self, duration_s: float, **_: object) -> None:
        """Hold the arm where it is for ``duration_s`` (someone holds it)."""
        self._hold_until = self._t + float(duration_s)

    # ------------------------------------------------------------------ what a contact model would say
    @property
    def in_contact(self) -> bool:
        return False

    def step_contacts(self) -> list:
        return []

    def robot_obstacle_contacts(self) -> list:
        return []

    def min_clearance_m(self, margin_m: float) -> float:
        return math.inf

    # ------------------------------------------------------------------ obstacles (kept so views and tests agree)
    @property
    def obstacle_names(self) -> tuple[str, ...]:
        return (*self._static, *self._boxes)

    def obstacle_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        p, w = self._boxes[name]
        return p.copy(), w.copy()

    def add_obstacle(self, box) -> None:
        if box.name in self._boxes:
            raise ValueError(f"add_obstacle: {box.name!r} is already in the plant")
        self._boxes[box.name] = (np.array(box.position, float), np.array(box.wxyz, float))

    def remove_obstacle(self, name: str) -> None:
        self._boxes.pop(name)
        self._glides.pop(name, None)

    def move_obstacle(self, name: str, position, wxyz=None, duration_s: float = 0.0) -> None:
        p0, w0 = self._boxes[name]
        p1 = np.array(position, float)
        w1 = w0 if wxyz is None else np.array(wxyz, float)
        if duration_s > 0.0:
            self._glides[name] = _Glide(self._t, self._t + float(duration_s), p0, p1, w1)
        else:
            self._glides.pop(name, None)
            self._boxes[name] = (p1, w1)

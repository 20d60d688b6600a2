"""One task run on one plant, the same for every front: headless runs, the browser UI and the benchmarks.

A ``Session`` owns the plant it is given (MuJoCo, or the UI preview's kinematic one) and the executive of the
task being flown. The fronts are loops over it:

* ``start(goals, ...)`` plans the task from where the arm is and dispatches it (the executive's clock starts);
* ``step(n)`` runs ``n`` 1 ms control cycles (obstacles moving in the plant are reported to the planner at the
  perception rate, every ``OBSTACLE_EVERY`` cycles);
* ``handle(event)`` acts on one disturbance value object (``scene.disturbance``): a ``match`` on its type, so a
  new kind is one new case here, not a string compared in three fronts;
* ``world_changed(report)`` after the Workbench applied an obstacle change: the box goes into the plant and the
  executive hears of it, once, here (the real-time UI driver calls the two halves, ``mirror`` and ``react``, from
  its two threads).

What the executive does is its ``mode`` (``modes.Mode``, the state machine); the fallback ladder of its plans is
``ladder.climb``; the task's clock, its windows and their shifting after a replan live in the executive (one copy).
The session never reads or writes the Workbench's ``current_q``: the arm's configuration is the plant's, and every
plan call names its start.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..scene.disturbance import (Delay, Disturbance, Freeze, GoalChange, ModelError, Noise, ObstacleAdd,
                                 ObstacleMove, ObstacleRemove, Push)
from .executive import Dynamics, Executive, ExecutiveWorld, RunLog
from .modes import Mode

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..planner.plan import Plan
    from ..planner.world import UpdateReport
    from ..scene.model import Task
    from ..sim.kinematic import KinematicPlant
    from ..sim.plant import Plant as MujocoPlant
    from ..workbench import Workbench

OBSTACLE_EVERY = 20  # control cycles between obstacle pose reports to the planner while one moves (50 Hz)
#: A moving box is reported to the planner as the volume it sweeps over this horizon [s] at its perceived velocity
#: (the last two reports): a plan, a re-seed or a retreat made against where it is now would run into where it
#: goes next (the shipped obstacle_cross carries a parcel into the arm's retreat that way). About the time a stop
#: and a replan take at the WAM's limits.
PREDICT_S = 0.5


@dataclass(frozen=True)
class Handled:
    """What ``Session.handle`` did with an event, in one line for a user. ``acted``: False when it was refused
    (e.g. a push on the kinematic preview) or needs a running task."""

    acted: bool
    message: str


class Session:
    """A plant, the Workbench that plans for it, and the executive of the current task.

    ``planner``: what the executive plans through (default: ``wb``; the UI's real-time driver passes its plan desk,
    which answers the same calls). ``executive`` keyword arguments (``trace_every``, ``shortcut``, ``predict``) are
    passed to every ``Executive`` the session starts.
    """

    def __init__(self, wb: Workbench, plant: MujocoPlant | KinematicPlant, *, planner: ExecutiveWorld | None = None,
                 **executive: Any):
        self.wb = wb
        self.plant = plant
        self.planner: ExecutiveWorld = wb if planner is None else planner
        self._ex_kw = {k: v for k, v in executive.items() if v is not None}
        self.ex: Executive | None = None
        self._moving: dict[str, float] = {}  # box name -> plant time its scripted motion ends
        self._seen: dict[str, tuple[float, np.ndarray, tuple[float, ...]]] = {}  # box -> (t, position, true size)
        #: Retries while stopped (or retreating) are not run inside ``step`` but flagged in ``retry_due`` for the
        #: caller to run with ``retry()``: the UI's real-time driver plans them on its replanner thread, where a
        #: plan of 0.1-1 s does not hold up the sim (a retry's plan ran under the sim lock before).
        self.defer_retries = False
        self.retry_due = False

    @classmethod
    def mujoco(cls, wb: Workbench, q0: ArrayLike, *, seed: int = 0, model_error=None, noise_rad: float = 0.0,
               spare_slots: int | None = None, **executive: Any) -> "Session":
        """A session on the MuJoCo WAM of ``wb``'s scene, at rest at ``q0``."""
        from ..sim import Plant
        from ..sim.plant import SPARE_SLOTS

        plant = Plant(wb.robot, wb.scene, seed=seed, model_error=model_error, noise_rad=noise_rad,
                      spare_slots=SPARE_SLOTS if spare_slots is None else max(SPARE_SLOTS, spare_slots))
        plant.reset(np.asarray(q0, float))
        return cls(wb, plant, **executive)

    @classmethod
    def kinematic(cls, wb: Workbench, q0: ArrayLike, **executive: Any) -> "Session":
        """A session on a plant without dynamics (``sim.KinematicPlant``: the UI's preview), at ``q0``."""
        from ..sim.kinematic import KinematicPlant

        plant = KinematicPlant(wb.robot, wb.scene)
        plant.reset(np.asarray(q0, float))
        for box in wb.obstacles.values():
            plant.add_obstacle(box)
        return cls(wb, plant, **executive)

    # ------------------------------------------------------------------ the task
    def start(self, goals, *, start=None, duration=None, windows: dict[int, tuple[float, float]] | None = None,
              goal_names: list[str] | None = None, relax_timing: bool = False, elapsed_s: float = 0.0) -> Executive:
        """Plan ``goals`` from ``start`` (default: where the plant's arm is) and dispatch them: a new executive and
        log, the task clock started ``elapsed_s`` ago (windows count from then). PlanningError (nothing changes)
        when no first plan exists; ``relax_timing``: one refused for its timing is flown untimed instead."""
        ex = Executive(self.planner, self.plant, **self._ex_kw)
        ex.start(list(goals), start=start, duration=duration, windows=windows, goal_names=goal_names,
                 relax_timing=relax_timing, elapsed_s=elapsed_s)
        self.ex = ex
        return ex

    def start_task(self, task: Task, *, relax_timing: bool = False) -> Executive:
        """``start`` for a scene ``Task`` (its goals, windows and duration, from its start pose)."""
        goals = [g.pose for g in task.goals]
        windows = {i: g.window for i, g in enumerate(task.goals) if g.window is not None}
        return self.start(goals, start=task.start, duration=task.duration, windows=windows, goal_names=goals,
                          relax_timing=relax_timing)

    def stop(self) -> None:
        """Forget the task: the arm stands where it is (nothing is stepped until the next ``start``)."""
        self.ex = None

    # ------------------------------------------------------------------ the loop
    def step(self, n: int = 1) -> None:
        """``n`` control cycles of the executive (nothing without a task)."""
        ex = self.ex
        if ex is None:
            return
        step = ex.step
        log = ex.log
        defer, plant = self.defer_retries, self.plant
        for _ in range(n):
            if self._moving and log.cycles % OBSTACLE_EVERY == 0:
                self._sync_moving()
            if defer and ex.retry_due(plant.t):
                ex.take_retry()  # the executive's own retry in ``step`` would plan here: the caller's now
                self.retry_due = True
            step()

    def retry(self) -> None:
        """The retry ``step`` left to the caller (``defer_retries``): the executive tries to plan from where the arm
        is now, as its own step would have (a plan resumes the task; none backs the period off)."""
        self.retry_due = False
        ex = self.ex
        if ex is not None:
            ex.retry(self.plant.t, ex.estimator.estimate)

    def retry_settled(self) -> None:
        """A deferred retry ended without the executive deciding (dropped, superseded): it retries again as usual."""
        ex = self.ex
        if ex is not None:
            ex.retry_settled(self.plant.t)

    def handle(self, event: Disturbance, *, origin: str = "scenario") -> Handled:
        """Act on one disturbance now (its ``at_s`` is the caller's business); logged as ``origin:kind``."""
        ex, plant, wb = self.ex, self.plant, self.wb
        match event:
            case Push(link=link, force_n=force, torque_nm=torque, duration_s=d):
                if not isinstance(plant, Dynamics):
                    return Handled(False, "push: ignored by the kinematic preview (no dynamics); "
                                          "the executive driver acts on it")
                if ex is not None:
                    ex.push(link, force, torque, d)
                else:
                    plant.push(int(link), force, torque, d)
                text = f"push link {link}: {list(force)} N for {d:g} s"
            case Delay(duration_s=d):
                if ex is None:
                    return Handled(False, "delay: needs a running task")
                ex.delay(d)
                text = f"delay {d:g} s"
            case Freeze(duration_s=d):
                if ex is not None:
                    ex.freeze(d)
                else:
                    plant.freeze(d)
                text = f"freeze {d:g} s"
            case GoalChange(goal=i, pose=pose):
                if ex is None:
                    return Handled(False, "goal_change: needs a running task")
                ex.change_goal(i, pose)
                text = f"goal {i} -> {pose}"
            case ObstacleMove(name=name, position=pos, wxyz=wxyz, duration_s=d):
                wxyz = wxyz if wxyz is not None else tuple(wb.obstacles[name].wxyz)
                if d > 0:  # the plant moves it; the planner hears where it is at the perception rate
                    plant.move_obstacle(name, pos, wxyz, duration_s=d)
                    self._moving[name] = plant.t + d
                    size = self._seen[name][2] if name in self._seen else tuple(wb.obstacles[name].size)
                    self._seen[name] = (plant.t, np.asarray(plant.obstacle_pose(name)[0], float), size)
                else:  # a jump ends any glide under way: the box is itself again, where it lands
                    self._moving.pop(name, None)
                    seen = self._seen.pop(name, None)
                    self.world_changed(wb.move_obstacle(name, pos, wxyz, size=seen[2] if seen else None))
                text = f"move {name}"
            case ObstacleAdd(box=box):
                self.world_changed(wb.add_obstacle(box))
                text = f"add {box.name}"
            case ObstacleRemove(name=name):
                self._moving.pop(name, None)
                self._seen.pop(name, None)
                self.world_changed(wb.remove_obstacle(name))
                text = f"remove {name}"
            case ModelError(mass_scale=scale):
                if not isinstance(plant, Dynamics):
                    return Handled(False, "model_error: ignored by the kinematic preview (no dynamics); "
                                          "the executive driver acts on it")
                plant.set_model_error(tuple(scale))
                text = "model error"
            case Noise(q_std_rad=std):
                plant.noise_rad = std
                text = f"noise {std:g} rad"
            case _:
                raise TypeError(f"handle: not a disturbance: {type(event).__name__}")
        if ex is not None:
            ex.log.events.append({"t_s": plant.t, "event": f"{origin}:{event.kind}"})
        return Handled(True, text)

    # ------------------------------------------------------------------ the world
    def world_changed(self, report: UpdateReport) -> None:
        """After the Workbench applied an obstacle change (``report``): the plant and the executive follow it."""
        self.mirror(report.name)
        self.react(report)

    def mirror(self, name: str) -> None:
        """Put box ``name`` into the plant where the Workbench has it now (or take it out); a box the plant is
        moving itself stays the plant's (the Workbench holds its predicted sweep, not the box)."""
        if name in self._moving:
            return
        box = self.wb.obstacles.get(name)
        have = name in self.plant.obstacle_names
        if box is None:
            if have:
                self.plant.remove_obstacle(name)
        elif have:
            self.plant.move_obstacle(name, box.position, box.wxyz)
        else:
            self.plant.add_obstacle(box)

    def react(self, report: UpdateReport) -> None:
        """The executive hears of an obstacle change the plant already has (replans when its plan is blocked)."""
        if self.ex is not None:
            self.ex.obstacle_event(report, report.name)

    def _sync_moving(self) -> None:
        """Report each moving box: while it moves, as the box swept over ``PREDICT_S`` at its perceived velocity
        (in the box's own frame, so the sweep stays a box); at the end of its motion, as itself where it stopped."""
        plant = self.plant
        for name, until in list(self._moving.items()):
            pos, wxyz = plant.obstacle_pose(name)
            pos = np.asarray(pos, float)
            t0, p0, size = self._seen[name]
            self._seen[name] = (plant.t, pos, size)
            if plant.t >= until + plant.dt_s:  # the plant has set the box down (its glide ends a cycle after)
                del self._moving[name], self._seen[name]
                self.react(self.wb.move_obstacle(name, tuple(pos), tuple(wxyz), size=size))
                continue
            velocity = (pos - p0) / (plant.t - t0) if plant.t > t0 else np.zeros(3)
            box = self.wb.obstacles[name]
            for horizon in (PREDICT_S, 0.5 * PREDICT_S, 0.0):
                # never a sweep over where the arm is now: the arm must still be able to plan its way out of it
                ahead = velocity * horizon
                local = _rotation(wxyz).T @ ahead  # the sweep along the box's own axes
                swept = replace(box, size=tuple(float(s) for s in np.asarray(size) + np.abs(local)),
                                position=tuple(float(v) for v in pos + 0.5 * ahead), wxyz=tuple(wxyz))
                if horizon == 0.0 or not self.wb.world.collides(swept, np.asarray(plant.q, float)[None]).any():
                    break
            self.react(self.wb.move_obstacle(name, swept.position, swept.wxyz, size=swept.size))

    # ------------------------------------------------------------------ what it is doing
    @property
    def moving(self) -> bool:
        """A scripted obstacle motion is still under way."""
        return bool(self._moving)

    @property
    def mode(self) -> Mode:
        return Mode.IDLE if self.ex is None else self.ex.mode

    @property
    def plan(self) -> Plan | None:
        """The plan being flown (None: no task, or stopped with none to fly)."""
        ex = self.ex
        return None if ex is None or ex.mode.stopped else ex.plan

    @property
    def log(self) -> RunLog | None:
        return None if self.ex is None else self.ex.log

    @property
    def done(self) -> bool:
        return self.ex is not None and self.ex.done

    @property
    def stopped(self) -> bool:
        return self.ex is not None and self.ex.stopped

    @property
    def q(self) -> np.ndarray:
        """The arm's configuration (the plant's: the one source of where the arm is)."""
        return self.plant.q

    @property
    def t_s(self) -> float:
        return float(self.plant.t)


def _rotation(wxyz) -> np.ndarray:
    """The rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in wxyz)
    n = (w * w + x * x + y * y + z * z) ** 0.5 or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])

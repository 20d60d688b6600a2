"""Headless runs: a scene's task with a scenario's scripted disturbances, faster than real time, as a report.

The runner is the thin front the tests and benchmarks use (the browser UI is the other): a loop over one
``executive.Session`` (the MuJoCo plant and the executive), feeding it the scenario's events at their times, and
turning the executive's log into the JSON report described in the README.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
import traceback
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import CompileError, PlanningError, SceneError
from ..executive.executive import Executive
from ..executive.session import Session
from ..planner.plan import Plan
from ..scene.disturbance import ModelError, Noise, ObstacleAdd

if TYPE_CHECKING:
    from tqdm import tqdm

    from ..scene.model import Scenario, Scene, Task
    from ..sim.plant import Plant as MujocoPlant
    from ..workbench import Workbench

TRACE_EVERY = 10  # control cycles between trace samples (100 Hz) when traces are kept (plots, --trace)
SETTLE_S = 0.5  # simulated after the last arrival, so a late overshoot would still be seen
DISTURBED_SETTLE_S = 2.0  # simulated after a disturbance that comes once the task is done
AT_REST_RAD_S = 0.05  # a run ends once settled at rest (a tube's goal box admits +-0.05 rad/s), or at its limit
STOPPED_WAIT_S = 5.0  # a stopped arm's retries after the scenario's last change, before the run gives up
TIMEOUT_PAD_S = 20.0
MAX_EXTENSION_S = 60.0  # how far replans may push the end of a run past its first plan's


@dataclass(frozen=True)
class RunSpec:
    """What to run: a scenario (default: the first, or 'nominal') of the scene, or a task without disturbances."""

    scenario: str | None = None
    task: str | None = None
    seed: int = 0
    trace_every: int = TRACE_EVERY  # 0: no traces (the CLI keeps none unless --plot or --trace)
    max_sim_s: float | None = None
    shortcut: bool = True  # plans skip roadmap nodes where a straight local tube is faster (Executive.shortcut)


def _pick(scene: Scene, spec: RunSpec) -> tuple[Scenario | None, Task]:
    scenarios = {s.name: s for s in scene.scenarios}
    if spec.scenario is not None:
        if spec.scenario not in scenarios:
            raise PlanningError(f"--scenario: no scenario {spec.scenario!r} in {scene.name} "
                                f"(have: {', '.join(scenarios) or 'none'})", reason="bad_input")
        sc = scenarios[spec.scenario]
        return sc, scene.task(sc.task)
    if spec.task is not None:
        return None, scene.task(spec.task)
    if "nominal" in scenarios:
        sc = scenarios["nominal"]
        return sc, scene.task(sc.task)
    if not scene.tasks:
        raise PlanningError(f"{scene.name}: the scene defines no task to run", reason="bad_input")
    return None, scene.tasks[0]


class Outcome(StrEnum):
    """How a run ended (the report's ``outcome``)."""

    COMPLETED = "completed"  # every goal reached (windows and the deadline are judged per goal / in ``deadline``)
    STOPPED = "stopped"  # at rest, braked, with no plan to the remaining goals when the run ended
    TIMEOUT = "timeout"  # still moving at the run's time limit
    INFEASIBLE = "infeasible"  # no first plan (``reason``, ``message``): nothing moved
    ERROR = "error"  # something inside the run failed (``error``); the report holds what was collected until then


_PKG = f"{os.sep}chekhov_app{os.sep}"


def _where(f: traceback.FrameSummary) -> str:
    path = f"chekhov_app/{f.filename.split(_PKG, 1)[1]}" if _PKG in f.filename else f.filename
    return f"{path}:{f.lineno}"


def error_line(err: BaseException) -> str:
    """One line naming what failed: exception type, the innermost frame of this package, and the message."""
    frames = traceback.extract_tb(err.__traceback__)
    ours = [f for f in frames if _PKG in f.filename] or frames
    where = f" in {ours[-1].name} ({_where(ours[-1])})" if ours else ""
    msg = " ".join(str(err).split()) or "no message"
    return f"{type(err).__name__}{where}: {msg}"


def _trace_lines(err: BaseException, n: int = 8) -> list[str]:
    return [f"{_where(f)} in {f.name}" for f in traceback.extract_tb(err.__traceback__)[-n:]]


def run(scene: Scene, spec: RunSpec = RunSpec(), *, workbench: Workbench | None = None,
        progress: bool = False) -> tuple[dict[str, Any], Executive | None]:
    """Run headless; returns (report dict, executive) — the executive's log holds the traces for plots.

    A run always ends with its report: an unknown scenario or task raises ``PlanningError(bad_input)`` before
    anything runs, but whatever fails after that (planning, physics, the executive) ends the run with
    ``outcome = "error"`` and a one-line ``error``, keeping everything collected so far.
    """
    scenario, task = _pick(scene, spec)
    head = {"scene": scene.name, "task": task.name, "scenario": scenario.name if scenario else None,
            "seed": spec.seed}
    state = _RunState()
    try:
        return _run(scene, spec, scenario, task, head, state, workbench, progress)
    except Exception as err:  # noqa: BLE001 - the report is the one place a failure inside a run is told
        if state.bar is not None:
            state.bar.close()
        report = _error_report(head, task, state, err)
        return report, state.ex


@dataclass
class _RunState:
    """What a run has built so far, for the error report of a run that fails part-way."""

    wb: Workbench | None = None
    plant: MujocoPlant | None = None
    session: Session | None = None
    t_wall: float | None = None
    t_cpu: float | None = None
    cpu_s: float | None = None
    bar: tqdm[Any] | None = None  # the progress bar, closed by the error report when the run fails

    @property
    def ex(self) -> Executive | None:
        return None if self.session is None else self.session.ex


def _run(scene: Scene, spec: RunSpec, scenario: Scenario | None, task: Task, head: dict[str, Any], state: _RunState,
         workbench: Workbench | None, progress: bool) -> tuple[dict[str, Any], Executive | None]:
    from ..sim.plant import Plant as MujocoPlant
    from ..workbench import Workbench

    disturbances = sorted(scenario.disturbances if scenario else (), key=lambda d: d.at_s)
    wb = state.wb = workbench or Workbench(scene)
    # what acts from the first instant is built into the plant; every added box needs a slot of its own
    model_error = next((d for d in disturbances if isinstance(d, ModelError) and d.at_s == 0.0), None)
    noise = next((d for d in disturbances if isinstance(d, Noise) and d.at_s == 0.0), None)
    adds = sum(isinstance(d, ObstacleAdd) for d in disturbances)
    session = state.session = Session.mujoco(
        wb, wb.nodes[wb.node_names[task.start]], seed=spec.seed, spare_slots=adds,
        model_error=tuple(model_error.mass_scale) if model_error else None, noise_rad=noise.q_std_rad if noise else 0.0,
        trace_every=spec.trace_every, shortcut=None if spec.shortcut else 0)
    plant = session.plant
    assert isinstance(plant, MujocoPlant), "runner: Session.mujoco made another plant"  # _at_rest reads MuJoCo's
    state.plant = plant
    head["roadmap"] = {"nodes": int(len(wb.nodes)), "edges": int(len(wb.edges))}
    t_plan = time.perf_counter()
    try:
        ex = session.start_task(task)
    except PlanningError as err:
        report = {**head, "outcome": Outcome.INFEASIBLE, "reason": err.reason, "message": str(err),
                  "goals": [{"name": g.pose, "reached": False, "arrival_s": None, "window": list(g.window) if g.window else None,
                             "met": False} for g in task.goals],
                  "deadline": _deadline(task, None),
                  "escalations": {"absorb": 0, "reschedule": 0, "replan": 0, "stop": 0, "events": []},
                  "contacts": [], "min_clearance_m": None, "max_tracking_error_rad": 0.0, "torque_saturation_s": 0.0,
                  "replan_latency_s": {"count": 0, "mean": None, "max": None}, "real_time_factor": None,
                  "sim_s": 0.0, "wall_s": time.perf_counter() - t_plan}
        return report, None
    t_wall = state.t_wall = time.perf_counter()  # the real-time factor counts simulation + control, not the first plan
    t_cpu = state.t_cpu = time.process_time()
    head["initial_plan_s"] = t_wall - t_plan
    assert ex.plan is not None, "runner: start_task returned without a plan"  # it adopts one or raises
    plan_end = ex.plan.end_s
    limit = spec.max_sim_s if spec.max_sim_s is not None else plan_end + TIMEOUT_PAD_S + sum(
        getattr(d, "duration_s", 0.0) or 0.0 for d in disturbances)
    # A replan late in the run (after a stop, say) moves the end: the run follows its newest plan, up to a cap.
    hard_limit = limit + MAX_EXTENSION_S if spec.max_sim_s is None else limit
    seen_plan: Plan = ex.plan
    pending = list(disturbances)
    bar = None
    bar_total = round(plan_end, 1)
    if progress:
        from tqdm import tqdm

        bar = state.bar = tqdm(total=bar_total, desc="sim", unit="s")
    last_bar = 0.0
    settle_until = math.inf
    next_at = pending[0].at_s if pending else math.inf
    quiet_from = 0.0  # when the last scripted disturbance has finished acting
    stopped_from = None  # since when the executive has been stopped
    step = session.step
    while True:  # one control cycle per pass; kept lean, it runs 1000 times per simulated second
        now = plant.t
        if now >= limit:
            break
        if now + 1e-9 >= next_at:
            while pending and pending[0].at_s <= now + 1e-9:
                d = pending.pop(0)
                session.handle(d)
                quiet_from = max(quiet_from, now + (getattr(d, "duration_s", 0.0) or 0.0))
                if ex.done:  # disturbed after arriving: the arm holds its last goal; see it back at rest
                    settle_until = max(settle_until if math.isfinite(settle_until) else 0.0,
                                       now + (getattr(d, "duration_s", 0.0) or 0.0) + DISTURBED_SETTLE_S)
            next_at = pending[0].at_s if pending else math.inf
        step()
        if ex.plan is not seen_plan and ex.plan is not None:  # (never None again after start_task)
            seen_plan = ex.plan
            limit = min(max(limit, seen_plan.end_s + TIMEOUT_PAD_S), hard_limit)
        t = plant.t
        if settle_until == math.inf:
            if ex.done:
                settle_until = t + SETTLE_S
            elif ex.stopped:
                # Stopped with the script played out: nothing will change the world any more, so after
                # STOPPED_WAIT_S of failed retries at rest the run ends (the report says "stopped").
                stopped_from = t if stopped_from is None else stopped_from
                if (t >= max(stopped_from, quiet_from) + STOPPED_WAIT_S and not pending and not session.moving
                        and _at_rest(plant)):
                    break
            else:
                stopped_from = None
        elif t >= settle_until and not pending and not session.moving and _at_rest(plant):
            break
        if bar is not None and t - last_bar >= 0.1:
            bar.update(round(min(t, bar_total) - last_bar, 1))
            last_bar = min(t, bar_total)
    if bar:
        bar.close()
        state.bar = None
    wall = time.perf_counter() - t_wall
    state.cpu_s = time.process_time() - t_cpu
    log = ex.log
    log.wall_s, log.sim_s = wall, plant.t
    if not ex.done:
        log.outcome = Outcome.STOPPED if ex.stopped else Outcome.TIMEOUT
    return {**head, "outcome": Outcome(log.outcome), **_log_fields(ex, wb, plant, task, wall, state.cpu_s)}, ex


def _at_rest(plant: MujocoPlant) -> bool:
    return float(np.abs(plant.mj_data.qvel[: plant.qd.size]).max()) <= AT_REST_RAD_S


def _log_fields(ex: Executive, wb: Workbench, plant: MujocoPlant, task: Task, wall: float, cpu: float | None = None) -> dict[str, Any]:
    """The report's body from the executive's log and the plant's final state. ``cpu``: this process's CPU time
    over the same span as ``wall`` (on a shared machine the wall-clock factor also measures the neighbours)."""
    log = ex.log
    replans = [e.latency_s for e in log.escalations if e.level == "replan"]
    return {
        "goals": [g.to_dict() for g in log.goals],
        "deadline": _deadline(task, ex),
        "escalations": {**log.counts(), "events": [e.to_dict() for e in log.escalations]},
        "plan_sources": log.plan_sources(),
        "contacts": log.contacts[:100], "contact_count": log.contact_count,
        "contact_episodes": log.contact_episodes,
        "min_clearance_m": None if math.isinf(log.min_clearance_m) else log.min_clearance_m,
        "max_tracking_error_rad": log.max_tracking_error_rad,
        "torque_saturation_s": log.saturated_cycles * plant.dt_s, "last_saturated_s": log.last_saturated_s,
        "last_contact_s": log.last_contact_s,
        "final_state": {"q_rad": plant.q.tolist(), "max_speed_rad_s": float(np.abs(plant.qd).max()),
                        "inside_limits": wb.robot.limits.within_position(plant.q, tol=1e-3)},
        "replan_latency_s": {"count": len(replans), "mean": float(np.mean(replans)) if replans else None,
                             "max": float(np.max(replans)) if replans else None},
        "real_time_factor": plant.t / wall if wall > 0 else None,
        "cpu_real_time_factor": plant.t / cpu if cpu else None,
        "sim_s": plant.t, "wall_s": wall, "cpu_s": cpu, "events": log.events, "plans": log.plans,
    }


def _deadline(task: Task, ex: Executive | None) -> dict[str, Any] | None:
    """The task's duration window against when its last goal was reached (None: the task has none)."""
    if task.duration is None:
        return None
    d = task.duration
    window = [0.0, float(d)] if isinstance(d, (int, float)) else [float(d[0]), float(d[1])]
    goals = ex.log.goals if ex is not None else []
    total = goals[-1].arrival_s if goals and all(g.reached for g in goals) else None
    met = total is not None and window[0] - 1e-3 <= total <= window[1] + 1e-3
    return {"window_s": window, "total_s": total, "met": met,
            "missed_at_s": ex.log.deadline_missed_s if ex is not None else None}


def _error_report(head: dict[str, Any], task: Task, state: _RunState, err: Exception) -> dict[str, Any]:
    """The report of a run that failed inside: what failed, in one line, and whatever was collected."""
    report: dict[str, Any] = {**head, "outcome": Outcome.ERROR, "error": error_line(err),
                              "error_trace": _trace_lines(err),
                              # the scene's own content was at fault (a pose that cannot compile, say), not the code
                              "bad_input": isinstance(err, (SceneError, CompileError))}
    ex, plant = state.ex, state.plant
    if ex is not None and plant is not None and state.wb is not None:
        wall = time.perf_counter() - state.t_wall if state.t_wall is not None else 0.0
        cpu = time.process_time() - state.t_cpu if state.t_cpu is not None else None
        try:
            report.update(_log_fields(ex, state.wb, plant, task, wall, cpu))
        except Exception as inner:  # noqa: BLE001 - the log itself is broken: say so, keep the first error
            report["report_error"] = error_line(inner)
    report.setdefault("goals", [{"name": g.pose, "reached": False, "arrival_s": None,
                                 "window": list(g.window) if g.window else None, "met": False} for g in task.goals])
    report.setdefault("escalations", {"absorb": 0, "reschedule": 0, "replan": 0, "stop": 0, "events": []})
    report.setdefault("contact_count", 0)
    report.setdefault("real_time_factor", None)
    return report


def write_report(report: dict[str, Any], path: Path) -> None:
    """Atomic JSON write (temp file in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(report, f, indent=1, default=_json_default)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(type(o).__name__)


def plot_run(ex: Executive, report: dict[str, Any], out_dir: Path) -> list[Path]:
    """Joint trajectories against the tube references, and scheduled vs actual arrivals (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = ex.log
    t = np.array(log.trace_t)
    q = np.array(log.trace_q)
    r = np.array(log.trace_ref)
    files = []
    fig, axes = plt.subplots(7, 1, figsize=(9, 12), sharex=True)
    thr = 0.02
    for j, ax in enumerate(axes):
        if len(t):
            ax.fill_between(t, r[:, j] - thr, r[:, j] + thr, color="#c6dbef", label="tube (re-seed band)")
            ax.plot(t, r[:, j], color="#3182bd", lw=1, label="reference")
            ax.plot(t, q[:, j], color="#e6550d", lw=1, label="measured")
        ax.set_ylabel(f"q{j + 1} [rad]")
        for e in log.escalations:
            ax.axvline(e.t_s, color={"absorb": "g", "reschedule": "orange", "replan": "r"}.get(e.level, "k"), lw=0.6, alpha=0.6)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{report['scene']} / {report['scenario'] or report['task']}: joints vs tube")
    fig.tight_layout()
    files.append(out_dir / "joints.png")
    fig.savefig(files[-1], dpi=100)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for k, p in enumerate(log.plans):
        ts = np.array(p["times_s"])
        ax.plot(ts, np.full(len(ts), k), "o-", ms=3, label=f"plan {k} @ {p['t_s']:.2f} s")
    for g in report["goals"]:
        if g["window"]:
            ax.axvspan(*g["window"], color="#bbbbbb", alpha=0.3)
        if g["arrival_s"] is not None:
            ax.axvline(g["arrival_s"], color="g" if g["met"] else "r", lw=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("plan #")
    ax.set_title("scheduled events per plan; goal windows (grey) and actual arrivals (green met / red missed)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    files.append(out_dir / "schedule.png")
    fig.savefig(files[-1], dpi=100)
    plt.close(fig)
    return files

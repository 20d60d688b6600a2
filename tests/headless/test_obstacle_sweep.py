"""Obstacles added, moved and removed at every moment of the pick-and-place task, onto its route and onto the arm.

Issue 17: a cube added at 5.065 s crashed the run (the task's remaining duration window went negative after a
replan). The sweep pins the class: for each kind of obstacle change and each time on a grid over the whole task
(the last point after the last goal), the run must end with its report (no ``error``) and with the arm at rest
inside its joint limits (a stopped run must also say why: a stop escalation). Boxes dropped onto the arm are
collisions no planner can prevent: contacts are allowed, a run that does not end at rest is not. The default suite
(and so CI's plain ``python -m pytest``) runs a coarse grid: each kind once in every motion of the task and once after
it (32 runs); the dense grid (320 runs, 4-10 min) skips itself unless ``-m slow`` selects it, so CI does not run it.
"""

from dataclasses import replace

import numpy as np
import pytest

from chekhov_app.headless.runner import Outcome, RunSpec, run
from chekhov_app.scene import Box, ObstacleAdd, ObstacleMove, ObstacleRemove, Scenario, load_scene
from chekhov_app.workbench import Workbench

SCENE = "scenes/wam_table.toml"
TASK = "pick_and_place"
ROUTE_CUBE = Box("cube", (0.146, 0.146, 0.146), (0.499, -0.180, 1.094))  # the issue's repro: on the fixture->bin route
AT_REST_RAD_S = 0.05  # a tube's goal box admits +-0.05 rad/s
ARM_LINKS = ("link3", "link4", "link6", "tool")  # a box dropped over one of these, by turns


@pytest.fixture(scope="module")
def world():
    scene = load_scene(SCENE)
    wb = Workbench(scene)  # the shipped scene's own cache, as `chekhov run` uses it (one compile per CI run)
    clean = wb.checkpoint()
    nominal, ex = run(scene, RunSpec(scenario="nominal", trace_every=1), workbench=wb)
    assert nominal["outcome"] == "completed"
    trace_t, trace_q = np.array(ex.log.trace_t), np.array(ex.log.trace_q)
    return scene, wb, clean, nominal, (trace_t, trace_q)


def _arm_point(wb, trace, t: float, k: int) -> tuple[float, float, float]:
    """Where one of ARM_LINKS is at time t of the nominal run (held at the end once the arm is at rest)."""
    ts, qs = trace
    q = qs[min(int(np.searchsorted(ts, t)), len(ts) - 1)]
    return tuple(float(x) for x in wb.robot.fk(q, ARM_LINKS[k % len(ARM_LINKS)])[:3, 3])


def _disturbances(kind: str, t: float, k: int, wb, trace, goal_tool) -> list:
    if kind == "add_route":
        return [ObstacleAdd(t, ROUTE_CUBE)]
    if kind == "add_on_arm":
        return [ObstacleAdd(t, Box("on_arm", (0.15, 0.15, 0.15), _arm_point(wb, trace, t, k)))]
    if kind == "move_route":  # the parcel jumps onto the fixture->bin route
        return [ObstacleMove(t, "parcel", (0.5, -0.2, 1.1))]
    if kind == "move_on_arm":
        return [ObstacleMove(t, "crate", _arm_point(wb, trace, t, k + 1))]
    if kind == "carry":  # carried across the route for 1 s
        return [ObstacleMove(t, "parcel", (0.5, -0.2, 1.1), duration_s=1.0)]
    if kind == "remove":
        return [ObstacleRemove(t, "crate")]
    if kind == "unblock":  # the crate sits on the bin goal from the start and is taken away at t
        return [ObstacleMove(0.0, "crate", goal_tool), ObstacleRemove(t, "crate")]
    if kind == "add_then_remove":  # the route cube appears at t and is gone 0.4 s later
        return [ObstacleAdd(t, ROUTE_CUBE), ObstacleRemove(t + 0.4, "cube")]
    raise AssertionError(kind)


KINDS = ("add_route", "add_on_arm", "move_route", "move_on_arm", "carry", "remove", "unblock", "add_then_remove")


def _sweep(world, cases):
    """``cases``: (kind, times) pairs; every run is judged, the failures listed together."""
    scene, wb, clean, nominal, trace = world
    goal_tool = tuple(float(x) for x in wb.robot.fk(wb.nodes[wb.node_names["above_bin"]])[:3, 3])
    bad, outcomes = [], {}
    for kind, times in cases:
        for k, t in enumerate(times):
            wb.rollback(clean)
            ds = _disturbances(kind, round(float(t), 3), k, wb, trace, goal_tool)
            sc = Scenario(f"{kind}-at-{t:.3f}", TASK, "", tuple(sorted(ds, key=lambda d: d.at_s)))
            r = run(replace(scene, scenarios=(sc,)), RunSpec(scenario=sc.name, trace_every=0), workbench=wb)[0]
            outcomes[str(r["outcome"])] = outcomes.get(str(r["outcome"]), 0) + 1
            fs = r.get("final_state") or {}
            why = []
            if r["outcome"] not in (Outcome.COMPLETED, Outcome.STOPPED):
                why.append(f"outcome {r['outcome']}: {r.get('error', '')}")
            if not fs.get("inside_limits", False):
                why.append("outside the joint limits")
            if fs.get("max_speed_rad_s", np.inf) > AT_REST_RAD_S:
                why.append(f"not at rest ({fs.get('max_speed_rad_s')} rad/s)")
            if r["outcome"] == Outcome.STOPPED and r["escalations"]["stop"] == 0:
                why.append("stopped without a stop escalation")
            if why:
                bad.append((sc.name, why))
    print(f"\n{sum(outcomes.values())} runs: {outcomes}")
    assert not bad, bad


def _grid(world, n: int) -> np.ndarray:
    """n times from the task start to 0.8 s after its last goal."""
    return np.round(np.linspace(0.0, world[3]["goals"][-1]["arrival_s"] + 0.8, n), 3)


def test_the_issue_repro_ends_with_a_report_and_the_arm_at_rest(world):
    """The exact case of issue 17: it raised ValueError (total_s [-0.065, 12.935]) from the reschedule."""
    _sweep(world, [("add_route", [5.065])])


def test_obstacle_changes_over_the_task_coarse(world):
    """Every kind once in each of the task's three motions and once after its last goal, staggered over a 6-point
    grid so that every point is used: of the shipped task's motions (goals at ~1.9, 4.6, 6.9 s), the grid puts 0 and
    1.5 s in the first, 3.1 s in the second, 4.6 and 6.2 s in the third (4.6 s: its start) and 7.7 s after it. The
    kinds at odd positions (among them both onto-the-arm kinds) take 1.5, 3.1, 6.2 s; the others 0, 3.1, 4.6 s."""
    g = _grid(world, 6)
    _sweep(world, [(kind, [g[i % 2], g[2], g[3 + i % 2], g[-1]]) for i, kind in enumerate(KINDS)])


@pytest.mark.slow
def test_obstacle_changes_over_the_task_dense(world, request):
    """Every kind at 40 moments (0.2 s apart), 320 runs: 4-10 min on 2 shared cores, so selected only by ``-m slow``."""
    if "slow" not in (request.config.getoption("markexpr") or ""):
        pytest.skip("dense sweep (320 runs, 4-10 min on 2 cores): run it with -m slow")
    g = _grid(world, 40)
    _sweep(world, [(kind, g) for kind in KINDS])

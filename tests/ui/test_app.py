"""UI logic in-process: the handlers the browser callbacks submit, on a real Workbench and viser server,
with the frame clock stepped by the test (``frame_loop=False``) so every run is deterministic."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from chekhov_app.scene import load_scene
from chekhov_app.ui import KinematicPreviewDriver, WorkbenchApp
from chekhov_app.ui.views import BLOCKED_EDGE, GHOST_BAD, GHOST_OK




def settle(app):
    assert app.wait_idle(20), "the UI worker did not finish"


def fly(app, seconds, dt=0.05):
    for _ in range(int(math.ceil(seconds / dt))):
        app.tick(dt)
        settle(app)


def fly_until(app, cond, max_s=40.0, dt=0.05):
    t = 0.0
    while not cond():
        assert t < max_s, "condition not reached in simulated time"
        app.tick(dt)
        settle(app)
        t += dt


def segment_midpoint(app, plan, j):
    """Tool position halfway along segment j of ``plan`` (where a box blocks that edge)."""
    t = 0.5 * (plan.schedule.times_s[j] + plan.schedule.times_s[j + 1])
    q = plan.at([t])[0][0]
    return app.wb.robot.fk(q)[:3, 3]


def plan_edges_free(app):
    w = app.wb.edge_weights()
    return all(e < 0 or math.isfinite(w[e]) for e in app.plan.edge_ids)


def test_page_draws_scene_roadmap_and_arm(ui, wb):
    scene = wb.scene
    assert set(ui.obstacles.static_handles) == {o.name for o in scene.static}
    assert set(ui.obstacles.gizmos) == {b.name for b in scene.movable}
    undirected = {tuple(sorted(e)) for e in wb.edges.tolist()}
    assert len(ui.roadmap.pairs) == len(undirected)
    assert ui.roadmap.segment_points().shape == (len(undirected), 2, 3)
    assert set(ui.roadmap.labels) == set(wb.node_names)
    # segments join the tool positions of their nodes
    xyz = wb.tool_positions()
    p = ui.roadmap.pairs[5]
    np.testing.assert_allclose(ui.roadmap.segment_points()[5], xyz[p], atol=1e-5)
    assert ui.status_text.startswith("ready: ")
    # the live arm is posed at the current configuration: its hand body sits at pinocchio's hand frame
    names = ui.arm.body_names
    pos, _ = ui.arm.body_poses(wb.home_q)
    np.testing.assert_allclose(pos[names.index("hand")], wb.robot.fk(wb.home_q, "hand")[:3, 3], atol=1e-9)


def test_run_task_flies_every_goal_on_schedule(ui, wb):
    ui.request_run("pick_and_place")
    settle(ui)
    assert ui.plan is not None and ui.task.phase == "approach"
    fly_until(ui, lambda: ui.task is None, max_s=40)
    goals = [g.pose for g in wb.scene.task("pick_and_place").goals]
    assert len(ui.metrics.arrivals) == len(goals)
    for _, scheduled, actual in ui.metrics.arrivals:
        assert actual == pytest.approx(scheduled, abs=0.06)  # one frame of 50 ms
    np.testing.assert_allclose(ui.sim.snapshot.q, wb.nodes[wb.node_names[goals[-1]]], atol=1e-9)
    assert any("done" in e for e in ui.events)


def test_dragging_a_box_onto_the_plan_replans_and_recolours(wb):
    # Roadmap paths, not shortcuts: a straight goto would have no segment 1 to block (as in test_executive_driver).
    ui = WorkbenchApp(wb, port=0, driver=KinematicPreviewDriver(wb, shortcut=0), frame_loop=False).start()
    try:
        _drag_onto_plan(ui, wb)
    finally:
        ui.stop()


def _drag_onto_plan(ui, wb):
    ui.request_pause(True)
    ui.request_goto("above_bin")
    settle(ui)
    plan0 = ui.plan
    assert plan0 is not None and len(plan0.nodes) >= 3
    before_path = ui.plan_view.tool_path.copy()
    ui.request_move("crate", segment_midpoint(ui, plan0, 1))
    settle(ui)
    rep = wb.last_report
    assert rep.seq >= 1 and rep.blocked.size > 0
    assert ui.status_text.startswith(rep.summary())
    # the edge being approached was blocked: a new plan that avoids every blocked edge, or a hold
    assert ui.plan is not plan0
    if ui.plan is not None:
        assert plan_edges_free(ui)
        # the preview's executive replans from where the arm is (paused: still at the start)
        np.testing.assert_allclose(ui.plan.waypoints[0], ui.driver.plant.q, atol=1e-9)
        assert ui.plan_view.tool_path.shape != before_path.shape or not np.allclose(ui.plan_view.tool_path, before_path)
    else:
        assert any("escalation" in e for e in ui.events)
    # recolouring: exactly the pairs with a blocked direction are red
    blocked = set(wb.blocked_edges().tolist())
    want = np.zeros(len(ui.roadmap.pairs), bool)
    for e in blocked:
        want[ui.roadmap.edge_pair[e]] = True
    np.testing.assert_array_equal(ui.roadmap.blocked_pairs, want)
    colors = ui.roadmap.segment_colors()
    assert (colors[want] == BLOCKED_EDGE).all() and (colors[~want] != BLOCKED_EDGE).any(axis=-1).all()
    assert ui.metrics.seq[-1] == rep.seq and ui.metrics.edges_changed[-1] == rep.edges_changed


def test_a_drag_burst_coalesces_to_the_newest_pose(ui, wb):
    gate = threading.Event()
    ui.worker.submit(gate.wait)
    start = np.array(wb.obstacles["crate"].position)
    targets = [start + np.array([0.0, -0.004 * k, 0.0]) for k in range(1, 101)]
    executed0, seq0 = ui.worker.executed, wb.last_report.seq
    for p in targets:
        ui.request_move("crate", p)
    gate.set()
    settle(ui)
    assert ui.worker.executed - executed0 <= 3  # the gate job, the newest move, maybe an idle restore
    np.testing.assert_allclose(wb.obstacles["crate"].position, targets[-1])
    assert wb.last_report.seq == seq0 + 1  # one obstacle event for the whole burst


def test_add_and_remove_box(ui, wb):
    n0 = len(wb.obstacles)
    ui.request_add_box(position=(0.5, 0.0, 1.2))
    settle(ui)
    (new,) = set(wb.obstacles) - {"crate", "parcel"}
    assert len(wb.obstacles) == n0 + 1 and new in ui.obstacles.gizmos
    assert new in ui.box_dd.options and wb.last_report.event == "add"
    ui.request_remove_box(new)
    settle(ui)
    assert new not in wb.obstacles and new not in ui.obstacles.gizmos and new not in ui.box_dd.options
    assert wb.last_report.event == "remove"
    ui.request_remove_box("nonexistent")
    settle(ui)
    assert "no movable box named 'nonexistent'" in ui.events[0]


def said(ui, text: str) -> None:
    """An authoring action's outcome is on the status line and first in the events list, word for word."""
    assert ui.status_text == text, ui.status_text
    assert ui.events[0].split(" ", 1)[1] == text, ui.events[0]


def test_tool_gizmo_ik_ghost_and_reasons(ui, wb):
    ui.request_authoring(True)
    settle(ui)
    assert ui.tool_gizmo.visible
    said(ui, "tool gizmo on at the arm's tool, where pose \"home\" is; drag it to where the new pose should go")
    assert ui.ik_md.content == 'reachable, but pose "home" is already here: drag the gizmo to a new spot'
    q_ready = wb.nodes[wb.node_names["ready"]]
    T = wb.robot.fk(q_ready)
    from chekhov_app.ui.app import _wxyz

    ui.request_ik(T[:3, 3], _wxyz(T[:3, :3]))
    settle(ui)
    assert ui._ik_ok and ui.ghost_ik._color == GHOST_OK
    assert ui.ik_md.content == 'reachable, but pose "ready" is already here: drag the gizmo to a new spot'
    np.testing.assert_allclose(wb.robot.fk(ui.ghost_ik.q)[:3, 3], T[:3, 3], atol=2e-3)
    ui.request_ik((1.4, 0.0, 1.2), (1.0, 0.0, 0.0, 0.0))  # inside the workspace, beyond the arm's reach
    settle(ui)
    assert not ui._ik_ok and ui.ghost_ik._color == GHOST_BAD
    assert ui.ik_md.content.startswith("**out of reach: the arm cannot reach the tool gizmo there** (")
    ui.request_ik((3.0, 3.0, 3.0), (1.0, 0.0, 0.0, 0.0))  # off the workspace: refused before IK
    settle(ui)
    assert not ui._ik_ok and ui.ik_md.content.startswith("**out of reach: the tool gizmo is outside the workspace**")
    ui.request_ik(*IN_THE_TABLE)
    settle(ui)
    assert not ui._ik_ok and ui.ik_md.content.startswith("**in collision: the arm would hit something there**")


#: A tool pose IK reaches only with the arm in the table top (every solution collides).
IN_THE_TABLE = ((0.45, 0.0, 0.70), (0.0, 1.0, 0.0, 0.0))


def test_author_rename_save_and_delete_a_pose(ui, wb):
    ui.request_authoring(True)
    settle(ui)
    from chekhov_app.ui.app import _wxyz

    T = wb.robot.fk(wb.nodes[wb.node_names["ready"]])
    T[:3, 3] += (0.0, 0.15, 0.0)
    ui.request_ik(T[:3, 3], _wxyz(T[:3, :3]))
    ui.request_add_pose("probe")
    settle(ui)
    assert "probe" in wb.node_names and "probe" in ui.roadmap.labels and "probe" in ui.goto_dd.options
    assert ui.status_text.startswith('added pose "probe" (') and "edges to the roadmap" in ui.status_text
    said(ui, ui.status_text)
    ui.request_rename_pose("probe", "probe2")
    settle(ui)
    assert "probe2" in wb.node_names and "probe" not in ui.roadmap.labels and "probe2" in ui.roadmap.labels
    said(ui, 'renamed pose "probe" to "probe2"')
    out = wb.scene.path.parent / "saved.toml"  # saves are confined to the loaded scene's folder
    ui.request_save(out)
    settle(ui)
    saved = load_scene(out, resolve=False)
    np.testing.assert_allclose(saved.pose_q("probe2"), ui._ik_q, atol=1e-12)
    assert str(out) in ui.save_md.content
    said(ui, "saved the scene to saved.toml")
    ui.request_delete_pose("probe2")
    settle(ui)
    assert "probe2" not in wb.node_names and "probe2" not in ui.roadmap.labels
    said(ui, 'deleted pose "probe2"')
    ui.request_delete_pose("ready")  # used by tasks: refused with their names, state unchanged
    settle(ui)
    assert "ready" in wb.node_names
    said(ui, 'error: cannot delete pose "ready": it is used by task "pick_and_place", task "pick_and_place_rush", '
             'task "tour"')


def test_adding_a_pose_needs_the_tool_gizmo(ui, wb):
    ui.request_add_pose("nowhere")
    settle(ui)
    assert "nowhere" not in wb.node_names
    said(ui, 'error: cannot add pose "nowhere": turn on the tool gizmo and drag it to where the pose should be')


def test_adding_a_pose_where_the_gizmo_starts_names_the_pose_already_there(ui, wb):
    """Issue 19, bug 2: the gizmo starts at the arm's tool, on pose "home". Adding a pose there used to show
    ``error: q_b: equals q_a; an edge needs two distinct configurations`` and that error stayed on the status line
    after a later save succeeded."""
    ui.request_authoring(True)
    nodes = len(wb.nodes)
    ui.request_add_pose("pose1")
    settle(ui)
    assert "q_b" not in ui.status_text and "q_b" not in ui.events[0]
    said(ui, 'error: cannot add pose "pose1": pose "home" is already here; drag the tool gizmo to a new spot first')
    assert len(wb.nodes) == nodes and "pose1" not in wb.node_names
    ui.request_save(wb.scene.path.parent / "after_refusal.toml")
    settle(ui)
    said(ui, "saved the scene to after_refusal.toml")  # its own outcome, not the earlier refusal


def test_every_refusal_says_why_in_user_words(ui, wb):
    from chekhov_app.ui.app import _wxyz

    ui.request_authoring(True)
    T = wb.robot.fk(wb.nodes[wb.node_names["ready"]])
    T[:3, 3] += (0.0, 0.15, 0.0)
    free = (T[:3, 3], _wxyz(T[:3, :3]))
    ui.request_ik(*free)
    settle(ui)
    ui.request_add_pose("ready")
    settle(ui)
    said(ui, 'error: cannot add pose "ready": that name is taken; pick another')
    ui.request_add_pose("two words")
    settle(ui)
    said(ui, "error: cannot add pose: \"two words\" is not a valid name (use 1-64 letters, digits, '_', '.', '-')")
    ui.request_ik((1.4, 0.0, 1.2), (1.0, 0.0, 0.0, 0.0))
    ui.request_add_pose("far")
    settle(ui)
    said(ui, 'error: cannot add pose "far": out of reach: the arm cannot reach the tool gizmo there; '
             "drag the gizmo back until the ghost is green")
    ui.request_ik(*IN_THE_TABLE)
    ui.request_add_pose("inside")
    settle(ui)
    said(ui, 'error: cannot add pose "inside": in collision: the arm would hit something there; '
             "drag the gizmo back until the ghost is green")
    ui.request_rename_pose("ready", "home")
    settle(ui)
    said(ui, 'error: cannot rename pose "ready" to "home": that name is taken; pick another')
    ui.request_rename_pose("ready", "a/b")
    settle(ui)
    said(ui, "error: cannot rename pose \"ready\": \"a/b\" is not a valid name (use 1-64 letters, digits, '_', '.', '-')")
    ui.request_rename_pose("nope", "x")
    settle(ui)
    said(ui, 'error: cannot rename: there is no pose "nope"')
    ui.request_delete_pose("nope")
    settle(ui)
    said(ui, 'error: cannot delete: there is no pose "nope"')
    assert {"far", "inside", "x", "a/b"}.isdisjoint(wb.node_names) and "ready" in wb.node_names


def test_an_internal_error_reaches_the_log_not_the_page(ui, capfd):
    def broken() -> str:
        raise ValueError("q_b: equals q_a; an edge needs two distinct configurations")

    ui._outcome("add pose", broken)
    said(ui, "error: could not add pose: internal error, see the server log")
    ui.worker.submit(broken)  # the same from any other job
    settle(ui)
    said(ui, "error: could not finish that request: internal error, see the server log")
    err = capfd.readouterr().err
    assert err.count("q_b: equals q_a") >= 2 and "Traceback" in err


def test_delay_withholds_the_next_dispatch_and_the_executive_reschedules(ui, wb):
    # The preview is the executive on a kinematic plant: a delay withholds the next dispatch by 0.5 s, and the
    # executive moves the remaining targets (the schedule the page shows is the rescheduled one, met on time).
    ui.request_run("pick_and_place")
    settle(ui)
    fly_until(ui, lambda: ui.task.phase == "task")
    first = dict(ui._scheduled)  # arrivals as first planned (task time, by goal)
    ui.request_delay(0.5)
    settle(ui)
    fly_until(ui, lambda: len(ui.metrics.arrivals) >= 2)
    # the dispatch after the segment being flown is withheld: the goal after that hold arrives late
    late = [a - first[i] for i, (_, _, a) in enumerate(ui.metrics.arrivals)]
    assert max(late) > 0.1 and max(late) <= 0.5 + 0.06  # later than first planned; slack may win some back
    _, scheduled, actual = ui.metrics.arrivals[late.index(max(late))]
    assert actual == pytest.approx(scheduled, abs=0.06)  # on the new schedule
    assert any("delay 0.5 s" in e for e in ui.events)
    assert any(e["event"] == "dispatch_withheld" for e in ui.driver.ex.log.events)


def test_push_is_forwarded_to_the_driver_and_listed(ui):
    ui.request_push(4, (0.0, 60.0, 0.0))
    settle(ui)
    assert "push: ignored by the kinematic preview" in ui.events[0]


def test_goal_change_replans_to_the_new_goal(ui, wb):
    ui.request_run("pick_and_place")
    settle(ui)
    fly_until(ui, lambda: ui.task.phase == "task")
    fly(ui, 0.3)
    ui.request_goal_change("left_drop")
    settle(ui)
    assert ui.task.goals[0] == "left_drop"
    first_goal_event = ui.plan.goal_events[0]
    assert ui.plan.nodes[first_goal_event] == wb.node_names["left_drop"]


def test_no_path_holds_then_recovers_when_the_box_leaves(ui, wb):
    ui.request_pause(True)
    ui.request_goto("above_bin")
    settle(ui)
    for box, pos in (("crate", wb.robot.fk(wb.nodes[wb.node_names["above_bin"]])[:3, 3]),):
        ui.request_move(box, pos)  # on the goal itself: every route is blocked
    settle(ui)
    assert ui.plan is None and "no plan" in ui.status_text
    assert any("escalation" in e and "blocked" in e for e in ui.events)
    ui.request_move("crate", (0.3, 0.45, 0.81))
    settle(ui)
    assert ui.plan is not None and plan_edges_free(ui)


def test_callbacks_from_many_threads_leave_a_consistent_state(ui, wb):
    rng = np.random.default_rng(1)
    moves = [(name, rng.uniform((0.2, -0.6, 0.8), (0.8, 0.6, 1.4))) for name in ("crate", "parcel") for _ in range(40)]

    def client(k):
        for i, (name, p) in enumerate(moves[k::4]):
            ui.request_move(name, p)
            if i % 10 == 0:
                ui.request_add_box(position=tuple(p))

    threads = [threading.Thread(target=client, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    settle(ui)
    assert set(wb.obstacles) == set(ui.obstacles.gizmos)
    np.testing.assert_array_equal(ui.roadmap.blocked_pairs,
                                  np.isin(np.arange(len(ui.roadmap.pairs)), ui.roadmap.edge_pair[wb.blocked_edges()]))
    assert not any(e.split(" ", 1)[1].startswith("error") for e in ui.events)
    deadline = time.monotonic() + 5.0  # the idle hook restores once the obstacles were still for a moment
    while wb.graph.pending and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not wb.graph.pending


def test_going_to_the_pose_the_arm_rests_at_finishes_at_once(ui, wb):
    ui.request_goto("home")  # the arm starts at home
    settle(ui)
    assert ui.task is None and any("done" in e for e in ui.events)


def test_loop_restarts_the_task_after_its_last_goal(ui, wb):
    ui.set_loop(True)
    ui.request_run("pick_and_place")
    settle(ui)
    n_goals = len(wb.scene.task("pick_and_place").goals)
    fly_until(ui, lambda: ui.task is not None and ui.task.loops >= 1 and ui.task.phase == "task", max_s=60)
    assert len(ui.metrics.arrivals) == n_goals and ui.plan is not None


def test_free_edges_can_be_hidden_while_blocked_ones_stay_drawn(ui, wb):
    ui.request_move("crate", wb.robot.fk(wb.nodes[wb.node_names["above_bin"]])[:3, 3])
    ui.worker.submit(lambda: ui.roadmap.set_show_free(False))
    settle(ui)
    rm = ui.roadmap
    pts = rm.segment_points()
    length = np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1)
    assert rm.blocked_pairs.any() and (length[~rm.blocked_pairs] == 0).all()
    np.testing.assert_allclose(pts[rm.blocked_pairs], rm.tool_xyz[rm.pairs[rm.blocked_pairs]], atol=1e-5)
    ui.request_move("crate", (0.3, 0.45, 0.81))  # recolouring keeps the free ones collapsed
    settle(ui)
    length = np.linalg.norm(rm.segment_points()[:, 1] - rm.segment_points()[:, 0], axis=1)
    assert (length[~rm.blocked_pairs] == 0).all()

"""The executive's Mode machine: the allowed transitions are the table's and nothing else, and real runs walk the
ones the table says (delay -> hold -> flying, a blocked later goal -> partial -> stopped, a box on the arm after the
task -> yielded), on the preview's kinematic plant under the real executive."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from chekhov_app.executive.modes import TRANSITIONS, Mode, ModeError
from chekhov_app.executive.session import Session
from chekhov_app.scene import Box, Delay, load_scene
from chekhov_app.workbench import Workbench


def test_every_pair_outside_the_table_is_refused_naming_both():
    for a, b in itertools.product(Mode, Mode):
        if b in TRANSITIONS[a]:
            assert a.to(b) is b
        else:
            with pytest.raises(ModeError, match=f"no transition {a.value} -> {b.value}"):
                a.to(b)


def test_the_flags_follow_the_modes():
    assert {m for m in Mode if m.flying} == {Mode.FLYING, Mode.PARTIAL, Mode.RETREATING}
    assert {m for m in Mode if m.stopped} == {Mode.STOPPED, Mode.YIELDED}
    assert {m for m in Mode if m.done} == {Mode.DONE, Mode.YIELDED}
    assert TRANSITIONS[Mode.YIELDED] == frozenset() and TRANSITIONS[Mode.DONE] == {Mode.YIELDED}


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    scene = load_scene("scenes/wam_table.toml")
    wb = Workbench(scene, cache_dir=tmp_path_factory.mktemp("cache"))
    return wb, wb.checkpoint()


def _session(world, start="ready") -> Session:
    wb, clean = world
    wb.rollback(clean)
    return Session.kinematic(wb, wb.nodes[wb.node_names[start]], trace_every=0)


def _modes(s: Session, seconds: float) -> list[Mode]:
    seen = [s.mode]
    for _ in range(int(seconds / s.plant.dt_s)):
        s.step()
        if s.mode is not seen[-1]:
            seen.append(s.mode)
    return seen


def test_a_delay_holds_the_dispatch_then_flies_on_to_done(world):
    s = _session(world)
    s.start(["above_fixture", "above_bin"], goal_names=["above_fixture", "above_bin"])
    s.handle(Delay(at_s=0.0, duration_s=0.5))
    assert _modes(s, 15.0) == [Mode.FLYING, Mode.HOLD, Mode.FLYING, Mode.DONE]


def test_a_blocked_later_goal_flies_the_reachable_head_then_waits_stopped(world):
    s = _session(world)
    wb = s.wb
    tool = wb.robot.fk(wb.nodes[wb.node_names["handover"]])[:3, 3]
    s.start(["above_bin", "handover"], goal_names=["above_bin", "handover"])
    s.world_changed(wb.move_obstacle("crate", tuple(float(x) for x in tool)))  # buries the second goal
    assert s.mode is Mode.PARTIAL
    seen = _modes(s, 10.0)
    assert seen[:2] == [Mode.PARTIAL, Mode.STOPPED] and s.stopped and not s.done
    assert s.ex.log.goals[0].reached and not s.ex.log.goals[1].reached and s.plan is None


def test_a_box_put_onto_the_arm_after_the_task_yields(world):
    s = _session(world)
    s.start(["above_bin"], goal_names=["above_bin"])
    assert _modes(s, 10.0)[-1] is Mode.DONE
    elbow = s.wb.robot.fk(s.q, "link4")[:3, 3]
    s.world_changed(s.wb.add_obstacle(Box("onto_arm", (0.15, 0.15, 0.15), tuple(float(x) for x in elbow))))
    assert s.mode is Mode.YIELDED and s.done and s.stopped
    assert np.isfinite(s.q).all()

"""Every member a layer protocol names exists on the classes that stand for it (mypy checks the signatures, in
``protocols._implementations``; this runs on every test run). A member renamed on one side fails here."""

from __future__ import annotations

import typing
from pathlib import Path

import pytest

from chekhov_app import protocols as P
from chekhov_app.robot import load_robot
from chekhov_app.roadmap.executor import SerialExecutor
from chekhov_app.scene import load_scene
from chekhov_app.sim.kinematic import KinematicPlant
from chekhov_app.sim.plant import Plant as MujocoPlant
from chekhov_app.workbench import Workbench

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "wam_table.toml"


def _members(proto: type) -> set[str]:
    """The public names a protocol (and the protocols it extends) declares."""
    names: set[str] = set()
    for klass in proto.__mro__:
        if klass in (object, typing.Protocol, typing.Generic):
            continue
        names |= {n for n in vars(klass) if not n.startswith("_")}
    return names


def test_protocols_declare_what_they_promise():
    assert _members(P.PlanningWorld) == _members(P.WorldView) | _members(P.Planner)
    assert {"plan", "plan_route", "is_valid_batch", "segment_clear"} <= _members(P.PlanningWorld)
    assert {"t", "q", "step", "freeze", "add_obstacle"} <= _members(P.Plant) and "push" not in _members(P.Plant)


@pytest.mark.parametrize("proto, impl", [(P.PlanningWorld, Workbench), (P.Executor, SerialExecutor)])
def test_classes_have_every_member(proto, impl):
    assert sorted(n for n in _members(proto) if not hasattr(impl, n)) == []


def test_plants_have_every_member():
    scene = load_scene(SCENE)
    robot = load_robot(scene)
    for plant in (MujocoPlant(robot, scene), KinematicPlant(robot, scene)):
        assert sorted(n for n in _members(P.Plant) if not hasattr(plant, n)) == [], type(plant).__name__

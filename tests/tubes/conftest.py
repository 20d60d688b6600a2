"""Shared fixtures: WAM limits, random edges, and a real pinocchio 7-DOF arm for inverse dynamics."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from chekhov_app.robot.limits import Limits
from chekhov_app.tubes.measure import random_edges


@pytest.fixture(scope="session")
def limits() -> Limits:
    return Limits()


@pytest.fixture(scope="session")
def edges(limits):
    """12 random edges (q_a, q_b) with lengths ≈ 0.05–3 rad, inside the joint limits."""
    return random_edges(limits, 12, np.random.default_rng(7))


def seven_dof_arm(gravity: bool = True) -> pin.Model:
    """A WAM-like 7R chain (alternating z / y axes, 0.3 m links, 4 → 0.5 kg) built in code."""
    model = pin.Model()
    parent = 0
    joints = (pin.JointModelRZ, pin.JointModelRY) * 4
    masses = (4.0, 3.0, 2.5, 2.0, 1.0, 0.8, 0.5)
    for i in range(7):
        placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.3 if i else 0.0]))
        parent = model.addJoint(parent, joints[i](), placement, f"j{i + 1}")
        inertia = pin.Inertia.FromCylinder(masses[i], 0.04, 0.3)
        model.appendBodyToJoint(parent, pin.Inertia(masses[i], np.array([0.0, 0.0, 0.15]), inertia.inertia),
                                pin.SE3.Identity())
    if not gravity:
        model.gravity.linear[:] = 0.0
    return model


class Rnea:
    """tau = rnea(q, v, a) on a pinocchio model; picklable (rebuilds the model from its flag)."""

    def __init__(self, gravity: bool = True):
        self.gravity = gravity
        self._model = seven_dof_arm(gravity)
        self._data = self._model.createData()

    def __call__(self, q, v, a):
        return pin.rnea(self._model, self._data, q, v, a)

    def __getstate__(self):
        return {"gravity": self.gravity}

    def __setstate__(self, state):
        self.__init__(state["gravity"])


@pytest.fixture(scope="session")
def rnea_gravity() -> Rnea:
    return Rnea(True)


@pytest.fixture(scope="session")
def rnea_no_gravity() -> Rnea:
    return Rnea(False)

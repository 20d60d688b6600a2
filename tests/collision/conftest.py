"""Shared by the collision tests: MuJoCo's contact detection as the judge of a checker's world."""

from __future__ import annotations

import mujoco
import pytest

from chekhov_app.sim.world import build_world_spec


def _mujoco_judge(robot, checker, static, movable, margin_m):
    """q -> valid per MuJoCo's contacts on the world the checker checks (same MJCF, obstacles, margins, pairs)."""
    spec = build_world_spec(robot, static, movable, margin_m=margin_m)
    for a, b in checker.self_pairs:
        spec.add_pair(geomname1=a, geomname2=b, margin=checker.self_margin_m)
    model = spec.compile()
    data = mujoco.MjData(model)
    base_geoms = {model.geom(n).id for n in ("wam_base_plate", "wam_base_housing")}
    static_geoms = {model.geom(f"obstacle_{o.name}").id for o in static} | {model.geom("floor").id}
    qadr = [model.jnt_qposadr[model.joint(f"j{i}").id] for i in range(1, 8)]

    def judge(q) -> bool:
        data.qpos[qadr] = q
        mujoco.mj_forward(model, data)
        for c in data.contact[: data.ncon]:
            g = {int(c.geom1), int(c.geom2)}
            if g & base_geoms and g & static_geoms:
                continue  # the fixed base sits on the scene; the checker does not test it against static geometry
            if c.dist < c.includemargin + 1e-12 or c.dist < c.margin:
                return False
        return True

    return judge


@pytest.fixture(scope="session")
def mujoco_judge():
    """Factory: ``mujoco_judge(robot, checker, static, movable, margin_m)`` -> judge(q) -> bool."""
    return _mujoco_judge

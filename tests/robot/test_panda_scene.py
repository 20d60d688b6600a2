"""scenes/panda_table.toml: it loads, round-trips, every pose is in limits and collision-free, and every ordered
pose pair has a roadmap path whose every checked configuration MuJoCo finds contact-free.

The judge is independent of chekhov_app.collision: MuJoCo's own signed distances (mj_geomDistance) between the
arm's geoms and the scene's obstacles, on the robot's MJCF with the obstacles added.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import mujoco
import numpy as np
import pytest

from chekhov_app.robot import load_robot
from chekhov_app.scene import Box, load_scene, scene_from_toml, scene_to_toml

from .conftest import requires_robots

pytestmark = requires_robots

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "panda_table.toml"


class MujocoJudge:
    def __init__(self, robot, scene):
        spec = robot.mjspec()
        for o in (*scene.static, *scene.movable):
            assert isinstance(o, Box)
            spec.worldbody.add_geom(name=f"obstacle:{o.name}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                    size=[s / 2 for s in o.size], pos=list(o.position), quat=list(o.wxyz),
                                    contype=2, conaffinity=1)
        self.m = spec.compile()
        self.d = mujoco.MjData(self.m)
        m = self.m
        moving = set(robot.link_bodies[1:]) | set(robot.hand_bodies)
        self.arm = [g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name in moving]
        self.obstacles = [g for g in range(m.ngeom) if m.geom(g).name.startswith("obstacle:")]
        assert len(self.arm) >= 9 and len(self.obstacles) == len(scene.static) + len(scene.movable)

    def clearance(self, q) -> float:
        self.d.qpos[:] = q
        mujoco.mj_kinematics(self.m, self.d)
        return min(mujoco.mj_geomDistance(self.m, self.d, g, o, 1.0, None)
                   for g in self.arm for o in self.obstacles)


@pytest.fixture(scope="module")
def shipped(capsule_cache):
    scene = load_scene(SCENE)
    robot = load_robot(scene, capsule_cache=capsule_cache)
    return scene, robot


def test_names_the_panda_and_round_trips(shipped):
    scene, robot = shipped
    assert scene.robot.model == "panda" and robot.name == "panda"
    text = scene_to_toml(scene)
    assert 'model = "panda"' in text
    assert scene_from_toml(text, base_dir=SCENE.parent) == scene
    assert scene.robot.limits == robot.limits == robot.description.limits


def test_every_pose_is_in_limits_and_collision_free(shipped):
    scene, robot = shipped
    judge = MujocoJudge(robot, scene)
    checker = robot.checker(scene)
    for p in scene.poses:
        q = scene.pose_q(p.name)
        assert robot.limits.within_position(q), p.name
        assert checker.is_valid(q), p.name
        assert judge.clearance(q) >= scene.roadmap.margin_m - 1e-6, p.name
        if p.is_tool_pose:
            np.testing.assert_allclose(robot.fk(q)[:3, 3], p.tool_position, atol=2e-4)


def test_every_ordered_pose_pair_plans_contact_free(shipped, tmp_path_factory):
    """Every pose pair has a roadmap path (Dijkstra over the compiled graph less the edges the movable crate
    blocks); every configuration the compiler checked along its edges is contact-free in MuJoCo, with the
    roadmap's margin, against the static scene and the crate."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    from chekhov_app.roadmap import Roadmap

    scene, robot = shipped
    rm, _ = Roadmap.load_or_compile(scene, robot, cache_dir=tmp_path_factory.mktemp("roadmap"))
    assert rm.stats["unconnected_poses"] == []
    n = len(rm.nodes)
    blocked = np.concatenate([rm.blocked_by(box, robot) for box in scene.movable])
    assert 0 < len(blocked) < len(rm.edges)  # the crate matters, and leaves a roadmap
    keep = np.setdiff1d(np.arange(len(rm.edges)), blocked)
    graph = coo_matrix((rm.weights[keep], (rm.edges[keep, 0], rm.edges[keep, 1])), shape=(n, n)).tocsr()
    ids = list(rm.node_names.values())
    _, pred = dijkstra(graph, directed=True, indices=ids, return_predecessors=True)
    pair_of = {(int(a), int(b)): int(rm.edge_pair[e]) for e, (a, b) in enumerate(rm.edges)}
    judge = MujocoJudge(robot, scene)
    seen: set[int] = set()
    for (i, a), (j, b) in itertools.permutations(enumerate(ids), 2):
        path = [b]
        while path[-1] != a:
            path.append(int(pred[i, path[-1]]))
            assert path[-1] >= 0, f"no roadmap path {a} -> {b}"
        for u, v in zip(path[1:], path[:-1]):
            seen.add(pair_of[(u, v)])
    worst = min(judge.clearance(q) for p in sorted(seen) for q in rm.pair_samples(p))
    assert worst >= rm.margin_m - 1e-6, worst

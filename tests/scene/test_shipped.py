"""The shipped scenes: they load, round-trip, and every pose is reachable, in limits and collision-free.

Collision-freeness is judged by an oracle independent of chekhov_app.collision: MuJoCo's own signed
geom distances (mj_geomDistance) on the robot's MJCF with the scene's obstacles added. Connectivity is judged
on the compiled roadmap (the scene's own cache, so a checkout compiles each scene once) by scipy's Dijkstra.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from chekhov_app.cli import DEFAULT_SCENE
from chekhov_app.robot import POSITION_TOLERANCE_M, ROTATION_TOLERANCE_RAD, load_robot
from chekhov_app.scene import Box, Cylinder, ObstacleAdd, ObstacleMove, Sphere, load_scene, save_scene, scene_to_toml

REPO = Path(__file__).resolve().parents[2]
# the WAM's scenes; scenes/panda_*.toml need the robots extra and are checked in tests/robot/test_panda_scene.py
SHIPPED = sorted((REPO / "scenes").glob("wam_*.toml"))
LINK_OF_BODY = {"wam_base": 0, **{f"link{i}": i for i in range(1, 8)}, "hand": 7}


class MujocoOracle:
    """Signed distances between the arm's geoms and the scene's obstacles, straight from MuJoCo."""

    def __init__(self, robot, scene):
        spec = robot.mjspec()
        for o in (*scene.static, *scene.movable):
            kw = dict(name=f"obstacle:{o.name}", pos=list(o.position), quat=list(o.wxyz), contype=2, conaffinity=1)
            if isinstance(o, Box):
                spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[s / 2 for s in o.size], **kw)
            elif isinstance(o, Sphere):
                spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[o.radius, 0, 0], **kw)
            elif isinstance(o, Cylinder):
                spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[o.radius, o.length / 2, 0], **kw)
            else:
                raise AssertionError(f"the oracle does not handle {o.type} obstacles")
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.obstacles = [g for g in range(m.ngeom) if m.geom(g).name.startswith("obstacle:")]
        self.arm = {g: LINK_OF_BODY[m.body(m.geom_bodyid[g]).name] for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name in LINK_OF_BODY}
        assert set(self.arm.values()) == set(range(8)), "every link should carry collision geometry"

    def _distance(self, g1: int, g2: int) -> float:
        return mujoco.mj_geomDistance(self.model, self.data, g1, g2, 1.0, None)

    def distances(self, q) -> tuple[float, str, float, str, int]:
        """(arm-obstacle min, its pair, self min over links >= 2 apart, its pair, MuJoCo arm contacts)."""
        m, d = self.model, self.data
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        env = min(((self._distance(g, o), f"{m.geom(g).name}/{m.geom(o).name}") for g, link in self.arm.items() if link > 0 for o in self.obstacles))
        pairs = [(g1, g2) for g1, l1 in self.arm.items() for g2, l2 in self.arm.items() if g1 < g2 and abs(l1 - l2) >= 2]
        own = min((self._distance(a, b), f"{m.geom(a).name}/{m.geom(b).name}") for a, b in pairs)
        contacts = sum(1 for c in d.contact[: d.ncon] if self.arm.get(c.geom1, 0) > 0 or self.arm.get(c.geom2, 0) > 0)
        return env[0], env[1], own[0], own[1], contacts


@pytest.fixture(scope="module", params=SHIPPED, ids=[p.name for p in SHIPPED])
def shipped(request):
    scene = load_scene(request.param)
    robot = load_robot(scene)
    return scene, robot, MujocoOracle(robot, scene)


def test_the_default_scene_is_shipped():
    assert DEFAULT_SCENE == REPO / "scenes" / "wam_table.toml"
    assert {p.name for p in SHIPPED} >= {"wam_table.toml", "wam_shelf.toml"}


def test_shipped_scene_round_trips(shipped, tmp_path):
    scene, _, _ = shipped
    out = save_scene(scene, tmp_path / scene.path.name)
    again = load_scene(out.path, resolve=False)
    assert again == scene
    assert scene_to_toml(again) == out.path.read_text()


def test_every_pose_is_reachable_within_limits(shipped):
    scene, robot, _ = shipped
    assert scene.is_resolved
    for pose in scene.poses:
        q = scene.pose_q(pose.name)
        assert robot.limits.within_position(q), pose.name
        if pose.is_tool_pose:
            target, reached = pose.tool_transform(), robot.fk(q)
            assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) <= POSITION_TOLERANCE_M, pose.name
            cos = (np.trace(target[:3, :3].T @ reached[:3, :3]) - 1) / 2
            assert math.acos(min(1.0, cos)) <= ROTATION_TOLERANCE_RAD, pose.name


def test_every_pose_is_collision_free(shipped):
    scene, _, oracle = shipped
    margin = scene.roadmap.margin_m
    for pose in scene.poses:
        env, env_pair, own, own_pair, contacts = oracle.distances(scene.pose_q(pose.name))
        assert env >= margin, f"{pose.name}: {env_pair} only {env:.4f} m apart (margin {margin})"
        assert own > 0.0, f"{pose.name}: self-collision {own_pair} ({own:.4f} m)"
        assert contacts == 0, pose.name


def test_every_ordered_pose_pair_has_a_roadmap_path(shipped):
    """The paper's premise: the roadmap covers every pre-grasp pose, both ways, in the static scene."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    from chekhov_app.roadmap import Roadmap

    scene, robot, _ = shipped
    rm, _ = Roadmap.load_or_compile(scene, robot)
    assert rm.stats["unconnected_poses"] == [] and set(rm.node_names) == {p.name for p in scene.poses}
    n = len(rm.nodes)
    graph = coo_matrix((rm.weights, (rm.edges[:, 0], rm.edges[:, 1])), shape=(n, n)).tocsr()
    ids = list(rm.node_names.values())
    cost = dijkstra(graph, directed=True, indices=ids)[:, ids]
    missing = [(a, b) for (i, a), (j, b) in itertools.product(enumerate(rm.node_names), repeat=2) if not np.isfinite(cost[i, j])]
    assert not missing, f"{scene.name}: no roadmap path for {missing}"


def test_oracle_sees_a_collision_when_there_is_one(shipped):
    """The oracle must be able to fail: a small box inside the palm of each pose is a collision, the same
    box half a metre further along the approach axis changes nothing."""
    scene, robot, oracle = shipped
    for pose in scene.poses[:3]:
        q = scene.pose_q(pose.name)
        flange = robot.fk(q, frame="flange")
        palm = flange[:3, 3] + 0.04 * flange[:3, 2]
        hit = scene.with_static(Box("probe", (0.03, 0.03, 0.03), tuple(palm)))
        env, pair, _, _, contacts = MujocoOracle(robot, hit).distances(q)
        assert env < 0.0 and pair.endswith("obstacle:probe") and contacts > 0, pose.name
        far = scene.with_static(Box("probe", (0.03, 0.03, 0.03), tuple(palm + 0.5 * flange[:3, 2])))
        assert MujocoOracle(robot, far).distances(q)[0] == oracle.distances(q)[0], pose.name


def test_table_scene_content():
    scene = load_scene(REPO / "scenes" / "wam_table.toml")
    robot = load_robot(scene)
    assert scene.robot.mount_position == (0.0, 0.0, 0.75) and scene.robot.mount_yaw == 0.0
    assert 5 <= len(scene.poses) <= 8 and scene.pose("home")
    kinds = {p.is_tool_pose for p in scene.poses}
    assert kinds == {True, False}  # both joint-vector and tool-pose entries
    assert 1 <= len(scene.movable) <= 2
    fixture, bin_floor = scene.obstacle("fixture"), scene.obstacle("bin_floor")
    for name, below in (("above_fixture", fixture), ("above_bin", bin_floor)):
        tool = robot.fk(scene.pose_q(name))
        assert tool[:3, 2] == pytest.approx([0, 0, -1], abs=1e-3), name  # pointing down
        assert tool[:2, 3] == pytest.approx(below.position[:2], abs=1e-3), name  # straight above it
        assert 0.05 <= tool[2, 3] - (below.position[2] + below.size[2] / 2) <= 0.30, name
    for o in (fixture, bin_floor):
        assert 0.4 <= o.position[0] <= 0.8  # the workpiece sits in front of the robot
    assert 300 <= scene.roadmap.samples <= 400 and 8 <= scene.roadmap.neighbors <= 10
    expected = {"nominal", "push_small", "push_medium", "push_large", "delay", "goal_change", "obstacle_cross", "box_drop", "infeasible_deadline"}
    assert expected <= {s.name for s in scene.scenarios}
    task = scene.task("pick_and_place")
    assert all(g.window is not None for g in task.goals[:2]) and task.duration is not None
    pushes = [scene.scenario(n).disturbances[0].force_n[1] for n in ("push_small", "push_medium", "push_large")]
    assert pushes == sorted(pushes) and len(set(pushes)) == 3
    cross = scene.scenario("obstacle_cross").disturbances[0]
    assert isinstance(cross, ObstacleMove) and cross.name in {b.name for b in scene.movable} and cross.duration_s > 0
    assert isinstance(scene.scenario("box_drop").disturbances[0], ObstacleAdd)


def test_infeasible_deadline_is_infeasible_under_the_velocity_limits():
    """Whatever the path and schedule, each joint must cover at least its straight-line travel."""
    scene = load_scene(REPO / "scenes" / "wam_table.toml")
    task = scene.task(scene.scenario("infeasible_deadline").task)
    route = np.array([scene.pose_q(n) for n in (task.start, *(g.pose for g in task.goals))])
    travel = np.abs(np.diff(route, axis=0)).sum(axis=0)
    fastest_s = float(np.max(travel / scene.robot.limits.velocity))
    assert task.duration[1] < fastest_s
    nominal = scene.task(scene.scenario("nominal").task)
    route = np.array([scene.pose_q(n) for n in (nominal.start, *(g.pose for g in nominal.goals))])
    assert float(np.max(np.abs(np.diff(route, axis=0)).sum(axis=0) / scene.robot.limits.velocity)) < nominal.duration[1]


def test_shelf_poses_reach_into_the_compartments():
    scene = load_scene(REPO / "scenes" / "wam_shelf.toml")
    robot = load_robot(scene)
    front = scene.obstacle("shelf_base").position[0] - scene.obstacle("shelf_base").size[0] / 2
    boards = sorted(scene.obstacle(n).position[2] for n in ("board_1", "board_2", "shelf_top"))
    base_top = scene.obstacle("shelf_base").size[2]
    levels = list(zip([base_top, *boards[:-1]], boards))
    inside = 0
    for pose in scene.poses:
        tool = robot.fk(scene.pose_q(pose.name))[:3, 3]
        if tool[0] > front:
            inside += 1
            assert any(lo < tool[2] < hi for lo, hi in levels), pose.name
            assert abs(tool[1]) < scene.obstacle("shelf_side_left").position[1], pose.name
    assert inside >= 5 and len(levels) == 3
    restock = scene.task("restock")
    assert len(restock.goals) >= 3 and all(scene.pose(g.pose) for g in restock.goals)

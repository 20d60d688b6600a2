"""Scenes: the world, the pre-grasp poses, the roadmap settings, tasks and scripted disturbances.

A scene is a TOML file (``scenes/wam_table.toml`` is the default). Every section is optional except
``[scene]``; omitted fields take the dataclass defaults shown in brackets. Units: m, rad, s, N, N m.

.. code-block:: toml

    [scene]
    name = "wam_table"                  # 1-64 of [A-Za-z0-9_.-]; so are all other names
    description = ""                    # [""]

    [robot]
    model = "wam"                       # "wam", "panda" (the robots extra) or a URDF path (docs/robots.md) ["wam"]
    tool_frame = ""                     # frame of the tool poses, rigid on the last link ["" = the robot's own]
    mount_position = [0.0, 0.0, 0.75]   # world position of the base plate [(0, 0, 0.75)]
    mount_yaw = 0.0                     # about world z, rad [0]

    [robot.limits]                      # optional 7-vectors overriding the robot's hardware limits:
    velocity = [1.0, 1.0, 1.5, 1.5, 3.0, 3.0, 1.0]   # position_lower/upper, velocity, torque may only
                                        # tighten the hardware values; acceleration, jerk up to 10x
                                        # (a plain URDF has none: its scene must set both)

    [[static]]                          # fixed obstacles; type = box | sphere | cylinder | mesh
    name = "table"
    type = "box"
    size = [1.2, 1.6, 0.05]             # box: full extents; sphere: radius = r; cylinder: radius, length (z)
    position = [0.45, 0.0, 0.725]       # centre (mesh: file origin), world frame
    wxyz = [1.0, 0.0, 0.0, 0.0]         # [(1, 0, 0, 0)], normalised on load
    # mesh: file = "meshes/fixture.stl" (relative, must stay inside this folder; stl/obj/ply/off), scale [1.0]

    [[movable]]                         # boxes the user or a scenario moves: name, size, position, wxyz
    name = "crate"
    size = [0.12, 0.12, 0.12]
    position = [0.55, 0.3, 0.81]

    [[pose]]                            # pre-grasp poses: a joint vector ...
    name = "home"
    q = [0.0, -1.9, 0.0, 3.1, 0.0, 0.0, 0.0]

    [[pose]]                            # ... or a world tool pose, IK-solved on load
    name = "above_bin"
    tool_position = [0.55, -0.3, 0.95]
    tool_wxyz = [0.0, 1.0, 0.0, 0.0]    # tool z axis pointing down
    seed = [0.0, 0.5, 0.0, 1.5, 0.0, 1.0, 0.0]   # optional IK seed (picks the redundancy branch)

    [roadmap]
    samples = 300                       # random nodes besides the poses [300], 0..5000 (+ poses <= 5000)
    neighbors = 8                       # k nearest [8], 1..64
    seed = 0                            # sampler seed [0]
    margin_m = 0.02                     # collision clearance [0.02], 0..0.2
    objective = "duration"              # duration | path_length | energy ["duration"]
    edge_resolution_rad = 0.05          # max joint step between edge checks [0.05]
    workspace_lo = [0.0, -0.8, 0.75]    # optional region of interest for sampled tool positions
    workspace_hi = [1.0, 0.8, 1.6]      # (both or neither)
    planner = "RRTConnect"              # OMPL planner: RRTConnect | RRT | PRM ["RRTConnect"]; bridges
                                        # unconnected poses at compile and plans the run-time fallback
    bridge_budget_s = 20.0              # total compile seconds for bridging [20], 0..3600 (0 = none);
                                        # a pose still unconnected after it fails the compile
    fallback_budget_s = 1.0             # default cap of one run-time fallback query [1.0], (0, 3600]
    speed = 1.0                         # velocity scaling of scheduled motions [1.0], 0.05..1 (run/serve --speed)

    [[task]]
    name = "pick_and_place"
    start = "home"                      # a pose name
    duration = [2.0, 20.0]              # optional [d_min, d_max] of the whole task, s
    goals = [                           # visited in order; window = optional [earliest, latest] arrival,
        { pose = "above_bin", window = [1.0, 6.0] },   # s from the task start
        { pose = "home" },
    ]

    [[scenario]]                        # a headless run of a task under scripted disturbances
    name = "push_small"
    task = "pick_and_place"
    description = ""

    [[scenario.disturbance]]            # in time order; at_s = s from the task start
    kind = "push"                       # see chekhov_app/scene/disturbance.py for all kinds and fields
    at_s = 1.5
    link = 4                            # 1..7
    force_n = [20.0, 0.0, 0.0]          # world frame, at the link COM; |force| <= 1000 N
    duration_s = 0.1                    # [0.1]; <= 2 s
    torque_nm = [0.0, 0.0, 0.0]         # [(0, 0, 0)]; |torque| <= twice the link's motor torque

Public API: :func:`load_scene` (validates; with ``resolve`` IK-solves tool poses), :func:`save_scene`
(atomic; ``load_scene(save_scene(s, p)) == s``), :func:`check_scene`, the value objects, and
:func:`resolve_poses`. Every bad input raises ``chekhov_app.SceneError`` with one line
``file: field: problem`` (e.g. ``scenes/x.toml: pose[2] "bin".q[3]: 3.5 is outside the joint limits
[-0.9, 3.1]``); indices in field paths are 0-based, except push ``link`` which names links 1..7.

IK solutions live in ``Scene.solved``, keyed by ``(Pose, RobotSpec)``; ``scene.pose_q(name)`` returns
a pose's joint vector either way. They take no part in equality and are never saved, and an edit of the
pose or of the robot mount drops them, so a stale solution cannot be used.
"""

from .disturbance import (
    DISTURBANCE_KINDS,
    Delay,
    Disturbance,
    Freeze,
    GoalChange,
    ModelError,
    Noise,
    ObstacleAdd,
    ObstacleMove,
    ObstacleRemove,
    Push,
)
from .load import check_scene, load_scene, scene_from_toml
from .mesh import mesh_file, read_mesh
from .model import OBJECTIVES, Goal, Pose, RoadmapParams, RobotSpec, Scenario, Scene, Task
from .obstacle import Box, Cylinder, Mesh, Obstacle, Sphere
from .resolve import resolve_poses
from .save import save_scene, scene_to_toml

__all__ = [
    "Box", "Cylinder", "DISTURBANCE_KINDS", "Delay", "Disturbance", "Freeze", "Goal", "GoalChange", "Mesh",
    "ModelError", "Noise", "OBJECTIVES", "Obstacle", "ObstacleAdd", "ObstacleMove", "ObstacleRemove", "Pose",
    "Push", "RoadmapParams", "RobotSpec", "Scenario", "Scene", "Sphere", "Task", "check_scene", "load_scene",
    "mesh_file", "read_mesh", "resolve_poses", "save_scene", "scene_from_toml", "scene_to_toml",
]

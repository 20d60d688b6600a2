"""IK-solving a scene's tool poses into joint vectors (stored in ``Scene.solved``).

Kept apart from loading so that ``load_scene(resolve=False)`` never imports the robot model, and so a
caller that already holds a Robot (the UI, the compiler) can pass it in instead of building another.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..errors import SceneError
from . import _check as c
from .model import Scene


def resolve_poses(scene: Scene, robot: Any | None = None) -> Scene:
    """Return ``scene`` with an IK solution for every tool pose that lacks one for its robot spec.

    ``robot`` defaults to ``chekhov_app.robot.load_robot(scene)``; it must have been built for this
    scene's mount. An unreachable pose raises SceneError naming the pose and the IK's reason.
    """
    todo = [(i, p) for i, p in enumerate(scene.poses) if p.is_tool_pose and (p, scene.robot) not in scene.solved]
    if not todo:
        return scene
    file = str(scene.path) if scene.path is not None else None
    if robot is None:
        from ..robot import load_robot

        robot = load_robot(scene)
    solved = dict(scene.solved)
    for i, pose in todo:
        where = c.label("pose", i, pose.name)
        seed = None if pose.seed is None else np.array(pose.seed, dtype=float)
        result = robot.ik(pose.tool_transform(), seed=seed)
        if not result.success:
            raise c.error(
                f"tool pose is unreachable: {result.reason} (position error {result.position_error_m:.3g} m, "
                f"rotation error {result.rotation_error_rad:.3g} rad after {result.iterations} iterations)",
                where,
                file,
            )
        solved[(pose, scene.robot)] = tuple(float(v) for v in np.asarray(result.q, dtype=float))
    try:
        return replace(scene, solved=solved)
    except SceneError as err:  # the IK answer broke the joint limits: report it like a scene problem
        raise c.rebase(err, None, file) from None

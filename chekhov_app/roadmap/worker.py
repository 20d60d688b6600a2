"""Chunk functions run by compile workers; each rebuilds its robot and checker from a plain recipe.

A recipe is a dict of strings, numbers and lists (robot MJCF text, limits, static obstacles, margin, allowed
self-collision pairs). The rebuilt objects are memoised per process by the recipe's digest, so a worker pays
the set-up once per compile, not once per chunk.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .cache import digest

_MEMO: dict[str, tuple[Any, Any]] = {}


def obstacle_to_dict(ob) -> dict:
    d = dataclasses.asdict(ob)
    d["type"] = ob.type
    return d


def obstacle_from_dict(d: dict):
    from ..scene.obstacle import OBSTACLE_TYPES

    d = dict(d)
    cls = OBSTACLE_TYPES[d.pop("type")]
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def make_recipe(robot, static, margin_m: float, base_dir, allowed_self_pairs) -> dict:
    return {"mjcf_xml": robot.mjcf_xml, "limits": robot.limits.as_dict(),
            "static": [obstacle_to_dict(o) for o in static], "margin_m": float(margin_m),
            "base_dir": None if base_dir is None else str(base_dir),
            "allowed_self_pairs": [list(p) for p in allowed_self_pairs]}


def world(recipe: dict):
    key = digest(recipe)
    if key not in _MEMO:
        from pathlib import Path

        from ..collision import CollisionChecker
        from ..robot import Robot
        from ..robot.limits import Limits

        robot = Robot(recipe["mjcf_xml"], Limits(**recipe["limits"]))
        static = [obstacle_from_dict(d) for d in recipe["static"]]
        checker = CollisionChecker(robot, static, (), margin_m=recipe["margin_m"],
                                   base_dir=None if recipe["base_dir"] is None else Path(recipe["base_dir"]),
                                   allowed_self_pairs=[tuple(p) for p in recipe["allowed_self_pairs"]])
        _MEMO.clear()
        _MEMO[key] = (robot, checker)
    return _MEMO[key]


def check_chunk(payload: dict) -> np.ndarray:
    """Validity of each configuration in ``payload["Q"]`` against the static scene."""
    _, checker = world(payload["recipe"])
    return checker.is_valid_batch(payload["Q"])


def capsule_chunk(payload: dict) -> np.ndarray:
    from .index import geom_capsules

    robot, _ = world(payload["recipe"])
    return geom_capsules(robot, payload["Q"])

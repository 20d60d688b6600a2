"""Chekhov: reactive integrated motion planning and execution for a 7-DOF Barrett WAM.

The public surface is small and imported lazily so ``chekhov --version`` stays instant:
``load_scene``, ``load_robot``, ``Workbench``, ``Box``, ``SceneError``, ``PlanningError``.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from .errors import ChekhovError, CompileError, PlanningError, SceneError

__version__ = "0.1.0"

_LAZY = {
    "load_scene": ("chekhov_app.scene", "load_scene"),
    "save_scene": ("chekhov_app.scene", "save_scene"),
    "Scene": ("chekhov_app.scene", "Scene"),
    "load_robot": ("chekhov_app.robot", "load_robot"),
    "Robot": ("chekhov_app.robot", "Robot"),
    "Limits": ("chekhov_app.robot.limits", "Limits"),
    "DynamicAPSP": ("chekhov_app.apsp", "DynamicAPSP"),
    "Workbench": ("chekhov_app.workbench", "Workbench"),
    "Box": ("chekhov_app.scene", "Box"),
}

__all__ = ["ChekhovError", "CompileError", "PlanningError", "SceneError", "__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'chekhov_app' has no attribute {name!r}") from None
    value = getattr(import_module(module), attr)
    globals()[name] = value
    return value

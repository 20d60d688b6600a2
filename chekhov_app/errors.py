"""Exceptions of the whole package, defined once.

Every error a user can cause carries one line that names where (file, field) and what (value),
so the CLI can print ``str(err)`` and exit without a traceback.
"""

from __future__ import annotations


class ChekhovError(Exception):
    """Base of every error the package raises on purpose."""


class SceneError(ChekhovError, ValueError):
    """A scene file or scene value is invalid: message is ``file: field: problem (value)``."""

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None):
        self.file = file
        self.field = field
        parts = [p for p in (file, field) if p]
        super().__init__(": ".join(parts + [message]) if parts else message)


class CompileError(ChekhovError):
    """The roadmap could not be compiled (e.g. a pre-grasp pose in collision)."""


class PlanningError(ChekhovError):
    """A planning request is infeasible; ``reason`` is a short machine-readable tag."""

    def __init__(self, message: str, *, reason: str):
        self.reason = reason
        super().__init__(f"{reason}: {message}")

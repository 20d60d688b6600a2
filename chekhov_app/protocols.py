"""What one layer needs of another, as structural types (``typing.Protocol``).

Each protocol names only the calls its user makes, so a stand-in (a serial executor, a dask client) fits
without inheriting anything. This module imports nothing of the project at run time: any layer can use it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Callable, Protocol, TypeVar

if TYPE_CHECKING:
    import numpy as np

    from .planner.plan import Plan
    from .planner.route import Goal
    from .scene import Box
    from .sim.kinematic import KinematicPlant
    from .sim.plant import Contact
    from .sim.plant import Plant as MujocoPlant
    from .workbench import Workbench

T = TypeVar("T")
T_co = TypeVar("T_co", covariant=True)


class Pending(Protocol[T_co]):
    """A submitted task: ``result()`` blocks for its value or raises its error (a ``concurrent.futures.Future``)."""

    def result(self) -> T_co: ...


class Executor(Protocol):
    """Where chunked compile work runs (tubes, edge checks): ``concurrent.futures`` pools, ``dask.distributed.Client``,
    ``roadmap.executor.SerialExecutor``. Tasks are top-level functions of plain data, so any of them can run them."""

    def submit(self, fn: Callable[..., T], /, *args: Any) -> Pending[T]: ...


class WorldView(Protocol):
    """What the executive reads of the world while it flies: validity, clearance and the edges' current weights
    (``Workbench``)."""

    @property
    def resolution_rad(self) -> float: ...

    def is_valid_batch(self, Q: np.ndarray) -> np.ndarray: ...

    def clearance(self, q: np.ndarray) -> float: ...

    def segment_clear(self, S: np.ndarray, *, from_start: bool = False) -> bool: ...

    def edge_weights(self) -> np.ndarray: ...


class Planner(Protocol):
    """What asks for plans: ``Workbench`` (``planner.route.RoutePlanner`` behind it), or a stand-in that answers the
    same calls (the UI's plan desk). Every call names its start; PlanningError(reason=...) when infeasible."""

    def plan(self, goal: Goal, start: Goal, duration: Any = None, windows: Mapping | None = None, *,
             start_s: float = 0.0, fallback_s: float | None = None) -> Plan: ...

    def plan_route(self, goals: Sequence[Goal], start: Goal, duration: Any = None, windows: Mapping | None = None,
                   *, start_s: float = 0.0, windows_by: str = "goal", shortcut: int = 0,
                   fallback_s: float | None = None) -> Plan: ...


class PlanningWorld(WorldView, Planner, Protocol):
    """The executive's one handle on planning: it plans through it and checks the world it plans in."""


class Plant(Protocol):
    """The arm the executive flies, stepped at ``dt_s``: ``sim.plant.Plant`` (MuJoCo) or ``sim.KinematicPlant``
    (the UI's preview, no dynamics: it has no ``push``). Angles in rad, time in s, torques in N m."""

    @property
    def dt_s(self) -> float: ...

    @property
    def t(self) -> float: ...

    @property
    def q(self) -> np.ndarray: ...

    @property
    def qd(self) -> np.ndarray: ...

    @property
    def applied_tau(self) -> np.ndarray: ...

    @property
    def held(self) -> str | None: ...

    @property
    def in_contact(self) -> bool: ...

    @property
    def obstacle_names(self) -> tuple[str, ...]: ...

    def reset(self, q: Any, qd: Any = None) -> None: ...

    def encoders(self) -> np.ndarray: ...

    def step(self, tau: Any, n_steps: int = 1) -> None: ...

    def step_contacts(self) -> list[Contact]: ...

    def min_clearance_m(self, margin_m: float) -> float: ...

    def freeze(self, duration_s: float) -> None: ...

    def add_obstacle(self, box: Box) -> None: ...

    def move_obstacle(self, name: str, position: Any, wxyz: Any = None, duration_s: float = 0.0) -> None: ...

    def remove_obstacle(self, name: str) -> None: ...


if TYPE_CHECKING:  # mypy holds the project's implementations to these protocols (nothing runs)

    def _implementations(wb: Workbench, sim: MujocoPlant,
                         preview: KinematicPlant) -> tuple[PlanningWorld, Plant, Plant]:
        return wb, sim, preview

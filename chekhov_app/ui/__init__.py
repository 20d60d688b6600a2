"""The browser workbench (``chekhov serve``): a viser page over a ``Workbench`` and an arm driver.

Public surface: ``WorkbenchApp`` (the server, its views and handlers) and the ``Driver`` protocol with two
drivers: ``ExecutiveDriver`` (the MuJoCo plant flown by the motion executive, which plans and replans on its
own; what ``chekhov serve`` uses) and ``KinematicPreviewDriver`` (plays the UI's plans into MuJoCo qpos; no
dynamics, deterministic, used by most tests). ``chekhov_app.ui.cli.serve`` is what the CLI runs.
"""

from .app import WorkbenchApp, host_warning
from .bounds import InputBounds
from .driver import Driver, DriverEvent, DriverState, KinematicPreviewDriver
from .executive_driver import ExecutiveDriver

__all__ = ["Driver", "DriverEvent", "DriverState", "ExecutiveDriver", "InputBounds", "KinematicPreviewDriver",
           "WorkbenchApp", "host_warning"]

"""The browser workbench (``chekhov serve``): a viser page over a ``Workbench`` and an arm driver.

Public surface: ``WorkbenchApp`` (the server, its views and handlers) and the ``Driver`` protocol with two
drivers, both one ``executive.Session`` (the motion executive plans, flies and replans on its own):
``ExecutiveDriver`` (the MuJoCo plant; what ``chekhov serve`` uses) and ``KinematicPreviewDriver`` (the same
executive on a kinematic plant: no dynamics, deterministic, used by most tests). ``chekhov_app.ui.cli.serve`` is what the CLI runs.
"""

from .app import WorkbenchApp, host_warning
from .bounds import InputBounds
from .driver import Driver, DriverEvent, DriverState
from .executive_driver import ExecutiveDriver, KinematicPreviewDriver

__all__ = ["Driver", "DriverEvent", "DriverState", "ExecutiveDriver", "InputBounds", "KinematicPreviewDriver",
           "WorkbenchApp", "host_warning"]

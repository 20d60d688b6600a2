"""``chekhov serve [SCENE] [--host 127.0.0.1] [--port 8080]``: load the scene, open the workbench, block.

``chekhov_app.cli`` parses the arguments and calls ``main(args)``; errors the user can cause come back as
``ChekhovError`` (one line, exit 2) from there.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path

from ..errors import ChekhovError


def _check_args(args: argparse.Namespace) -> None:
    port = args.port
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ChekhovError(f"--port: {port!r} is not a port number (0..65535; 0 = any free port)")
    host = str(args.host).strip()
    if not host or any(c.isspace() for c in host):
        raise ChekhovError(f"--host: {args.host!r} is not a host name or address")


DRIVERS = ("executive", "preview")


def serve(scene: str | Path, *, host: str = "127.0.0.1", port: int = 8080, driver: str = "executive",
          stop: threading.Event | None = None, progress: bool = True, shortcut: bool = True,
          speed: float | None = None):
    """Run the workbench until ``stop`` is set (or Ctrl-C); raises ChekhovError on bad input.

    ``driver``: "executive" (the MuJoCo plant under the motion executive) or "preview" (the same executive on a
    kinematic plant: no dynamics). ``shortcut=False``: the executive flies roadmap paths (Executive(shortcut=0)).
    ``speed``: velocity scaling of every scheduled motion (None: the scene's ``[roadmap] speed``).
    """
    from ..workbench import Workbench
    from .app import WorkbenchApp, host_warning
    from .bounds import check_bindable
    from .executive_driver import ExecutiveDriver, KinematicPreviewDriver

    if driver not in DRIVERS:
        raise ChekhovError(f"driver: {driver!r} is not one of {', '.join(DRIVERS)}")

    warning = host_warning(host)
    if warning:
        print(f"chekhov serve: {warning}", file=sys.stderr)
    try:  # before the scene loads: a host this machine cannot listen on fails at once, in one line
        check_bindable(host)
    except OSError as err:
        raise ChekhovError(f"--host: cannot listen on {host!r} ({err.strerror or err})") from None
    t0 = time.perf_counter()
    from ..headless.cli import with_speed
    from ..scene import load_scene

    wb = Workbench(with_speed(load_scene(scene), speed), progress=progress, defer_restore=True)
    print(f"chekhov serve: {scene}: roadmap {wb.roadmap_source}, {len(wb.nodes)} nodes, {len(wb.edges)} edges "
          f"({time.perf_counter() - t0:.1f} s)")
    arm = (ExecutiveDriver(wb, shortcut=None if shortcut else 0) if driver == "executive"
           else KinematicPreviewDriver(wb, shortcut=None if shortcut else 0))
    try:
        app = WorkbenchApp(wb, host=host, port=port, driver=arm)
    except OSError as err:
        raise ChekhovError(f"--port: cannot listen on {host}:{port} ({err.strerror or err})") from None
    app.start()
    _wait_listening(app.url)  # the line below is a promise: a click on it must find the page
    print(f"chekhov serve: open {app.url}  (driver: {arm.name}; Ctrl-C to stop)", flush=True)
    stop = stop or threading.Event()
    previous = None
    if threading.current_thread() is threading.main_thread():  # `kill` / a container stop ends it cleanly too
        previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        while not stop.wait(0.5):
            pass
    finally:
        app.stop()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _wait_listening(url: str, timeout_s: float = 10.0) -> None:
    """Return once the page's socket accepts a connection (viser's server starts on its own thread; on a loaded
    machine the first accept can come a moment after the constructor returns), or after ``timeout_s``."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(url)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection((parts.hostname, parts.port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.05)


def main(args: argparse.Namespace) -> int:
    _check_args(args)
    serve(args.scene, host=str(args.host).strip(), port=args.port, driver=getattr(args, "driver", None) or "executive",
          shortcut=not getattr(args, "no_shortcut", False), speed=getattr(args, "speed", None))
    return 0

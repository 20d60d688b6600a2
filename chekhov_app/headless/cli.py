"""``chekhov run SCENE [--scenario NAME] --headless --report out.json [--plot DIR] [--trace] [--no-shortcut] [--speed S]``.

Whatever goes wrong, ``--report`` is written: a failed run's report has ``outcome = "error"`` and a one-line
``error`` naming what failed (also printed on stderr), and the exit code is non-zero (``RunExit``).
"""

from __future__ import annotations

import argparse
import sys
from enum import IntEnum
from typing import TYPE_CHECKING, Any

from ..errors import ChekhovError, PlanningError

if TYPE_CHECKING:
    from ..executive.executive import Executive
    from ..scene.model import Scene


class RunExit(IntEnum):
    """Exit codes of ``chekhov run``."""

    OK = 0  # completed, or infeasible as flagged before anything moved
    NOT_COMPLETED = 1  # stopped or timed out
    BAD_INPUT = 2  # scene file, scenario name, or a report/plot path that cannot be written
    ERROR = 4  # something failed inside the run (the report's ``error``)


def trace_every(args: argparse.Namespace) -> int:
    """Control cycles between trace samples: the traces only feed ``--plot``, so without it (or ``--trace``)
    none are kept."""
    from .runner import TRACE_EVERY

    return TRACE_EVERY if (getattr(args, "plot", None) or getattr(args, "trace", False)) else 0


def with_speed(scene: Scene, speed: float | None) -> Scene:
    """The scene with ``--speed`` as its ``[roadmap] speed`` (None: the scene's own); ChekhovError when out of range."""
    if speed is None:
        return scene
    from dataclasses import replace

    from ..scene.model import MIN_SPEED

    if not (isinstance(speed, (int, float)) and not isinstance(speed, bool) and MIN_SPEED <= speed <= 1.0):
        raise ChekhovError(f"--speed: {speed!r} is not a velocity scaling in [{MIN_SPEED:g}, 1]")
    return replace(scene, roadmap=replace(scene.roadmap, speed=float(speed)))


def execute(args: argparse.Namespace, scene: Scene | None = None) -> tuple[dict[str, Any], Executive | None, RunExit]:
    """Load the scene and run it as ``chekhov run`` does: (report, executive or None, exit code).

    ``chekhov bench executive`` measures through this function, so its numbers are what the CLI gives (``scene``:
    the scene already loaded from ``args.scene``, with scenarios the bench added). Never raises on a failure
    inside the run or on bad input: the report says what failed."""
    from ..scene import load_scene
    from ..workbench import Workbench
    from .runner import Outcome, RunSpec, error_line, run

    head = {"scene": str(args.scene), "task": None, "scenario": getattr(args, "scenario", None)}
    try:
        speed = getattr(args, "speed", None)
        scene = with_speed(load_scene(args.scene) if scene is None else scene, speed)
        spec = RunSpec(scenario=args.scenario, shortcut=not getattr(args, "no_shortcut", False),
                       trace_every=trace_every(args))
        cache_dir = getattr(args, "cache_dir", None)
        report, ex = run(scene, spec, workbench=Workbench(scene, cache_dir=cache_dir) if cache_dir else None,
                         progress=getattr(args, "progress", False) and sys.stderr.isatty())
    except ChekhovError as err:  # bad input: the scene, the scenario name
        report = {**head, "outcome": Outcome.ERROR, "error": " ".join(str(err).split()),
                  **({"reason": err.reason} if isinstance(err, PlanningError) else {})}
        return report, None, RunExit.BAD_INPUT
    except Exception as err:  # noqa: BLE001 - e.g. a roadmap compile failing for a reason not foreseen
        return {**head, "outcome": Outcome.ERROR, "error": error_line(err)}, None, RunExit.ERROR
    if getattr(args, "trace", False) and ex is not None:
        log = ex.log
        report["trace"] = {"every_cycles": spec.trace_every, "t_s": log.trace_t, "q_rad": log.trace_q,
                           "reference_rad": log.trace_ref}
    if report["outcome"] == Outcome.ERROR:
        return report, ex, RunExit.BAD_INPUT if report.get("bad_input") else RunExit.ERROR
    ok = report["outcome"] in (Outcome.COMPLETED, Outcome.INFEASIBLE)
    return report, ex, RunExit.OK if ok else RunExit.NOT_COMPLETED


def main(args: argparse.Namespace) -> int:
    from .runner import error_line, plot_run, write_report

    if not args.headless:
        print("chekhov run: only --headless runs exist here; the live view is `chekhov serve`", file=sys.stderr)
        return RunExit.BAD_INPUT
    args.progress = True
    report, ex, code = execute(args)
    if args.plot and ex is not None:
        try:
            plot_run(ex, report, args.plot)
        except OSError as err:
            report["plot_error"] = f"cannot write {err.filename or args.plot}: {err.strerror or err}"
            code = max(code, RunExit.BAD_INPUT)
        except Exception as err:  # noqa: BLE001 - a plot must not lose the report
            report["plot_error"] = error_line(err)
            code = RunExit.ERROR
    if args.report:
        try:
            write_report(report, args.report)
        except OSError as err:
            print(f"chekhov run: cannot write {err.filename or args.report}: {err.strerror or err}", file=sys.stderr)
            return RunExit.BAD_INPUT
    if "error" in report:
        print(f"chekhov run: {report['error']}", file=sys.stderr)
    if "plot_error" in report:
        print(f"chekhov run: --plot: {report['plot_error']}", file=sys.stderr)
    if report["outcome"] != "error":
        print(_summary(report))
    return int(code)


def _summary(report: dict[str, Any]) -> str:
    goals = ", ".join(f"{g['name']} {'met' if g['met'] else 'MISSED'}"
                      + (f" @ {g['arrival_s']:.2f} s" if g["arrival_s"] is not None else "") for g in report["goals"])
    esc = report["escalations"]
    rtf = report.get("real_time_factor")
    dl = report.get("deadline")
    return (f"{report['scenario'] or report['task']}: {report['outcome']}"
            + (f" ({report.get('reason')}: {report.get('message')})" if report["outcome"] == "infeasible" else "")
            + f"; goals: {goals}"
            + (f"; deadline {dl['window_s'][1]:g} s MISSED" if dl and not dl["met"] and report["outcome"] != "infeasible"
               else "")
            + f"; absorb {esc['absorb']}, reschedule {esc['reschedule']}, replan {esc['replan']}, "
            f"stop {esc['stop']}; contacts {report.get('contact_count', 0)}"
            + (f"; real-time factor {rtf:.1f}x" if rtf else ""))

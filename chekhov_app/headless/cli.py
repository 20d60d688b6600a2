"""``chekhov run SCENE [--scenario NAME] --headless --report out.json [--plot DIR] [--no-shortcut]``."""

from __future__ import annotations

import argparse
import sys

from ..errors import PlanningError


def main(args: argparse.Namespace) -> int:
    from ..scene import load_scene
    from .runner import RunSpec, plot_run, run, write_report

    if not args.headless:
        print("chekhov run: only --headless runs exist here; the live view is `chekhov serve`", file=sys.stderr)
        return 2
    scene = load_scene(args.scene)
    try:
        spec = RunSpec(scenario=args.scenario, shortcut=not getattr(args, "no_shortcut", False))
        report, ex = run(scene, spec, progress=sys.stderr.isatty())
    except PlanningError as err:
        print(f"chekhov run: {err}", file=sys.stderr)
        return 2
    try:
        if args.report:
            write_report(report, args.report)
        if args.plot and ex is not None:
            plot_run(ex, report, args.plot)
    except OSError as err:
        print(f"chekhov run: cannot write {err.filename or args.report}: {err.strerror or err}", file=sys.stderr)
        return 2
    goals = ", ".join(f"{g['name']} {'met' if g['met'] else 'MISSED'}"
                      + (f" @ {g['arrival_s']:.2f} s" if g["arrival_s"] is not None else "") for g in report["goals"])
    esc = report["escalations"]
    rtf = report.get("real_time_factor")
    print(f"{report['scenario'] or report['task']}: {report['outcome']}"
          + (f" ({report.get('reason')}: {report.get('message')})" if report["outcome"] == "infeasible" else "")
          + f"; goals: {goals}; absorb {esc['absorb']}, reschedule {esc['reschedule']}, replan {esc['replan']}, "
          f"stop {esc['stop']}; contacts {report.get('contact_count', 0)}"
          + (f"; real-time factor {rtf:.1f}x" if rtf else ""))
    return 0 if report["outcome"] in ("completed", "infeasible") else 1

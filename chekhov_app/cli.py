"""Command line: argument parsing and dispatch only; the work lives in the package modules.

Every error the package raises on purpose (``ChekhovError``) is printed as one line and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from importlib import import_module
from pathlib import Path
from typing import Sequence

from . import __version__
from .errors import ChekhovError

DEFAULT_SCENE = Path(__file__).resolve().parent.parent / "scenes" / "wam_table.toml"
BENCHMARKS = ("apsp", "compile", "table1", "table2", "executive", "motion", "mbm")


def _not_built(what: str, issue: int) -> int:
    print(f"chekhov: {what} is not built yet (tracked in issue {issue})", file=sys.stderr)
    return 3


def _cmd_scene_check(args: argparse.Namespace) -> int:
    from .scene import check_scene

    failed = 0
    for path in args.files:
        try:
            summary = check_scene(path)
            roadmap = import_module("chekhov_app.roadmap.cli").scene_roadmap_status(
                path, compile=args.compile, allow_unconnected=args.allow_unconnected)
        except ChekhovError as err:
            print(f"FAIL {err}", file=sys.stderr)
            failed += 1
        else:
            print(f"ok   {path}: {summary}; {roadmap}")
    return 2 if failed else 0


def _cmd_compile(args: argparse.Namespace) -> int:
    try:
        mod = import_module("chekhov_app.roadmap.cli")
    except ModuleNotFoundError:
        return _not_built("compile", 4)
    return mod.main(args)


def _cmd_run(args: argparse.Namespace) -> int:
    try:
        mod = import_module("chekhov_app.headless.cli")
    except ModuleNotFoundError:
        return _not_built("run", 6)
    return mod.main(args)


def _cmd_serve(args: argparse.Namespace) -> int:
    return import_module("chekhov_app.ui.cli").main(args)


def _cmd_bench(args: argparse.Namespace, rest: list[str]) -> int:
    try:
        mod = import_module(f"chekhov_app.bench.{args.name}")
    except ModuleNotFoundError as err:
        if err.name and err.name.startswith("chekhov_app.bench"):
            return _not_built(f"bench {args.name}", {"apsp": 3, "compile": 4, "table1": 5, "table2": 5, "executive": 6, "motion": 15, "mbm": 18}[args.name])
        raise
    return mod.main(rest)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="chekhov", description="Chekhov WAM motion planning and execution workbench")
    p.add_argument("--version", action="version", version=f"chekhov {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    sc = sub.add_parser("scene", help="scene file tools")
    scs = sc.add_subparsers(dest="scene_command", metavar="SUBCOMMAND")
    chk = scs.add_parser("check", help="load and validate scene files (IK-solves tool poses); with a current "
                         "roadmap cache, also check that every pose is connected")
    chk.add_argument("files", nargs="+", type=Path)
    chk.add_argument("--compile", action="store_true",
                     help="compile a missing or stale roadmap cache to check connectivity (else it is skipped)")
    chk.add_argument("--allow-unconnected", action="store_true",
                     help="pre-grasp poses the roadmap does not connect are not a failure")
    chk.set_defaults(func=_cmd_scene_check)

    cp = sub.add_parser("compile", help="compile a scene's tube roadmap into its cache")
    cp.add_argument("scene", type=Path, nargs="?", default=DEFAULT_SCENE)
    cp.add_argument("--dask", metavar="tcp://HOST:PORT", help="compile on a Dask distributed scheduler")
    cp.add_argument("--workers", type=int, default=None, help="local process-pool size (default: CPU count)")
    cp.add_argument("--skip-invalid", action="store_true", help="drop invalid pre-grasp poses instead of failing")
    cp.add_argument("--force", action="store_true", help="rebuild even when the cache is valid")
    cp.add_argument("--allow-unconnected", action="store_true",
                    help="exit 0 even if bridging could not connect every pre-grasp pose within its budget")
    cp.add_argument("--forget-learned", action="store_true",
                    help="drop the nodes learned from fallback plans (kept next to the roadmap cache)")
    cp.set_defaults(func=_cmd_compile)

    rp = sub.add_parser("run", help="run a scene's task with scripted disturbances")
    rp.add_argument("scene", type=Path, nargs="?", default=DEFAULT_SCENE)
    rp.add_argument("--scenario", default=None, help="scenario name (default: 'nominal' if the scene has one)")
    rp.add_argument("--headless", action="store_true")
    rp.add_argument("--report", type=Path)
    rp.add_argument("--plot", type=Path, metavar="DIR", help="joint and schedule plots (PNG) into DIR")
    rp.add_argument("--trace", action="store_true",
                    help="keep joint traces (100 Hz) and put them in the report; --plot keeps them as well")
    rp.add_argument("--no-shortcut", action="store_true",
                    help="fly the roadmap's own paths (rest at every node) instead of shortcut plans")
    rp.add_argument("--speed", type=float, default=None, metavar="S",
                    help="velocity scaling of every motion, 0.05..1 (default: the scene's [roadmap] speed, else 1)")
    rp.set_defaults(func=_cmd_run)

    sp = sub.add_parser("serve", help="open the browser workbench")
    sp.add_argument("scene", type=Path, nargs="?", default=DEFAULT_SCENE)
    sp.add_argument("--host", default="127.0.0.1")
    sp.add_argument("--port", type=int, default=8080)
    sp.add_argument("--driver", choices=("executive", "preview"), default="executive",
                    help="what moves the arm: the executive on the MuJoCo plant, or on a kinematic plant (preview)")
    sp.add_argument("--no-shortcut", action="store_true",
                    help="the executive flies the roadmap's own paths (rest at every node) instead of shortcut plans")
    sp.add_argument("--speed", type=float, default=None, metavar="S",
                    help="velocity scaling of every motion, 0.05..1 (default: the scene's [roadmap] speed, else 1)")
    sp.set_defaults(func=_cmd_serve)

    bp = sub.add_parser("bench", help="benchmarks (results under docs/benchmarks/)", add_help=False)
    bp.add_argument("name", choices=BENCHMARKS)
    bp.set_defaults(func=None)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if argv[:1] == ["bench"]:
        if len(argv) < 2 or argv[1] in ("-h", "--help"):
            print(f"usage: chekhov bench {{{','.join(BENCHMARKS)}}} [options]   (chekhov bench NAME --help)")
            return 0
        args = parser.parse_args(argv[:2])
        runner = lambda: _cmd_bench(args, argv[2:])  # noqa: E731
    else:
        args = parser.parse_args(argv)
        if getattr(args, "func", None) is None:
            parser.print_help()
            return 0 if args.command is None else 2
        runner = lambda: args.func(args)  # noqa: E731
    try:
        return int(runner() or 0)
    except ChekhovError as err:
        print(f"chekhov: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("chekhov: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

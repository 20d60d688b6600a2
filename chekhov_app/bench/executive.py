"""Executive benchmark: the real-time factor a user gets, control-cycle cost, and the push envelope of the ladder.

1. Real-time factor as a user gets it: every shipped scenario of the scene (``--repeats`` times each) is one
   ``chekhov run SCENE --scenario NAME --headless --report`` in a fresh process (``headless.cli.execute`` with the
   CLI's defaults: scene from its file, roadmap from its cache, no traces as without ``--plot``/``--trace``); the
   report's ``real_time_factor`` (simulated seconds per wall second of simulation + control + replans, the first
   plan excluded) and its CPU-time twin. Median and min over the scenarios (each scenario's median of its runs).
2. Control cycle: the cost of every 1 ms cycle of a nominal flight (``Session.step``: the executive's cycle with
   the plant step, as every front runs it).
3. Push sweep: the scene's pick-and-place task with one push on link 4 (sideways, 0.1 s at 0.8 s) of increasing
   force, through ``execute`` in this process; per force the highest ladder rung used (none < absorb <
   reschedule < replan < stop), whether every window was met, MuJoCo contacts and the peak tracking error.

Each target is printed with "met" or "missed". Results: docs/benchmarks/executive.{csv,json,md,png}.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from argparse import Namespace
from dataclasses import replace
from pathlib import Path

import numpy as np

from ._common import DEFAULT_OUT

LEVELS = ["none", "absorb", "reschedule", "replan", "stop"]
RTF_MEDIAN_TARGET = 20.0  # x real time, through the CLI, median over the shipped scenarios
CYCLE_P99_TARGET_US = 1000.0  # a 1 kHz loop must close within its period
ABSORB_ENVELOPE_N = 40.0  # pushes up to this are absorbed: no replan, every window met (docs/reliability.md)
TASK = "pick_and_place"


def _cli_run(scene_path: Path, scenario: str, *, scene=None):
    """One run as ``chekhov run SCENE --scenario NAME --headless`` makes it, in this process (report, exit code)."""
    from ..headless.cli import execute

    args = Namespace(scene=scene_path, scenario=scenario, headless=True, report=None, plot=None, trace=False,
                     no_shortcut=False)
    report, _, code = execute(args, scene=scene)
    return report, code


def _cli_process(scene_path: Path, scenario: str, out_dir: Path):
    """One ``chekhov run SCENE --scenario NAME --headless --report`` in a fresh process, as a user starts it: its
    report. Runs in this long-lived process (every earlier Workbench's heap still around) measured lower: median
    13.0x at load ~3, against 17.7x and 20.6x from fresh processes at load 2-3.5 (not a controlled comparison)."""
    out = Path(out_dir) / f"{scenario}.json"
    proc = subprocess.run([sys.executable, "-m", "chekhov_app.cli", "run", str(scene_path), "--scenario", scenario,
                           "--headless", "--report", str(out)], capture_output=True, text=True)
    try:
        return json.loads(out.read_text())
    except (OSError, ValueError):
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        return {"outcome": "error", "error": f"exit {proc.returncode}, no report: {tail}"}


def _cycle_costs(scene, seconds: float):
    from ..executive.session import Session
    from ..workbench import Workbench

    wb = Workbench(scene)
    task = scene.task(TASK)
    session = Session.mujoco(wb, wb.nodes[wb.node_names[task.start]], trace_every=0)
    session.start([g.pose for g in task.goals], start=task.start)
    n = max(1, int(seconds / session.plant.dt_s))
    costs = np.empty(n)
    step = session.step
    for k in range(n):
        t = time.perf_counter()
        step()
        costs[k] = time.perf_counter() - t
    return costs, len(wb.nodes)


def run(scene_path: Path, *, repeats: int = 3, forces=(), scenarios=None, cycle_seconds: float = 3.0):
    """Measure; ``scenarios`` None: every shipped scenario of the scene that can start (not infeasible)."""
    from ..scene import Push, Scenario, load_scene

    scene = load_scene(scene_path)
    names = [s.name for s in scene.scenarios] if scenarios is None else list(scenarios)
    per: dict[str, list[float]] = {}
    per_cpu: dict[str, list[float]] = {}
    failed: dict[str, str] = {}
    load = [os.getloadavg()[0]]
    for _ in range(repeats):
        for name in names:
            with tempfile.TemporaryDirectory() as tmp:
                r = _cli_process(scene_path, name, Path(tmp))
            if r.get("error"):
                failed[name] = r["error"]
            elif r.get("real_time_factor"):  # an infeasible scenario never moves: no factor
                per.setdefault(name, []).append(float(r["real_time_factor"]))
                per_cpu.setdefault(name, []).append(float(r["cpu_real_time_factor"]))
    load.append(os.getloadavg()[0])
    rtf = {n: float(statistics.median(v)) for n, v in per.items()}
    rtf_cpu = {n: float(statistics.median(v)) for n, v in per_cpu.items()}
    costs, nodes = _cycle_costs(scene, cycle_seconds)
    rows = []
    for f in forces:
        ds = (Push(at_s=0.8, link=4, force_n=(0.0, float(f), 0.0), duration_s=0.1),) if f > 0 else ()
        sc = Scenario(f"push_{f:g}", TASK, "", ds)
        r, _ = _cli_run(scene_path, sc.name, scene=replace(scene, scenarios=(*scene.scenarios, sc)))
        if r.get("error"):
            failed[sc.name] = r["error"]
            continue
        e = r["escalations"]
        level = max([0] + [LEVELS.index(k) for k in ("absorb", "reschedule", "replan", "stop") if e[k] > 0])
        rows.append({"force_n": f, "highest_level": LEVELS[level], "absorb": e["absorb"], "reschedule": e["reschedule"],
                     "replan": e["replan"], "stop": e["stop"], "windows_met": all(g["met"] for g in r["goals"]),
                     "outcome": str(r["outcome"]), "contacts": r.get("contact_count", 0),
                     "max_tracking_error_rad": r["max_tracking_error_rad"], "real_time_factor": r["real_time_factor"]})
    vals, cpu_vals = list(rtf.values()), list(rtf_cpu.values())
    info = {"scene": Path(scene_path).name, "nodes": int(nodes), "repeats": repeats, "rtf_by_scenario": rtf,
            "rtf_runs": per, "rtf_median": float(np.median(vals)) if vals else None,
            "rtf_min": float(min(vals)) if vals else None, "failed": failed,
            "cpu_rtf_by_scenario": rtf_cpu, "cpu_rtf_median": float(np.median(cpu_vals)) if cpu_vals else None,
            "cpu_rtf_min": float(min(cpu_vals)) if cpu_vals else None, "load_average": load,
            "cycle_p50_us": float(np.percentile(costs, 50) * 1e6), "cycle_p99_us": float(np.percentile(costs, 99) * 1e6),
            "cycle_mean_us": float(costs.mean() * 1e6)}
    info["targets"] = targets(info, rows)
    return rows, info, costs


def targets(info, rows) -> list[dict]:
    """Each target with its measured value and "met" / "missed"."""
    out = []
    med = info["rtf_median"]
    out.append({"target": f"real-time factor through `chekhov run`, median over the scenarios >= {RTF_MEDIAN_TARGET:g}x",
                "value": "n/a" if med is None else f"{med:.1f}x",
                "status": "met" if med is not None and med >= RTF_MEDIAN_TARGET else "missed"})
    p99 = info["cycle_p99_us"]
    out.append({"target": f"control cycle p99 < {CYCLE_P99_TARGET_US:g} us (the 1 kHz period)", "value": f"{p99:.0f} us",
                "status": "met" if p99 < CYCLE_P99_TARGET_US else "missed"})
    light = [r for r in rows if r["force_n"] <= ABSORB_ENVELOPE_N]
    if light:
        ok = all(r["windows_met"] and r["replan"] == 0 and r["stop"] == 0 for r in light)
        out.append({"target": f"pushes <= {ABSORB_ENVELOPE_N:g} N absorbed: no replan or stop, every window met",
                    "value": f"{sum(r['windows_met'] and r['replan'] == 0 and r['stop'] == 0 for r in light)}"
                             f"/{len(light)} forces", "status": "met" if ok else "missed"})
    if info["failed"]:
        out.append({"target": "every run ends with a report without error", "value": f"{len(info['failed'])} failed",
                    "status": "missed"})
    return out


def write(rows, info, costs, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    fields = ["force_n", "highest_level", "absorb", "reschedule", "replan", "stop", "windows_met", "outcome", "contacts",
              "max_tracking_error_rad", "real_time_factor"]
    with open(out / "executive.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    (out / "executive.json").write_text(json.dumps({"info": info, "rows": rows}, indent=1, default=float))
    fig, ax = plt.subplots(1, 3, figsize=(17, 4))
    names = list(info["rtf_by_scenario"])
    ax[0].barh(names, [info["rtf_by_scenario"][n] for n in names])
    ax[0].axvline(RTF_MEDIAN_TARGET, color="r", lw=1)
    ax[0].set_xlabel("real-time factor through `chekhov run` [x]")
    ax[0].set_title(f"median {info['rtf_median'] or 0:.1f}x, min {info['rtf_min'] or 0:.1f}x (red: target)")
    fs = [r["force_n"] for r in rows]
    ax[1].plot(fs, [LEVELS.index(r["highest_level"]) for r in rows], "o-")
    for r in rows:
        if not r["windows_met"]:
            ax[1].plot(r["force_n"], LEVELS.index(r["highest_level"]), "rx", ms=10)
    ax[1].set_yticks(range(len(LEVELS)), LEVELS)
    ax[1].set_xlabel("push on link 4 for 0.1 s [N]")
    ax[1].set_title("highest ladder rung used (red x: a window missed)")
    ax[2].hist(costs * 1e6, bins=80, range=(0, float(np.percentile(costs, 99.5) * 1e6)))
    ax[2].set_xlabel("control cycle cost [us] (estimator + monitor + controller + MuJoCo step)")
    ax[2].set_title(f"p50 {info['cycle_p50_us']:.0f} us, p99 {info['cycle_p99_us']:.0f} us")
    fig.tight_layout()
    fig.savefig(out / "executive.png", dpi=110)
    plt.close(fig)
    (out / "executive.md").write_text(markdown(rows, info))


def markdown(rows, info) -> str:
    lines = [f"# Executive benchmark ({info['scene']}, {info['nodes']} nodes)", "",
             "Rerun: `chekhov bench executive`. Wall clock on this (shared, 2-core) machine.", "",
             "## Targets", "", "| target | measured | status |", "|---|---|---|"]
    lines += [f"| {t['target']} | {t['value']} | {t['status']} |" for t in info["targets"]]
    lines += ["", f"## Real-time factor as `chekhov run` gives it ({info['repeats']} runs per scenario)", "",
              "Each shipped scenario as `chekhov run SCENE --scenario NAME --headless --report r.json`, one fresh "
              "process per run, with its defaults: scene from its file, roadmap from its cache, no traces (kept only "
              "for `--plot` / `--trace`). The factor is the report's: simulation, control and every replan, not the "
              "first plan.", "",
              f"Median {info['rtf_median'] or 0:.1f}x, min {info['rtf_min'] or 0:.1f}x over "
              f"{len(info['rtf_by_scenario'])} scenarios (wall clock; load average "
              f"{info['load_average'][0]:.1f} before, {info['load_average'][1]:.1f} after, on 2 cores). "
              f"On CPU time, which the neighbours do not inflate: median {info['cpu_rtf_median'] or 0:.1f}x, "
              f"min {info['cpu_rtf_min'] or 0:.1f}x.", "",
              "| scenario | real-time factor (median) | runs | CPU-time factor |", "|---|---|---|---|"]
    for n, v in info["rtf_by_scenario"].items():
        lines.append(f"| {n} | {v:.1f}x | {', '.join(f'{x:.1f}' for x in info['rtf_runs'][n])} | "
                     f"{info['cpu_rtf_by_scenario'][n]:.1f}x |")
    for n, err in info["failed"].items():
        lines.append(f"| {n} | error: {err} | |")
    lines += ["", f"Control cycle (nominal flight): p50 {info['cycle_p50_us']:.0f} us, "
              f"p99 {info['cycle_p99_us']:.0f} us, mean {info['cycle_mean_us']:.0f} us.", ""]
    if rows:
        lines += ["## Push envelope (link 4, sideways, 0.1 s at 0.8 s)", "",
                  "| push N | highest rung | absorb | reschedule | replan | stop | windows met | outcome | contacts | "
                  "max tracking error rad | real-time factor |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            lines.append(f"| {r['force_n']:g} | {r['highest_level']} | {r['absorb']} | {r['reschedule']} | {r['replan']} | "
                         f"{r['stop']} | {'yes' if r['windows_met'] else 'NO'} | {r['outcome']} | {r['contacts']} | "
                         f"{r['max_tracking_error_rad']:.3f} | {r['real_time_factor']:.1f}x |")
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    from ..cli import DEFAULT_SCENE

    ap = argparse.ArgumentParser(prog="chekhov bench executive", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", nargs="?", type=Path, default=DEFAULT_SCENE)
    ap.add_argument("--repeats", type=int, default=3, help="runs per scenario (the factor is their median)")
    ap.add_argument("--scenarios", default=None, help="comma-separated scenario names (default: all the scene's)")
    ap.add_argument("--forces", default="0,10,20,40,60,80,100,130,160,200")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--quick", action="store_true", help="1 run per scenario, forces 0 and 40 N")
    a = ap.parse_args(argv)
    if a.repeats < 1:
        ap.error(f"--repeats: expected >= 1, got {a.repeats}")
    try:
        forces = [0.0, 40.0] if a.quick else [float(x) for x in a.forces.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--forces: expected comma-separated newtons, got {a.forces!r}")
    rows, info, costs = run(a.scene, repeats=1 if a.quick else a.repeats, forces=forces,
                            scenarios=a.scenarios.split(",") if a.scenarios else None)
    write(rows, info, costs, a.out)
    print((a.out / "executive.md").read_text())
    return 0

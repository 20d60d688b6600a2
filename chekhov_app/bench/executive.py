"""Executive benchmark: real-time factor, control-cycle cost, and the push-magnitude envelope of the ladder.

1. Nominal task runs (``--repeats``): simulated seconds per wall second of simulation + control (the first plan
   excluded), and the cost of every 1 ms cycle (p50 / p99, timed around ``Executive.step`` and the plant step).
2. Push sweep: the scene's pick-and-place task with one push on link 4 (sideways, 0.1 s at 0.8 s) of increasing
   force; per force the highest ladder rung used (none < absorb < reschedule < replan < stop), whether every
   window was met, MuJoCo contacts and the peak tracking error. Results: docs/benchmarks/executive.{csv,json,md,png}.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ._common import DEFAULT_OUT

LEVELS = ["none", "absorb", "reschedule", "replan", "stop"]


def _run_scenario(scene, wb, scenario_name):
    """A headless run without traces (the report carries the real-time factor)."""
    from ..headless.runner import RunSpec, run

    report, ex = run(scene, RunSpec(scenario=scenario_name, trace_every=0), workbench=wb)
    return report, ex


def _cycle_costs(scene, wb, seconds: float = 3.0):
    from ..executive.executive import Executive
    from ..sim import Plant

    task = scene.task("pick_and_place")
    plant = Plant(wb.robot, wb.scene)
    q0 = wb.nodes[wb.node_names[task.start]]
    plant.reset(q0)
    wb.current_q = q0.copy()
    ex = Executive(wb, plant, trace_every=0)
    ex.start([g.pose for g in task.goals], start=task.start)
    n = int(seconds / plant.dt_s)
    costs = np.empty(n)
    for k in range(n):
        t = time.perf_counter()
        ex.step()
        costs[k] = time.perf_counter() - t
    return costs


def run(scene, *, repeats, forces, cache_dir):
    from ..scene import Push, Scenario
    from ..workbench import Workbench

    wb = Workbench(scene, cache_dir=cache_dir)
    rm = wb.roadmap
    rtf = []
    for _ in range(repeats):
        r, _ = _run_scenario(scene, Workbench(scene, roadmap=rm), "nominal")
        rtf.append(r["real_time_factor"])
    costs = _cycle_costs(scene, Workbench(scene, roadmap=rm))
    rows = []
    for f in forces:
        ds = (Push(at_s=0.8, link=4, force_n=(0.0, float(f), 0.0), duration_s=0.1),) if f > 0 else ()
        sc = Scenario(f"push_{f:g}", "pick_and_place", "", ds)
        s2 = replace(scene, scenarios=(*scene.scenarios, sc))
        r, _ = _run_scenario(s2, Workbench(s2, roadmap=rm), sc.name)
        e = r["escalations"]
        level = max([0] + [LEVELS.index(k) for k in ("absorb", "reschedule", "replan", "stop") if e[k] > 0])
        rows.append({"force_n": f, "highest_level": LEVELS[level], "absorb": e["absorb"], "reschedule": e["reschedule"],
                     "replan": e["replan"], "stop": e["stop"], "windows_met": all(g["met"] for g in r["goals"]),
                     "outcome": r["outcome"], "contacts": r.get("contact_count", 0),
                     "max_tracking_error_rad": r["max_tracking_error_rad"], "real_time_factor": r["real_time_factor"]})
    info = {"nodes": int(len(wb.nodes)), "rtf": rtf, "rtf_median": float(np.median(rtf)),
            "cycle_p50_us": float(np.percentile(costs, 50) * 1e6), "cycle_p99_us": float(np.percentile(costs, 99) * 1e6),
            "cycle_mean_us": float(costs.mean() * 1e6)}
    return rows, info, costs


def write(rows, info, costs, out: Path, scene_name: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    with open(out / "executive.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (out / "executive.json").write_text(json.dumps({"info": info, "rows": rows}, indent=1, default=float))
    fig, ax = plt.subplots(1, 2, figsize=(12, 4))
    fs = [r["force_n"] for r in rows]
    ax[0].plot(fs, [LEVELS.index(r["highest_level"]) for r in rows], "o-")
    for r in rows:
        if not r["windows_met"]:
            ax[0].plot(r["force_n"], LEVELS.index(r["highest_level"]), "rx", ms=10)
    ax[0].set_yticks(range(len(LEVELS)), LEVELS)
    ax[0].set_xlabel("push on link 4 for 0.1 s [N]")
    ax[0].set_title("highest ladder rung used (red x: a window missed)")
    ax[1].hist(costs * 1e6, bins=80, range=(0, float(np.percentile(costs, 99.5) * 1e6)))
    ax[1].set_xlabel("control cycle cost [us] (estimator + monitor + controller + MuJoCo step)")
    ax[1].set_title(f"p50 {info['cycle_p50_us']:.0f} us, p99 {info['cycle_p99_us']:.0f} us")
    fig.tight_layout()
    fig.savefig(out / "executive.png", dpi=110)
    plt.close(fig)
    lines = [f"# Executive benchmark ({scene_name}, {info['nodes']} nodes)", "",
             "Rerun: `chekhov bench executive`. Wall clock on this (shared, 2-core) machine.", "",
             f"Real-time factor, nominal pick-and-place, simulation + control at 1 kHz: median {info['rtf_median']:.1f}x "
             f"(runs: {', '.join(f'{x:.1f}' for x in info['rtf'])}; target >= 20x).",
             f"Control cycle: p50 {info['cycle_p50_us']:.0f} us, p99 {info['cycle_p99_us']:.0f} us, mean {info['cycle_mean_us']:.0f} us.", "",
             "| push N | highest rung | absorb | reschedule | replan | stop | windows met | outcome | contacts | max tracking error rad |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['force_n']:g} | {r['highest_level']} | {r['absorb']} | {r['reschedule']} | {r['replan']} | {r['stop']} | "
                     f"{'yes' if r['windows_met'] else 'NO'} | {r['outcome']} | {r['contacts']} | {r['max_tracking_error_rad']:.3f} |")
    (out / "executive.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str]) -> int:
    from ..cli import DEFAULT_SCENE
    from ..scene import load_scene

    ap = argparse.ArgumentParser(prog="chekhov bench executive", description=__doc__)
    ap.add_argument("scene", nargs="?", type=Path, default=DEFAULT_SCENE)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--forces", default="0,10,20,40,60,80,100,130,160,200")
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    scene = load_scene(a.scene)
    forces = [0.0, 40.0] if a.quick else [float(x) for x in a.forces.split(",")]
    rows, info, costs = run(scene, repeats=1 if a.quick else a.repeats, forces=forces, cache_dir=a.cache_dir)
    write(rows, info, costs, a.out, a.scene.name)
    print((a.out / "executive.md").read_text())
    return 0

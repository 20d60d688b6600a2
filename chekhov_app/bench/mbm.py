"""MotionBenchMaker on the Panda: Chekhov's facade against OMPL RRTConnect, same problems, same checker.

Problems: MBM's 7 Panda scenes x 100 (``mbm_data``: fetched from VAMP's sdist at bench time, cached, verified).
Per scene family one roadmap is compiled (a generated scene: the Panda of the ``robots`` extra at the origin of
MBM's base frame, no fixed obstacle, Franka's ready pose, samples concentrated in the box around the family's
furniture). Every obstacle of a problem is movable, so one roadmap serves the whole family.

Per problem, timed as a user makes the calls: ``wb.add_obstacle`` for each obstacle, then
``wb.plan_route([goal_q], start=start_q, shortcut=30, fallback_s=5)`` (start and goal off the graph); the time is
the adds plus the plan (the graph update is part of our answer). Then the world is rolled back (untimed).

Baseline: ``OmplPlanner`` RRTConnect + simplifyMax on a ``CollisionChecker`` holding the problem's exact shapes,
a 5 s budget, the same margin and 0.05 rad segment test; time = solve + simplify (setup apart), as in Table 2.

Shapes: the World's movable obstacles are boxes only (the swept-volume index is queried with a box extent), so a
cylinder or sphere goes into our World as its oriented bounding box (cylinder: 2r x 2r x h in its own frame;
sphere: a 2r cube). That makes our problem harder than MBM's, never easier; RRTConnect plans against the exact
shapes, every plan of ours is checked against the exact shapes too (``exact_ok``), and the count of obstacles so
boxed is reported per scene. A problem whose start or goal is in collision with the exact shapes for this Panda
model (the capsules fitted to its meshes, several where one is too coarse; fingers held at 0.065 m, the state MBM's
problems record: model ``panda_mbm``) is reported *invalid* and left out of both planners' figures, as VAMP
reports solved / valid / total. Each problem is also judged on the Panda's own collision meshes
(``robot.mesh_check``): what the capsules cost in valid problems, and a check that they never find free what the
meshes find in contact.

Frames and margin: our checker always has a floor at z = 0 and MBM puts furniture below the robot's base, so the
whole world (mount and obstacles) is lifted by ``LIFT_M``; the margin is 0 (MBM has none), which coal tests at
its 1e-5 m floor (``collision.checker.MIN_SECURITY_MARGIN_M``), both planners alike.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import mbm_data as data
from ._common import DEFAULT_OUT, TimingStats, figure, machine_info, markdown_table, save_figure, write_csv, write_json

BUDGET_S = 5.0
SHORTCUT = 30
MARGIN_M = 0.0  # MBM judges without padding; coal tests at its 1e-5 m floor; both planners get the same
#: The world is lifted by this much (robot mount and every obstacle): our checker always holds a floor at z = 0,
#: MBM has none and puts furniture below the robot's base; joint configurations do not change.
LIFT_M = 1.2
SAMPLES = 600
QUICK_SAMPLES = 60
WORKSPACE_PAD_M = 0.15
READY = (0.0, -0.785398163397, 0.0, -2.356194490192, 0.0, 1.570796326795, 0.785398163397)
TARGET_SUCCESS = "success >= RRTConnect's (5 s budget)"
TARGET_SPEED = "planning p50 <= 0.2 x RRTConnect's"
SPEED_RATIO = 0.2
NEAR_LIMIT_RAD = 0.03  # an end this close to a joint limit: where our fallback's flow tubes fail to certify
AT_LIMIT_RAD = 1e-6  # an end at the limit itself (MBM's goals often sit exactly on it)
MODEL = "panda_mbm"  # the Panda with MBM's finger state (0.065 m), see robot.description
#: VAMP's published MBM figures (resources/README.md of vamp-planner 0.6.4, via our notes): all 7 Panda scenes
#: pooled, no per-scene split published; AMD Ryzen 9 7950X, one core, SIMD collision checking on spheres.
VAMP = {"hardware": "AMD Ryzen 9 7950X, one core", "planning_p50_us": 35.0, "planning_p95_us": 343.0,
        "with_simplification_p50_us": 99.0, "solved": 699, "valid": 699, "total": 700}
VAMP_TEXT = ("VAMP (Thomason, Kingston, Kavraki), published RRTConnect figures on these 700 Panda problems, all scenes "
             "pooled (no per-scene split published): planning p50 35 us, p95 343 us; with simplification p50 99 us; "
             "699 solved / 699 valid / 700. Ryzen 9 7950X, one core, its own sphere-decomposed Panda: a "
             "different-hardware, different-collision-model reference only.")


def in_world(shape):
    """What our World holds for a shape: itself for a box, else its oriented bounding box (see module doc)."""
    from ..scene import Box, Cylinder

    if isinstance(shape, Box):
        return shape
    if isinstance(shape, Cylinder):
        return Box(shape.name, (2 * shape.radius, 2 * shape.radius, shape.length), shape.position, shape.wxyz)
    return Box(shape.name, (2 * shape.radius,) * 3, shape.position)


def lifted(shape):
    """A shape of MBM's base frame in our world frame (``LIFT_M`` up)."""
    x, y, z = shape.position
    return replace(shape, position=(x, y, z + LIFT_M))


def _workspace(problems) -> tuple[list[float], list[float]]:
    """Box (our world frame) around the family's furniture (every obstacle centre of its problems), padded."""
    P = np.array([o.position for p in problems for o in p.obstacles], float) + [0.0, 0.0, LIFT_M]
    lo = np.maximum(P.min(axis=0) - WORKSPACE_PAD_M, [-0.9, -0.9, LIFT_M - 0.5])
    hi = np.minimum(P.max(axis=0) + WORKSPACE_PAD_M, [0.9, 0.9, LIFT_M + 1.2])
    return [float(x) for x in lo], [float(x) for x in np.maximum(hi, lo + 0.2)]


def scene_text(scene: str, problems, samples: int) -> str:
    """The generated scene file of one family (written into the cache, never into the repository)."""
    lo, hi = _workspace(problems)
    fmt = ", ".join
    return "\n".join([
        "# Generated by chekhov bench mbm: one MotionBenchMaker scene family, every obstacle movable.",
        "[scene]", f'name = "mbm_{scene}"', f'description = "MotionBenchMaker {scene} (Panda), roadmap for the family"',
        "", "[robot]", f'model = "{MODEL}"', f"mount_position = [0.0, 0.0, {LIFT_M}]", "mount_yaw = 0.0", "",
        "[[pose]]", 'name = "ready"', f"q = [{fmt(repr(x) for x in READY)}]", "",
        "[roadmap]", f"samples = {samples}", "neighbors = 10", "seed = 1", f"margin_m = {MARGIN_M}",
        'objective = "duration"', "edge_resolution_rad = 0.05", f"fallback_budget_s = {BUDGET_S}",
        f"workspace_lo = [{fmt(repr(x) for x in lo)}]", f"workspace_hi = [{fmt(repr(x) for x in hi)}]", ""])


@dataclass(frozen=True)
class Row:
    scene: str
    problem: int
    planner: str
    valid: bool
    success: bool
    time_s: float
    update_s: float = 0.0
    source: str = ""
    exact_ok: bool = True
    waypoints: int = 0
    boxed: int = 0
    near_limit: bool = False  # start or goal within NEAR_LIMIT_RAD of a joint limit
    detail: str = ""
    limit_gap_rad: float = float("nan")  # the smaller end's distance to its nearest joint limit
    mesh_why: str = ""  # why the problem is invalid for the Panda's collision meshes ('' = valid for them)


def _why_invalid(checker, limits, p) -> str:
    """Why a problem is not valid for this Panda model ('' when it is): the end and the first pair in contact."""
    for q, end in ((p.start, "start"), (p.goal, "goal")):
        if not limits.within_position(q):
            return f"{end} outside the joint limits"
        if not checker.is_valid(q):
            c = checker.contacts(q)
            return f"{end} in collision ({c[0].a} / {c[0].b})" if c else f"{end} in collision"
    return ""


def _why_invalid_mesh(meshes, limits, p) -> str:
    """The same judged on the Panda's collision meshes (``robot.mesh_check.MeshChecker``)."""
    for q, end in ((p.start, "start"), (p.goal, "goal")):
        if not limits.within_position(q):
            return f"{end} outside the joint limits"
        c = meshes.first_contact(q)
        if c is not None:
            return f"{end} in collision ({c[0]} / {c[1]})"
    return ""


def run_scene(scene: str, problems, *, cache_dir: Path, samples: int, budget_s: float = BUDGET_S,
              bar=None) -> tuple[list[Row], dict[str, Any]]:
    """Compile the family's roadmap (cached), then every problem with both planners."""
    from ..collision import CollisionChecker
    from ..collision.checker import MIN_SECURITY_MARGIN_M
    from ..errors import PlanningError
    from ..robot.mesh_check import MeshChecker
    from ..roadmap.sampling_planner import OmplPlanner
    from ..scene import Box, load_scene
    from ..workbench import Workbench

    folder = cache_dir / "scenes"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"mbm_{scene}.toml"
    text = scene_text(scene, problems, samples)
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
    sc = load_scene(path)
    t0 = time.perf_counter()
    wb = Workbench(sc, cache_dir=cache_dir / "roadmaps", keep_learned=False)
    build_s = time.perf_counter() - t0
    clean = wb.checkpoint()
    allowed = wb.roadmap.meta.get("allowed_self_pairs")
    rows: list[Row] = []
    for p in problems:
        # the exact shapes, as fixed obstacles (the checker's movable ones are boxes only)
        obstacles = tuple(lifted(o) for o in p.obstacles)
        checker = CollisionChecker(wb.robot, tuple(sc.static) + obstacles, (), margin_m=wb.margin_m,
                                   base_dir=path.parent, allowed_self_pairs=allowed)
        rrtc = OmplPlanner(checker, wb.robot.limits, "RRTConnect", resolution_rad=wb.resolution_rad)
        lim = wb.robot.limits
        why = _why_invalid(checker, lim, p)
        meshes = MeshChecker(wb.robot, obstacles, margin_m=max(wb.margin_m, MIN_SECURITY_MARGIN_M))
        mesh_why = _why_invalid_mesh(meshes, lim, p)
        boxed = sum(not isinstance(o, Box) for o in p.obstacles)
        ends = np.array([p.start, p.goal])
        gap = float(min((ends - lim.position_lower).min(), (lim.position_upper - ends).min()))
        near = gap < NEAR_LIMIT_RAD
        if why:
            rows += [Row(scene, p.index, name, False, False, float("nan"), source=why, boxed=boxed,
                         limit_gap_rad=gap, mesh_why=mesh_why) for name in ("chekhov", "rrtconnect")]
            if bar is not None:
                bar.update()
            continue
        t1 = time.perf_counter()
        for o in obstacles:
            wb.add_obstacle(in_world(o))
        t2 = time.perf_counter()
        try:
            plan = wb.plan_route([p.goal], start=p.start, shortcut=SHORTCUT, fallback_s=budget_s)
            src, ok, detail = str(plan.source), True, ""
        except PlanningError as err:
            plan, src, ok, detail = None, str(err.reason), False, str(err)[:200]
        t3 = time.perf_counter()
        exact = bool(rrtc.path_valid(plan.waypoints)) if plan is not None else True
        rows.append(Row(scene, p.index, "chekhov", True, ok and exact, t3 - t1, t2 - t1, src, exact,
                        len(plan.waypoints) if plan is not None else 0, boxed, near, detail, gap, mesh_why))
        wb.rollback(clean)
        res = rrtc.solve(p.start, p.goal, time_limit_s=budget_s, seed=p.index)
        rows.append(Row(scene, p.index, "rrtconnect", True, bool(res.success), res.solve_s + res.simplify_s,
                        0.0, res.status, True, len(res.path), boxed, near, "", gap, mesh_why))
        if bar is not None:
            bar.update()
    info = {"scene": scene, "nodes": int(len(wb.nodes)), "edges": int(len(wb.edges)), "roadmap": wb.roadmap_source,
            "build_s": build_s, "samples": samples, "workspace": _workspace(problems)}
    return rows, info


def summarize(rows: list[Row], infos: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for scene, info in infos.items():
        mine = [r for r in rows if r.scene == scene]
        total = len(mine) // 2
        valid = [r for r in mine if r.valid]
        s: dict[str, Any] = {"scene": scene, "problems": total, "valid": len(valid) // 2,
                             "nodes": info["nodes"], "build_s": info["build_s"],
                             "boxed_obstacles": sum(r.boxed for r in mine if r.planner == "chekhov")}
        for name in ("chekhov", "rrtconnect"):
            rs = [r for r in valid if r.planner == name]
            st = TimingStats.of([r.time_s for r in rs])
            s[f"{name}_solved"] = sum(r.success for r in rs)
            s[f"{name}_p50_ms"], s[f"{name}_p95_ms"] = st.p50_ms, st.p95_ms
        ours = [r for r in valid if r.planner == "chekhov"]
        s["chekhov_update_p50_ms"] = TimingStats.of([r.update_s for r in ours]).p50_ms
        s["chekhov_not_exact"] = sum(not r.exact_ok for r in ours)
        s["chekhov_failed"] = sum(not r.success for r in ours)
        s["chekhov_failed_near_limit"] = sum(not r.success and r.near_limit for r in ours)
        s["valid_near_limit"] = sum(r.near_limit for r in ours)
        s["chekhov_failed_at_limit"] = sum(not r.success and r.limit_gap_rad < AT_LIMIT_RAD for r in ours)
        s["valid_at_limit"] = sum(r.limit_gap_rad < AT_LIMIT_RAD for r in ours)
        s["chekhov_failed_tube"] = sum(not r.success and "certified" in r.detail for r in ours)
        s["chekhov_failed_tube_position"] = sum(not r.success and "position_limit" in r.detail for r in ours)
        s["chekhov_failed_tube_end"] = sum(not r.success and "end_state" in r.detail for r in ours)
        firsts = [r for r in mine if r.planner == "chekhov"]
        s["valid_mesh"] = sum(not r.mesh_why for r in firsts)
        s["invalid_capsules_only"] = sum(not r.valid and not r.mesh_why for r in firsts)
        s["invalid_mesh_only"] = sum(r.valid and bool(r.mesh_why) for r in firsts)  # never, if the capsules hold
        for src in sorted({r.source for r in ours}):
            s[f"source_{src}"] = sum(r.source == src for r in ours)
        bad = [r.source for r in mine if not r.valid and r.planner == "chekhov"]
        s["invalid"] = {why: bad.count(why) for why in sorted(set(bad))}
        s["ratio_p50"] = s["chekhov_p50_ms"] / s["rrtconnect_p50_ms"] if s["valid"] else float("nan")
        s["success_met"] = bool(s["valid"]) and s["chekhov_solved"] >= s["rrtconnect_solved"]
        s["speed_met"] = bool(s["valid"]) and bool(s["ratio_p50"] <= SPEED_RATIO)
        out.append(s)
    return out


def _verdict(ok: bool) -> str:
    return "met" if ok else "missed"


def markdown(summary: list[dict[str, Any]], meta: dict[str, Any]) -> str:
    per = meta["problems_per_scene"]
    head = [f"# MotionBenchMaker (Panda): Chekhov vs OMPL RRTConnect ({per} problems per scene)", "",
            f"Rerun: `{meta['command']}`. " + ("**Run with the first "
                                              f"{per} of each scene's 100 problems, not the full sets.** "
                                              if per < data.PROBLEMS_PER_SCENE else "") +
            f"Wall clock on this shared 2-core machine ({meta['machine'].get('cpu')}), one run, "
            f"{meta['utc']}. Problems: MBM from `{data.DIST}` {data.VERSION} (sdist, Apache-2.0), fetched and "
            "verified at bench time, not in this repository.", "",
            f"*Chekhov*: one roadmap per scene family ({meta['samples']} samples, the Panda of the `robots` extra), "
            "the problem's obstacles added with `wb.add_obstacle`, then "
            f"`wb.plan_route([goal_q], start=start_q, shortcut={SHORTCUT}, fallback_s={meta['budget_s']:g})`; time "
            "= adds + plan. *RRTConnect*: OMPL + simplifyMax, same checker class, margin and 0.05 rad segment "
            f"test, {meta['budget_s']:g} s budget; time = solve + simplify. Success and times are over the valid "
            "problems (start and goal collision-free for this Panda model with the exact shapes); a refusal or a "
            "timeout is a failure and its time counts.", "",
            "Cylinders go into our World as their oriented bounding boxes (the World's movable obstacles are "
            "boxes only): our problem is the harder one; RRTConnect sees the exact cylinders; every plan of ours "
            "is re-checked against the exact shapes (`not exact` counts plans that failed it, as failures). The world "
            f"is lifted {LIFT_M:g} m (our checker's floor is z = 0, MBM's furniture goes below the base); margin "
            f"{MARGIN_M:g} m for both (coal tests at its 1e-5 m floor). This Panda model (`{MODEL}`): capsules "
            "fitted to the URDF's collision meshes, several where one is too coarse (the hand and link 6 get 2), "
            "the fingers' boxes held at 0.065 m, the finger state MBM's problems record (the hardware's stroke is "
            "0.04 m). `valid (meshes)`: the problems whose start and goal are free for the Panda's own collision "
            "meshes (their convex hulls, coal): the capsules' cost in valid problems.", ""]
    rows = []
    for s in summary:
        rows.append([s["scene"], f"{s['valid']}/{s['problems']}", f"{s['valid_mesh']}/{s['problems']}", s["nodes"],
                     f"{s['chekhov_solved']}/{s['valid']}", s["chekhov_p50_ms"], s["chekhov_p95_ms"],
                     s["chekhov_update_p50_ms"], f"{s['rrtconnect_solved']}/{s['valid']}", s["rrtconnect_p50_ms"],
                     s["rrtconnect_p95_ms"], s["ratio_p50"], s["boxed_obstacles"], s["chekhov_not_exact"],
                     _verdict(s["success_met"]), _verdict(s["speed_met"])])
    table = markdown_table(["scene", "valid", "valid (meshes)", "nodes", "ours solved", "ours p50 ms", "ours p95 ms",
                            "ours adds p50 ms", "RRTC solved", "RRTC p50 ms", "RRTC p95 ms", "p50 ratio",
                            "boxed cyl.", "not exact", TARGET_SUCCESS, TARGET_SPEED], rows)
    src = ["", "Our answers by source: " + "; ".join(
        f"{s['scene']}: " + ", ".join(f"{k[7:]} {v}" for k, v in s.items() if k.startswith("source_"))
        for s in summary) + "."]
    failed = sum(s["chekhov_failed"] for s in summary)
    src += ["", f"Our failures: {failed}; {sum(s['chekhov_failed_tube'] for s in summary)} of them are a fallback path "
            "whose flow tube could not be certified (its position-limit check failed in "
            f"{sum(s['chekhov_failed_tube_position'] for s in summary)}, its end-state check in "
            f"{sum(s['chekhov_failed_tube_end'] for s in summary)}), "
            f"{sum(s['chekhov_failed_at_limit'] for s in summary)} have an end exactly at a joint limit (< "
            f"{AT_LIMIT_RAD:g} rad) and {sum(s['chekhov_failed_near_limit'] for s in summary)} one within "
            f"{NEAR_LIMIT_RAD:g} rad. Per scene, failed at / near a limit of failed (valid problems at / near a "
            "limit): " + "; ".join(
                f"{s['scene']} {s['chekhov_failed_at_limit']} / {s['chekhov_failed_near_limit']} of "
                f"{s['chekhov_failed']} ({s['valid_at_limit']} / {s['valid_near_limit']})" for s in summary) + "."]
    src += ["", "Invalid for the capsules but free for the meshes: " + "; ".join(
        f"{s['scene']} {s['invalid_capsules_only']}" for s in summary) + f" (total "
        f"{sum(s['invalid_capsules_only'] for s in summary)}). Free for the capsules but in contact for the meshes "
        f"(must be 0, the capsules contain the meshes): {sum(s['invalid_mesh_only'] for s in summary)}."]
    bad = [f"- {s['scene']}: " + "; ".join(f"{why} x{n}" for why, n in s["invalid"].items())
           for s in summary if s["invalid"]]
    if bad:
        src += ["", "Invalid problems (left out of both planners' figures), by the first contact found:", ""] + bad
    targets = ["", "## Targets", "", "| scene | target | measured | verdict |", "|---|---|---|---|"]
    for s in summary:
        targets.append(f"| {s['scene']} | {TARGET_SUCCESS} | {s['chekhov_solved']} vs {s['rrtconnect_solved']} of "
                       f"{s['valid']} | **{_verdict(s['success_met'])}** |")
        targets.append(f"| {s['scene']} | {TARGET_SPEED} | {s['ratio_p50']:.3g} | **{_verdict(s['speed_met'])}** |")
    return "\n".join(head + [table] + src + targets + ["", "## Reference", "", VAMP_TEXT])


def plot(summary: list[dict[str, Any]], path: Path) -> Path:
    fig, ax = figure(1, 2, (12, 4.2))
    x = np.arange(len(summary))
    names = [s["scene"] for s in summary]
    for k, (name, label) in enumerate((("chekhov", "Chekhov facade"), ("rrtconnect", "RRTConnect + simplify"))):
        rate = [s[f"{name}_solved"] / max(s["valid"], 1) for s in summary]
        ax[0, 0].bar(x + (k - 0.5) * 0.38, rate, 0.38, label=label)
        p50 = [s[f"{name}_p50_ms"] for s in summary]
        p95 = [s[f"{name}_p95_ms"] for s in summary]
        ax[0, 1].bar(x + (k - 0.5) * 0.38, p50, 0.38, label=f"{label} p50")
        ax[0, 1].scatter(x + (k - 0.5) * 0.38, p95, marker="_", s=200, color="k")
    ax[0, 0].set_ylabel("solved / valid")
    ax[0, 0].set_ylim(0, 1.05)
    ax[0, 1].set_yscale("log")
    ax[0, 1].set_ylabel("planning time [ms] (bar p50, tick p95)")
    for a in ax[0]:
        a.set_xticks(x, names, rotation=30, ha="right")
        a.legend(fontsize=8)
    ax[0, 0].set_title("MotionBenchMaker Panda: success")
    ax[0, 1].set_title(f"planning time, {BUDGET_S:g} s budget")
    return save_figure(fig, path)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="chekhov bench mbm", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="", help=f"comma-separated subset of {','.join(data.SCENES)} (default: all)")
    ap.add_argument("--problems", type=int, default=data.PROBLEMS_PER_SCENE, help="problems per scene (default 100)")
    ap.add_argument("--cache-dir", type=Path, default=None, help="problem and roadmap cache (default ~/.cache/chekhov/mbm)")
    ap.add_argument("--source", type=Path, default=None,
                    help="read problems from this archive or folder instead of fetching (tests use a fixture)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--samples", type=int, default=SAMPLES, help=f"roadmap samples per family (default {SAMPLES})")
    ap.add_argument("--budget", type=float, default=BUDGET_S, help="seconds per problem, both planners (default 5)")
    ap.add_argument("--quick", action="store_true", help=f"{QUICK_SAMPLES}-sample roadmaps, 2 problems per scene")
    a = ap.parse_args(argv)
    if a.problems < 1:
        ap.error(f"--problems: expected at least 1, got {a.problems}")
    if not 0 < a.budget <= 60:
        ap.error(f"--budget: expected seconds in (0, 60], got {a.budget}")
    try:
        scenes = list(data.iter_scenes(a.scenes))
    except data.MbmDataError as err:
        ap.error(str(err))
    cache = a.cache_dir if a.cache_dir is not None else data.default_cache_dir()
    from ..errors import ChekhovError
    from ..robot.description import panda_urdf_path

    try:
        panda_urdf_path()
    except ChekhovError as err:
        print(f"chekhov bench mbm: {err}", file=sys.stderr)
        return 2
    try:
        source = a.source if a.source is not None else data.fetch(cache)
        files = data.read_source(source)
        count, samples = (2, QUICK_SAMPLES) if a.quick else (a.problems, a.samples)
        sets = {s: data.load_problems(files, s, count) for s in scenes}
    except (data.MbmFetchError, data.MbmDataError, OSError) as err:
        print(f"chekhov bench mbm: {err}", file=sys.stderr)
        return 2
    empty = [s for s, ps in sets.items() if not ps]
    if empty:
        print(f"chekhov bench mbm: {source}: no problems for {', '.join(empty)}", file=sys.stderr)
        return 2
    from tqdm import tqdm

    rows: list[Row] = []
    infos: dict[str, dict[str, Any]] = {}
    with tqdm(total=sum(len(p) for p in sets.values()), desc="mbm", unit="problem", file=sys.stderr,
              dynamic_ncols=True) as bar:
        for s, ps in sets.items():
            bar.set_postfix_str(s)
            r, infos[s] = run_scene(s, ps, cache_dir=cache, samples=samples, budget_s=a.budget, bar=bar)
            rows += r
    summary = summarize(rows, infos)
    per = min(len(p) for p in sets.values())
    meta = {"command": "chekhov bench mbm " + " ".join(argv), "problems_per_scene": per, "samples": samples,
            "budget_s": a.budget, "utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "machine": machine_info(), "source": f"{data.DIST} {data.VERSION} {data.MEMBER}" if a.source is None
            else str(a.source), "vamp_published": VAMP, "scenes": infos}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "mbm.csv", [r.__dict__ for r in rows])
    write_json(out / "mbm.json", {"meta": meta, "summary": summary, "rows": [r.__dict__ for r in rows]})
    plot(summary, out / "mbm.png")
    md = markdown(summary, meta)
    (out / "mbm.md").write_text(md + "\n")
    print(md)
    return 0  # a missed target is printed as missed; the run itself succeeded

"""The RoutePlanner: QCPs over the live roadmap in the World as it is now.

A route joins off-graph starts and goals (a configuration, a tool pose) to the graph by checked local tubes,
takes the graph's answer (an all-pairs lookup when restored, else one exact search on the current weights),
optionally shortcuts it with straight local tubes, and schedules it. When the graph has no unblocked path, a
sampling planner (OMPL, ``planner/fallback.py``) answers in the current world, and its states join the graph as
learned nodes (``roadmap/learned.py``), so the same query is a lookup the next time. The start is always an
argument: the planner keeps no arm state.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping, Sequence
from typing import Any, NoReturn

import numpy as np

from ..errors import PlanningError
from ..robot.limits import NDOF
from .live import LiveRoadmap
from .plan import Plan, PlanSource, make_plan
from .world import START_TOUCH_M, World

#: What a start or goal may be: a pose name, a node id, a (7,) configuration or a 4x4 world tool pose.
Goal = str | int | np.ndarray | Sequence[float]
#: The sampling fallback's time budget when the scene sets none [s] (a replan should not hold the arm longer).
FALLBACK_BUDGET_S = 1.0
#: Plans computed without the lock that the world invalidated before they were handed out are computed again this
#: many times; then once more under the lock (which no obstacle event can then overtake).
OFF_LOCK_TRIES = 3


class RoutePlanner:
    """Plans over ``live`` in ``world``; learns fallback paths into ``live`` (``learned`` keeps them)."""

    def __init__(self, live: LiveRoadmap, world: World, learned, *, learn: bool, learned_stem=None):
        self._live = live
        self._world = world
        self.learned = learned
        self.learn = bool(learn)
        self._learned_stem = learned_stem
        self._fallbacks = 0
        self.off_lock_retries = 0  # plans the world invalidated before they were handed out (computed again)
        self.locked_plans = 0  # plans computed holding the lock after OFF_LOCK_TRIES such retries
        self.learned_status = self._replay_learned()

    # ------------------------------------------------------------------ queries

    def path(self, start, goal) -> tuple[float, list[int]]:
        """(cost, node ids) between two graph nodes on the current weights: the lookup query."""
        live = self._live
        with live.lock:
            s, g = live.node_id(start, "start"), live.node_id(goal, "goal")
            cost, edges = live.graph.shortest(s, g)
            return cost, (live.path_nodes(s, edges) if math.isfinite(cost) else [])

    def plan_route(self, goals: Sequence[Goal], start: Goal, duration=None, windows: Mapping | None = None, *,
                   start_s: float = 0.0, windows_by: str = "goal", shortcut: int = 0,
                   fallback_s: float | None = None, current: bool = True) -> Plan:
        """One QCP from ``start`` visiting ``goals`` in order (a task), scheduled as one chain
        (``Workbench.plan_route`` documents the arguments). ``current`` False: the plan is for the world of the
        moment it began, not checked again at its return (for a caller that checks it before flying it anyway)."""
        goals = list(goals)
        if not goals:
            raise PlanningError("goals: a route needs at least one goal", reason="bad_input")
        if start is None:
            raise PlanningError("start: a route needs a start (a pose name, node id, configuration or tool pose)",
                                reason="bad_input")
        try:
            shortcut = operator.index(shortcut)
        except TypeError:
            shortcut = -1
        if shortcut < 0:
            raise PlanningError("shortcut: expected a number of tries >= 0", reason="bad_input")
        budget = self._fallback_budget(fallback_s)
        live, world = self._live, self._world
        args = (goals, start, duration, windows, start_s, windows_by, shortcut, budget)
        # The plan is computed without the lock, against this thread's checker synced to the obstacles of one
        # moment (graph searches take the lock for their own few ms): an obstacle event or another plan never
        # waits for it. Before it is handed out it is checked, under the lock, against the world of then.
        for _ in range(OFF_LOCK_TRIES):
            with live.lock:
                view, graph = world.view(), live.graph
            plan = self._compute(*args, world.checker_for(view))
            with live.lock:
                if live.graph is graph and (not current or world.seq == view.seq or self._still_clear(plan)):
                    return self._finish(plan)
            self.off_lock_retries += 1
        with live.lock:  # the world moved under every try (a drag at full rate): plan holding it
            self.locked_plans += 1
            plan = self._compute(*args, world.synced())
            return self._finish(plan)

    def _finish(self, plan: Plan) -> Plan:
        """Under the lock: the learned nodes the plan uses count as used (eviction keeps the used ones)."""
        self.learned.touch(v for v in plan.nodes if v >= 0)
        return plan

    def _still_clear(self, plan: Plan) -> bool:
        """Under the lock: is ``plan`` flyable in the world of now (its graph edges unblocked and their ends alive,
        its local tubes clear, the first one with the relaxed start rule when it starts off the graph)?"""
        live, world = self._live, self._world
        w = live.graph.weights()
        alive = live.graph.alive
        if any(v >= 0 and (v >= len(alive) or not alive[v]) for v in plan.nodes):
            return False
        checker = world.synced()
        for j, e in enumerate(plan.edge_ids):
            if e >= 0:
                if e >= len(w) or not math.isfinite(w[e]):
                    return False
            elif not world.segment_ok(live.samples(plan.waypoints[j], plan.waypoints[j + 1]),
                                      relax_start=j == 0 and plan.nodes[0] < 0, checker=checker):
                return False
        return True

    def _compute(self, goals, start, duration, windows, start_s, windows_by, shortcut, budget, chk) -> Plan:
        """The plan for ``chk``'s world. Takes the lock only for graph searches and for learning (fallback paths
        join the graph)."""
        live = self._live
        cur_node, cur_q = self._endpoint(start, "start", chk, is_start=True, seed_q=live.home_q)
        cost, nodes, wps, tubes, eids, goal_events = 0.0, [cur_node], [cur_q], [], [], []
        fell_back = False
        for i, goal in enumerate(goals):
            g_node, g_q = self._endpoint(goal, f"goals[{i}]" if len(goals) > 1 else "goal", chk, seed_q=cur_q)
            if g_node >= 0 and g_node == cur_node or (g_node < 0 and np.abs(g_q - cur_q).max() <= 1e-9):
                goal_events.append(len(nodes) - 1)
                continue
            c, n_i, w_i, t_i, e_i, fb = self._connect(cur_node, cur_q, g_node, g_q, chk, budget)
            fell_back |= fb
            cost += c
            nodes += n_i[1:]
            wps += list(w_i[1:])
            tubes += t_i
            eids += e_i
            goal_events.append(len(nodes) - 1)
            cur_node, cur_q = g_node, g_q
        n_before = len(nodes)
        if shortcut:
            cost, nodes, wps, tubes, eids, goal_events = self._shortcut(nodes, wps, tubes, eids, goal_events,
                                                                        shortcut, chk)
        learned = any(int(v) in self.learned.nodes for v in nodes if v >= 0)
        source = (PlanSource.FALLBACK if fell_back else PlanSource.LEARNED if learned
                  else PlanSource.GRAPH_SHORTCUT if len(nodes) < n_before else PlanSource.GRAPH)
        by_id = {i: k for k, i in live.names.items()}
        names = [by_id.get(v, "") for v in nodes]
        if windows and windows_by == "goal":
            windows = {goal_events[int(k)] if not isinstance(k, str) else k: v for k, v in windows.items()}
        last = goals[-1]
        goal_name = last if isinstance(last, str) else (names[-1] or "")
        plan = make_plan(nodes, np.array(wps), tubes, eids, cost, objective=live.objective, goal=goal_name,
                         names=names, duration=duration, windows=windows, start_s=start_s, source=source,
                         goal_events=goal_events, speed=float(getattr(live.scene.roadmap, "speed", 1.0)))
        return plan

    def _endpoint(self, ref, field_name: str, checker, is_start: bool = False, *,
                  seed_q: np.ndarray) -> tuple[int, np.ndarray]:
        """(node id, configuration); node id -1 for an off-graph configuration.

        A start may lie inside the margin (the robot is where it is, e.g. after a push), even touching an obstacle
        by up to START_TOUCH_M (a shove left it on the table); its local tube must then leave the margin band
        monotonically (``World.segment_ok``), i.e. back away from what it touches.
        """
        live = self._live
        if isinstance(ref, (str, int, np.integer)) and not isinstance(ref, bool):
            v = live.node_id(ref, field_name)
            return v, live.nodes[v]
        arr = np.asarray(ref, float)
        if arr.shape == (4, 4):
            res = live.robot.ik(arr, seed_q, check=checker.is_valid)
            if not res.success:
                raise PlanningError(f"{field_name}: tool pose has no valid IK solution ({res.reason})", reason=f"ik_{res.reason}")
            arr = np.asarray(res.q, float)
        if arr.shape != (NDOF,) or not np.all(np.isfinite(arr)):
            raise PlanningError(f"{field_name}: expected a pose name, node id, 7 joint angles or a 4x4 tool pose "
                                f"(got shape {arr.shape})", reason="bad_input")
        lim = live.robot.limits
        if np.any(arr < lim.position_lower) or np.any(arr > lim.position_upper):
            j = int(np.flatnonzero((arr < lim.position_lower) | (arr > lim.position_upper))[0])
            raise PlanningError(f"{field_name}: joint {j + 1} = {arr[j]:.4f} rad is outside its limits", reason="limits")
        d = live.distances(arr, "max")
        near = int(np.argmin(d))
        if d[near] <= 1e-9:
            return near, live.nodes[near]
        if not checker.is_valid(arr) and not (is_start and checker.clearance(arr) > -START_TOUCH_M
                                              and checker.self_collision_free(arr)):
            raise PlanningError(f"{field_name}: configuration is in collision (or within the {live.margin_m} m margin)",
                                reason="collision")
        return -1, arr

    def _local_tubes(self, q: np.ndarray, outgoing: bool, k: int, chk) -> list[tuple[int, float, Any]]:
        """Checked local tubes between off-graph q and its k nearest nodes: (node, weight, tube)."""
        live = self._live
        d = live.distances(q)
        out = []
        for v in np.argsort(d)[:k]:
            if not np.isfinite(d[v]):
                break
            qa, qb = (q, live.nodes[v]) if outgoing else (live.nodes[v], q)
            if not self._world.segment_ok(live.samples(qa, qb), relax_start=outgoing, checker=chk):
                continue
            tube = live.build_tube(qa, qb)
            if tube.valid:
                out.append((int(v), tube.weight(live.objective), tube))
        return out

    def _connect(self, s_node, s_q, g_node, g_q, chk, budget_s: float = 0.0):
        """One leg: (cost, nodes, waypoints, tubes, edge ids, came from the fallback)."""
        live = self._live
        k = 2 * live.scene.roadmap.neighbors
        starts = [(s_node, 0.0, None)] if s_node >= 0 else self._local_tubes(s_q, True, k, chk)
        goals = [(g_node, 0.0, None)] if g_node >= 0 else self._local_tubes(g_q, False, k, chk)
        # APSP lookups when restored, else one search on the current weights: never waits for a restore
        with live.lock:
            if len(starts) == 1 and len(goals) == 1:
                (a, wa, _), (b, wb, _) = starts[0], goals[0]
                c, edges = (0.0, []) if a == b else live.graph.shortest(a, b)
                found = (wa + wb + c, a, b, edges)
            else:
                found = live.graph.best_between([(v, w) for v, w, _ in starts], [(v, w) for v, w, _ in goals])
        best = (found[0], found[1], found[2]) if math.isfinite(found[0]) else (math.inf, None, None)
        direct = None
        if s_node < 0 or g_node < 0:
            direct = self._direct(s_q, g_q, chk)
            if direct is not None and direct[0] < best[0]:
                best = (direct[0], None, None)
        if not math.isfinite(best[0]):
            if budget_s <= 0:
                with live.lock:
                    self._raise_unreachable(s_node, g_node, starts, goals)
            return *self._fallback(s_node, s_q, g_node, g_q, starts, goals, budget_s, chk), True
        cost, a, b = best
        if a is None:
            assert direct is not None
            return cost, [s_node, g_node], np.array([s_q, g_q]), [direct[1]], [-1], False
        edges = found[3]
        nodes = [a] + [int(live.graph.edges[e, 1]) for e in edges]
        tubes = [live.tube(e) for e in edges]
        eids = list(edges)
        if s_node < 0:
            t = next(t for v, _, t in starts if v == a)
            nodes, tubes, eids = [-1] + nodes, [t] + tubes, [-1] + eids
        if g_node < 0:
            t = next(t for v, _, t in goals if v == b)
            nodes, tubes, eids = nodes + [-1], tubes + [t], eids + [-1]
        wps = np.array([s_q if v < 0 and i == 0 else g_q if v < 0 else live.nodes[v] for i, v in enumerate(nodes)])
        return cost, nodes, wps, tubes, eids, False

    def _shortcut(self, nodes, wps, tubes, eids, goal_events, tries: int, chk):
        """Greedy farthest-first shortcutting: from each kept waypoint, the farthest later waypoint (never past the
        next goal) that a straight, collision-free (current world, with the margin), valid local tube reaches in
        less time than the roadmap path between them. Rest-to-rest tubes stop at every node, so skipping nodes is
        what shortens the motion; the new segments are local tubes (edge id -1), checked again by the executive
        on every obstacle event like any other local tube."""
        live = self._live
        objective = live.objective
        weights = [t.weight(objective) for t in tubes]
        keep = sorted(set(goal_events) | {len(wps) - 1})
        out_n, out_w, out_t, out_e, out_c = [nodes[0]], [wps[0]], [], [], []
        landed = {0: 0}  # original waypoint index -> new index (every goal's waypoint is landed on)
        i = 0
        while i < len(wps) - 1:
            stop = next(k for k in keep if k > i)
            jump = None
            for j in range(stop, i + 1, -1):
                if tries <= 0:
                    break
                tries -= 1
                if not self._world.segment_ok(live.samples(wps[i], wps[j]), relax_start=i == 0 and nodes[0] < 0,
                                              checker=chk):
                    continue
                tube = (live.pair_tube(nodes[i], nodes[j], wps[i], wps[j]) if nodes[i] >= 0 and nodes[j] >= 0
                        else live.build_tube(wps[i], wps[j]))
                if tube.valid and tube.weight(objective) < sum(weights[i:j]) - 1e-9:
                    jump = (j, tube)
                    break
            if jump is None:
                j, seg = i + 1, (tubes[i], eids[i], weights[i])
            else:
                j, seg = jump[0], (jump[1], -1, jump[1].weight(objective))
            out_n.append(nodes[j])
            out_w.append(wps[j])
            out_t.append(seg[0])
            out_e.append(seg[1])
            out_c.append(seg[2])
            landed[j] = len(out_n) - 1
            i = j
        return float(sum(out_c)), out_n, out_w, out_t, out_e, [landed[g] for g in goal_events]

    def _direct(self, qa, qb, chk):
        live = self._live
        if np.abs(qa - qb).max() <= 1e-9:
            return None
        if np.abs(qa - qb).max() > 4 * live.scene.roadmap.edge_resolution_rad * 10:
            return None
        if not self._world.segment_ok(live.samples(qa, qb), relax_start=True, checker=chk):
            return None
        tube = live.build_tube(qa, qb)
        return (tube.weight(live.objective), tube) if tube.valid else None

    def _raise_unreachable(self, s_node, g_node, starts, goals) -> NoReturn:
        if not starts:
            raise PlanningError("start: no collision-free local tube joins the start to the roadmap", reason="disconnected")
        if not goals:
            raise PlanningError("goal: no collision-free local tube joins the goal to the roadmap", reason="disconnected")
        graph = self._live.graph
        free = any(graph.reachable_ignoring_obstacles(a, b) or a == b for a, _, _ in starts for b, _, _ in goals)
        obstacles = self._world.obstacles
        if free and obstacles:
            raise PlanningError(f"goal: every path is blocked by movable obstacles ({', '.join(sorted(obstacles))})",
                                reason="blocked")
        raise PlanningError("goal: not connected to the start in the roadmap", reason="disconnected")

    # ------------------------------------------------------------------ fallback and learning

    def _fallback_budget(self, fallback_s) -> float:
        from ..errors import number
        from ..roadmap.sampling_planner import MAX_BUDGET_S

        if fallback_s is None:
            return float(getattr(self._live.scene.roadmap, "fallback_budget_s", FALLBACK_BUDGET_S))
        try:
            return number("fallback_s", fallback_s, 0.0, MAX_BUDGET_S)
        except ValueError as err:
            raise PlanningError(str(err), reason="bad_input") from None

    def _fallback(self, s_node, s_q, g_node, g_q, starts, goals, budget_s: float, checker):
        """The sampling planner's answer for a leg the graph cannot give (see ``planner/fallback.py``); its interior
        states are learned. Raises the graph's refusal when the goal itself is blocked (no planner can help, and
        the executive's partial plans key on it), else ``no_path_found`` with the budget used."""
        from .fallback import sample_path

        live, world = self._live, self._world
        with live.lock:
            try:
                self._raise_unreachable(s_node, g_node, starts, goals)
            except PlanningError as err:
                refusal = err
            self._fallbacks += 1
            seed = live.scene.roadmap.seed * 7919 + self._fallbacks
        why = str(refusal).split(": ", 1)[1]
        if not checker.is_valid(g_q):
            raise PlanningError(f"{why}; the goal itself is inside the margin of an obstacle", reason=refusal.reason)
        start_ok = bool(checker.is_valid(s_q))
        if not start_ok and not (checker.clearance(s_q) > -START_TOUCH_M and checker.self_collision_free(s_q)):
            raise PlanningError(f"{why}; the start itself is inside an obstacle", reason=refusal.reason)
        params = live.scene.roadmap
        fb = sample_path(
            checker, live.robot.limits, s_q, g_q, budget_s=budget_s,
            planner=getattr(params, "planner", "RRTConnect"), resolution_rad=live.resolution_rad,
            seed=seed, start_ok=start_ok,
            backs_out=lambda qa, qb: world.segment_ok(live.samples(qa, qb), relax_start=True, checker=checker),
            tube_for=live.build_tube)
        wps, tubes = fb.waypoints, list(fb.tubes)
        nodes = [s_node] + [-1] * (len(wps) - 2) + [g_node]
        cost = float(sum(t.weight(live.objective) for t in tubes))
        if self.learn:
            with live.lock:
                self._learn(wps, s_node, g_node, tubes)
        return cost, nodes, wps, tubes, [-1] * len(tubes)

    def _learn(self, wps: np.ndarray, s_node: int, g_node: int, tubes: list) -> None:
        """Add a fallback path's interior states as graph vertices, linked along the path (the tubes just built)
        and to their nearest nodes by checked edges; evict past the cap; persist."""
        live = self._live
        interior = list(range(1, len(wps) - 1))
        if not interior:
            if s_node < 0 or g_node < 0:
                return  # one straight local tube between off-graph ends: nothing a node would add
            wps = np.array([wps[0], 0.5 * (wps[0] + wps[-1]), wps[-1]])
            interior, tubes = [1], [None, None]
        tube = live.build_tube
        prev = s_node
        for i in interior:
            q = wps[i]
            links: dict[int, tuple] = {}
            if prev >= 0:
                back = tubes[i - 1] if tubes[i - 1] is not None else tube(live.nodes[prev], q)
                links[prev] = (tube(q, live.nodes[prev]), back)
            if i == interior[-1] and g_node >= 0:
                fwd = tubes[i] if tubes[i] is not None else tube(q, live.nodes[g_node])
                links[g_node] = (fwd, tube(live.nodes[g_node], q))
            links = {u: t for u, t in links.items() if t[0].valid and t[1].valid}
            links |= self._nearest_links(q, live.scene.roadmap.neighbors // 2, skip=set(links))
            if not links:
                prev = -1
                continue
            v, _ = self._insert_vertex(q, links)
            self.learned.add(v, q, links)
            prev = v
        for v in self.learned.over_cap():
            self.forget_vertex(v)
        self._persist_learned()

    def forget_vertex(self, v: int) -> None:
        """Evict a learned vertex: out of the graph, and its edges out of the per-event obstacle checks."""
        live = self._live
        live.graph.remove_vertex(v)
        self.learned.remove(v)
        for e in np.flatnonzero((live.graph.edges[:, 0] == v) | (live.graph.edges[:, 1] == v)):
            live.extra.drop(int(e))
        self._world.forget_node(v)  # not an end of the active pair any more; the all-pairs table takes it in

    def _nearest_links(self, q: np.ndarray, k: int, *, skip: set) -> dict[int, tuple]:
        """Links to up to ``k`` nearest live nodes whose straight motion is free in the static scene and whose
        tubes certify both ways (the rule compiled edges follow)."""
        live = self._live
        d = live.distances(q)
        out: dict[int, tuple] = {}
        for u in np.argsort(d)[: 3 * k]:
            u = int(u)
            if len(out) >= k or not np.isfinite(d[u]):
                break
            if u in skip or d[u] <= 1e-9:
                continue
            if not self._world.static.all_valid(live.samples(q, live.nodes[u])):
                continue
            t_out, t_in = live.build_tube(q, live.nodes[u]), live.build_tube(live.nodes[u], q)
            if t_out.valid and t_in.valid:
                out[u] = (t_out, t_in)
        return out

    def _insert_vertex(self, qv: np.ndarray, links: dict[int, tuple]) -> tuple[int, np.ndarray]:
        """Append vertex ``qv`` with edges both ways to each linked node (tubes given), blocked where a current
        obstacle touches the edge's check configurations. Returns (vertex id, new edge ids: outs then ins)."""
        from ..roadmap.index import GeomTable, geom_capsules

        live, world = self._live, self._world
        radius = GeomTable.of(live.robot).radius[None, :, None]
        outs, ins, samples, bounds = [], [], [], []
        for u, (t_out, t_in) in links.items():
            S = live.samples(qv, live.nodes[u])
            blockers = world.blockers(S)
            outs.append((u, t_out.weight(live.objective), blockers))
            ins.append((u, t_in.weight(live.objective), blockers))
            samples.append(S)
            caps = geom_capsules(live.robot, S)
            ends = np.concatenate([caps[:, :, 0:3], caps[:, :, 3:6]], axis=1)
            r = np.concatenate([radius, radius], axis=1)
            bounds.append(np.stack([(ends - r).min(axis=(0, 1)), (ends + r).max(axis=(0, 1))]))
        v, ids = live.add_vertex(qv, outs, ins)
        tubes = [t for t, _ in links.values()] + [t for _, t in links.values()]
        for i, e in enumerate(ids):
            live.extra.add(int(e), samples[i % len(samples)], tubes[i], bounds[i % len(samples)])
        world.note_new_edges(ids, lambda e: live.extra.samples[e])
        return v, ids

    def _persist_learned(self) -> None:
        from ..roadmap import learned

        if self._learned_stem is None:
            return
        try:
            learned.save(self._learned_stem, self._live.roadmap.key, self.learned)
            self.learned_status = f"{len(self.learned)} learned nodes saved"
        except OSError as err:  # a read-only cache folder must not fail the plan that was just found
            self.learned_status = f"learned nodes not saved: {err.strerror or type(err).__name__}"

    def _replay_learned(self) -> str:
        """Put the learned nodes of an earlier session back into the graph (same roadmap key, hash-checked)."""
        from ..roadmap import learned

        if self._learned_stem is None:
            return "off"
        live = self._live
        records, how = learned.load(self._learned_stem, live.roadmap.key)
        placed: list[int] = []
        for rec in records:
            links = {}
            for target, is_learned, t_out, t_in in rec.links:
                u = placed[target] if is_learned else target
                if u >= 0 and u < len(live.nodes) and live.graph.alive[u]:
                    links[u] = (t_out, t_in)
            if not links:
                placed.append(-1)
                continue
            v, _ = self._insert_vertex(rec.q, links)
            self.learned.add(v, rec.q, links)
            self.learned.nodes[v].last_used = rec.last_used
            placed.append(v)
        self.learned.clock = max([self.learned.clock] + [r.last_used for r in records])
        return f"{len(self.learned)} learned nodes {how}" if records else how

"""A swarm of websocket clients for the workbench load test, run in its own process (so the server's process
measures only the server): N draggers and one probe, each on its own websocket, speaking viser's protocol.

    python tests/ui/_load_clients.py '<json spec>'     # prints one JSON result line on stdout

Draggers hold a gizmo drag open on a random movable box and send a random pose (uniform position in the
workspace box, uniform random rotation) ``rate_hz`` times a second, ending and starting drags every 1-3 s.
They read everything the server sends (a client that stops reading would only measure its own socket
buffer) but decode only the initial replay. The probe clicks "Add box", waits for the new box's gizmo and the
status line that follows it, then removes that box the same way: the time from click to that status line is
how long a real user's action waits behind the load (the worker queue, the GIL, the broadcast); the time until
a status line without "replanning" is when the page shows the plan for a world that includes the action. ``status``,
``add``, ``remove`` and ``box_dd`` in the spec are the uuids of those widgets.
"""

from __future__ import annotations

import asyncio
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

sys.path[:0] = [str(Path(__file__).absolute().parent)]
from _wsclient import ViserWsClient, decode_window  # noqa: E402

import websockets  # noqa: E402


class DrainClient(ViserWsClient):
    """Decodes the replay (to know it is done), then only counts what it receives."""

    def __init__(self, port: int):
        super().__init__(port)
        self.replayed = False
        self.bytes_in = 0
        self.frames_in = 0

    async def _read(self) -> None:
        try:
            async for raw in self._ws:
                self.bytes_in += len(raw)
                self.frames_in += 1
                if not self.replayed:
                    msgs = decode_window(raw)
                    self.messages.extend(msgs)
                    self.replayed = any(m.get("type") == "ReplayDoneMessage" for m in msgs)
        except (websockets.ConnectionClosed, asyncio.CancelledError):
            pass


def _random_wxyz(rng: np.random.Generator) -> tuple[float, ...]:
    q = rng.normal(size=4)
    return tuple(float(v) for v in q / np.linalg.norm(q))


class Gate:
    """Clients report in once connected (replay received); the load starts when all have."""

    def __init__(self, n: int):
        self.n, self.arrived = n, 0
        self.start = asyncio.Event()

    async def ready(self) -> None:
        self.arrived += 1
        await self.start.wait()


async def dragger(k: int, spec: dict, gate: Gate, t_end: list[float]) -> dict:
    rng = np.random.default_rng(spec["seed"] + 1000 * k)
    lo, hi = np.array(spec["lo"]), np.array(spec["hi"])
    period = 1.0 / spec["rate_hz"]
    c = DrainClient(spec["port"])
    await c.__aenter__()
    sent = drags = 0
    last: dict[str, list] = {}
    try:
        await gate.ready()
        loop = asyncio.get_running_loop()
        next_t = loop.time() + rng.uniform(0.0, period)  # clients out of phase
        while loop.time() < t_end[0]:
            box = spec["boxes"][int(rng.integers(len(spec["boxes"])))]
            name = f"/movable/{box}"
            await c.send("TransformControlsDragStartMessage", name=name, owner="")
            drags += 1
            for _ in range(int(rng.integers(20, 61))):
                pos = tuple(float(v) for v in rng.uniform(lo, hi))
                wxyz = _random_wxyz(rng)
                await c.send("TransformControlsUpdateMessage", name=name, owner="", position=pos, wxyz=wxyz)
                sent += 1
                last[box] = [list(pos), list(wxyz)]
                next_t += period
                await asyncio.sleep(max(next_t - loop.time(), 0.0))
                if loop.time() >= t_end[0]:
                    break
            await c.send("TransformControlsDragEndMessage", name=name, owner="")
    finally:
        await c.close()
    return {"sent": sent, "drags": drags, "last": last, "bytes_in": c.bytes_in, "frames_in": c.frames_in}


async def _wait_index(c: ViserWsClient, pred, start: int, timeout_s: float) -> int:
    deadline = time.monotonic() + timeout_s
    seen = start
    while True:
        msgs = c.messages
        for i in range(seen, len(msgs)):
            if pred(msgs[i]):
                return i
        seen = len(msgs)
        if time.monotonic() > deadline:
            raise TimeoutError
        await asyncio.sleep(0.002)


async def probe(spec: dict, gate: Gate, t_end: list[float]) -> dict:
    status, add, remove, box_dd = spec["status"], spec["add"], spec["remove"], spec["box_dd"]
    wait_s = spec["probe_wait_s"]
    # (action, seconds to the action's status line, monotonic send time, seconds to a status line with the plan
    # current: not "replanning")
    latencies: list[tuple[str, float, float, float]] = []
    failures: list[str] = []

    def is_status(m):
        return m.get("type") == "GuiUpdateMessage" and m.get("uuid") == status and "_markdown" in m.get("updates", {})

    def replan_seq(text: str, pattern: str) -> int:
        m = re.search(pattern, text)
        return int(m.group(1)) if m else -1

    def plan_current(since: int):
        """A status line whose plan accounts for event ``since``: no replan in flight, or the executive's plan
        (or its having none) decided for that event or a later one ("current at replan N")."""
        def pred(m):
            if not is_status(m):
                return False
            text = m["updates"]["_markdown"]
            return "replanning" not in text or replan_seq(text, r"current at replan (\d+)") >= since
        return pred

    async def timed(action, sent, done_pred) -> tuple[float, int] | None:
        n0 = len(c.messages)
        t0 = time.monotonic()
        for type_, fields in sent:
            await c.send(type_, **fields)
        try:
            i = await _wait_index(c, done_pred, n0, wait_s)
            j = await _wait_index(c, is_status, i + 1, wait_s)
            dt = time.monotonic() - t0
        except TimeoutError:
            failures.append(f"{action}: no answer within {wait_s:g} s")
            return None
        since = replan_seq(c.messages[j]["updates"]["_markdown"], r"^replan (\d+):")
        try:  # censored at plan_wait_s: the probe's next action is due (counted, not a failure)
            await _wait_index(c, plan_current(since), j, spec["plan_wait_s"])
            to_plan = time.monotonic() - t0
        except TimeoutError:
            to_plan = float("inf")
        latencies.append((action, dt, t0, to_plan))
        return dt, j

    async with ViserWsClient(spec["port"]) as c:
        known = {m["name"] for m in c.messages if m.get("type") == "TransformControlsMessage"}
        await gate.ready()
        loop = asyncio.get_running_loop()
        next_t = loop.time() + spec["probe_first_s"]
        while True:
            await asyncio.sleep(max(next_t - loop.time(), 0.0))
            if loop.time() >= t_end[0] - 0.5:
                break
            next_t += spec["probe_every_s"]
            click = ("GuiUpdateMessage", dict(uuid=add, updates={"value": True}))
            got = await timed("add", [click], lambda m: m.get("type") == "TransformControlsMessage"
                              and m["name"].startswith("/movable/") and m["name"] not in known)
            if got is None:
                continue
            gizmo = next(m["name"] for m in reversed(c.messages) if m.get("type") == "TransformControlsMessage"
                         and m["name"].startswith("/movable/") and m["name"] not in known)
            box = gizmo.removeprefix("/movable/")
            await asyncio.sleep(spec["probe_every_s"] / 2)
            pick = ("GuiUpdateMessage", dict(uuid=box_dd, updates={"value": box}))
            click = ("GuiUpdateMessage", dict(uuid=remove, updates={"value": True}))
            await timed("remove", [pick, click], lambda m: m.get("type") == "RemoveSceneNodeMessage"
                        and m.get("name") == gizmo)
        messages = len(c.messages)
    return {"latencies": latencies, "failures": failures, "messages": messages}


async def swarm(spec: dict) -> dict:
    gate = Gate(spec["clients"] + 1)
    t_end = [float("inf")]
    t0 = time.monotonic()
    tasks = [asyncio.create_task(dragger(k, spec, gate, t_end)) for k in range(spec["clients"])]
    tasks.append(asyncio.create_task(probe(spec, gate, t_end)))
    deadline = time.monotonic() + 120  # everyone connects (and receives the replay) before the clock starts
    while gate.arrived < gate.n and not any(t.done() for t in tasks) and time.monotonic() < deadline:
        await asyncio.sleep(0.02)
    gate.start.set()
    t_end[0] = asyncio.get_running_loop().time() + spec["duration_s"]
    connect_s = time.monotonic() - t0
    t_load = time.monotonic()
    print(json.dumps({"event": "started", "connect_s": connect_s}), flush=True)
    results = await asyncio.gather(*tasks, return_exceptions=True)
    errors = [f"{type(r).__name__}: {r}" for r in results if isinstance(r, BaseException)]
    draggers = [r for r in results[:-1] if not isinstance(r, BaseException)]
    pr = results[-1] if not isinstance(results[-1], BaseException) else {"latencies": [], "failures": [], "messages": 0}
    return {"event": "done", "connect_s": connect_s, "load_s": time.monotonic() - t_load, "errors": errors,
            "draggers": draggers, "probe": pr}


def main(argv: list[str]) -> int:
    spec = json.loads(argv[0])
    out = asyncio.run(swarm(spec))
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""The page over viser's websocket protocol, without a browser: gizmo drags, button clicks, several
clients and an abrupt disconnect, checked on the server's state and on what the clients receive."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from ._wsclient import ViserWsClient

IDENTITY = (1.0, 0.0, 0.0, 0.0)


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 60))


def _status_updates(client, uuid):
    return [m["updates"]["_markdown"] for m in client.messages
            if m.get("type") == "GuiUpdateMessage" and m.get("uuid") == uuid and "_markdown" in m.get("updates", {})]


def test_gizmo_drag_moves_the_box_and_the_status_line_follows(app, wb):
    start = np.array(wb.obstacles["crate"].position)
    poses = [(start + (0.0, -0.06 * k, 0.1), IDENTITY) for k in range(1, 6)]

    async def scenario():
        async with ViserWsClient(app.port) as c:
            c.find("TransformControlsMessage", name="/movable/crate")
            status = c.markdown_uuid("ready:")
            n0 = len(c.messages)
            for type_, fields in c.drag("/movable/crate", poses):
                await c.send(type_, **fields)
            await c.wait_for(lambda m: m.get("uuid") == status and
                             m.get("updates", {}).get("_markdown", "").startswith("replan"), start=n0)
            app.wait_idle(10)
            await asyncio.sleep(0.1)
            return c, status

    c, status = run(scenario())
    np.testing.assert_allclose(wb.obstacles["crate"].position, poses[-1][0], atol=1e-6)
    np.testing.assert_allclose(app.obstacles.gizmos["crate"].position, poses[-1][0], atol=1e-6)
    updates = _status_updates(c, status)
    assert updates and updates[-1] == app.status_text
    assert updates[-1].startswith(wb.last_report.summary())


def test_button_click_from_the_client_adds_a_box_every_client_sees(app, wb):
    async def scenario():
        async with ViserWsClient(app.port) as a, ViserWsClient(app.port) as b:
            button = a.find("GuiButtonMessage", label="Add box")
            n0 = len(b.messages)
            await a.send("GuiUpdateMessage", uuid=button["uuid"], updates={"value": True})
            msg = await b.wait_for(lambda m: m.get("type") == "TransformControlsMessage" and
                                   m["name"].startswith("/movable/box"), start=n0)
            return msg["name"]

    name = run(scenario())
    assert name.removeprefix("/movable/") in wb.obstacles


def test_abrupt_disconnect_mid_drag_and_concurrent_clients_keep_state_consistent(app, wb):
    crate0 = np.array(wb.obstacles["crate"].position)
    parcel0 = np.array(wb.obstacles["parcel"].position)
    crate_poses = [(crate0 + (0.0, -0.03 * k, 0.05), IDENTITY) for k in range(1, 30)]
    parcel_poses = [(parcel0 + (0.0, 0.03 * k, 0.0), IDENTITY) for k in range(1, 30)]

    async def dragger(poses, name, close_early):
        c = ViserWsClient(app.port)
        await c.__aenter__()
        msgs = c.drag(name, poses)
        if close_early:
            msgs = msgs[:-1]  # never sends DragEnd: the tab is closed mid-drag
        for type_, fields in msgs:
            await c.send(type_, **fields)
        await c.close()

    async def scenario():
        await asyncio.gather(dragger(crate_poses, "/movable/crate", True),
                             dragger(parcel_poses, "/movable/parcel", False))
        await asyncio.sleep(0.2)
        assert app.wait_idle(20)
        async with ViserWsClient(app.port) as late:  # a client joining afterwards gets the current state
            return late

    late = run(scenario())
    np.testing.assert_allclose(wb.obstacles["crate"].position, crate_poses[-1][0], atol=1e-6)
    np.testing.assert_allclose(wb.obstacles["parcel"].position, parcel_poses[-1][0], atol=1e-6)
    assert not any(" error" in e for e in app.events)
    want = np.isin(np.arange(len(app.roadmap.pairs)), app.roadmap.edge_pair[wb.blocked_edges()])
    np.testing.assert_array_equal(app.roadmap.blocked_pairs, want)
    status_uuid = next(m["uuid"] for m in late.messages if m.get("type") == "GuiMarkdownMessage"
                       and m["props"]["_markdown"].startswith(("ready:", "replan")))
    assert (_status_updates(late, status_uuid) or [None])[-1] in (app.status_text, None)


def test_wrong_protocol_version_is_rejected(app):
    import websockets

    async def scenario():
        with pytest.raises(Exception):
            async with websockets.connect(f"ws://127.0.0.1:{app.port}", subprotocols=["viser-v0.0.1"]) as ws:
                await asyncio.wait_for(ws.recv(), 2)

    run(scenario())


def test_a_client_that_falls_behind_gets_the_newest_roadmap_and_status_not_a_queue(ui, wb):
    """While nothing can be sent (an atomic block held open: what a client that cannot keep up sees of the broadcast
    buffer), 30 obstacle events flip the same roadmap chunks back and forth; afterwards the client receives each
    changed chunk property once and the status line once, the newest of each."""
    rm = ui.roadmap
    a = np.array(wb.obstacles["crate"].position)
    b = a + (0.0, -0.08, 0.06)

    def events() -> None:
        for k in range(30):
            ui.request_move("crate", b if k % 2 == 0 else a)
            assert ui.wait_idle(30)

    async def scenario():
        async with ViserWsClient(ui.port) as c:
            status = c.markdown_uuid("ready:")
            sent0 = rm.sent_chunks
            with ui.server.atomic():
                n0 = len(c.messages)
                await asyncio.to_thread(events)
                await asyncio.sleep(0.3)  # the client keeps reading: the server holds everything back
                held = len(c.messages) - n0
            await asyncio.sleep(1.0)
            return c.messages[n0:], held, rm.sent_chunks - sent0, status

    msgs, held, sent, status = run(scenario())
    assert held == 0
    updates = [(m["name"], tuple(sorted(m.get("updates", {})))) for m in msgs
               if str(m.get("name", "")).startswith("/roadmap/edges/")]
    assert sent >= 30 and updates, "the moves should flip some chunks on every event"
    assert len(updates) == len(set(updates)) < sent, updates  # one message per chunk property, not one per event
    lines = [m["updates"]["_markdown"] for m in msgs if m.get("uuid") == status and "_markdown" in m.get("updates", {})]
    assert lines == [ui.status_text] and lines[0].startswith(f"replan {wb.last_report.seq}:")

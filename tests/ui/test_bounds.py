"""What the page accepts from a browser (no authentication, so anyone who reaches it): it listens on
127.0.0.1 unless told otherwise, warns when exposed, writes scenes only into the loaded scene's folder, and
refuses out-of-range boxes, too many boxes or poses and overlong names with one line in the status line,
leaving the state as it was. Checked through the handlers and, where it matters, the websocket."""

from __future__ import annotations

import asyncio
import inspect
import ipaddress
import math
import shutil
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from chekhov_app.cli import build_parser, main as chekhov_main
from chekhov_app.errors import ChekhovError
from chekhov_app.scene import load_scene
from chekhov_app.ui import WorkbenchApp, host_warning
from chekhov_app.ui.app import _wxyz
from chekhov_app.ui.bounds import InputBounds, save_target
from chekhov_app.ui.cli import serve
from chekhov_app.workbench import Workbench

from ._wsclient import ViserWsClient

UNASSIGNED = "192.0.2.1"  # TEST-NET-1 (RFC 5737): never an address of this machine


def settle(app):
    assert app.wait_idle(20), "the UI worker did not finish"


def refused(app, startswith: str) -> str:
    """The status line says why, in one line."""
    text = app.status_text
    assert text.startswith("error: " + startswith), text
    assert "\n" not in text and "\r" not in text and len(text) < 400, text
    return text




def _state(wb):
    return ({k: (b.size, b.position, b.wxyz) for k, b in wb.obstacles.items()}, wb.node_names, len(wb.nodes),
            wb.blocked_edges().tolist())


# ------------------------------------------------------------------------------------------- (a) binding


def test_every_entry_point_defaults_to_loopback():
    assert build_parser().parse_args(["serve"]).host == "127.0.0.1"
    assert inspect.signature(serve).parameters["host"].default == "127.0.0.1"
    assert inspect.signature(WorkbenchApp).parameters["host"].default == "127.0.0.1"


def test_the_default_app_listens_on_loopback_only(app):
    listening = [c for c in psutil.Process().net_connections(kind="inet")
                 if c.status == psutil.CONN_LISTEN and c.laddr.port == app.port]
    assert listening, "no listening socket found for the app's port"
    assert all(ipaddress.ip_address(c.laddr.ip).is_loopback for c in listening), [c.laddr for c in listening]


@pytest.mark.parametrize("host, warned", [("127.0.0.1", False), ("127.0.0.2", False), ("::1", False),
                                          ("localhost", False), ("0.0.0.0", True), ("::", True),
                                          ("10.1.2.3", True), ("workbench.example.org", True)])
def test_exposure_is_warned_about_and_loopback_is_not(host, warned):
    w = host_warning(host)
    assert (w is not None) == warned, w
    if warned:
        assert host in w and "no authentication" in w and "\n" not in w


def test_an_exposing_host_is_warned_about_and_one_this_machine_lacks_fails_at_once(capsys, ui_scene_path):
    t0 = time.monotonic()
    assert chekhov_main(["serve", str(ui_scene_path), "--host", UNASSIGNED, "--port", "0"]) == 2
    assert time.monotonic() - t0 < 10  # viser alone would retry 1000 ports and then wait forever
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2, err
    assert err[0].startswith(f"chekhov serve: warning: --host {UNASSIGNED} exposes the workbench")
    assert err[1].startswith(f"chekhov: --host: cannot listen on '{UNASSIGNED}'")


def test_the_app_refuses_an_unbindable_host_instead_of_hanging(wb):
    with pytest.raises(OSError):
        WorkbenchApp(wb, host=UNASSIGNED, port=0)


# ------------------------------------------------------------------------------------- (b) saving


@pytest.fixture
def own_folder(tmp_path, ui_scene_path):
    """A private copy of the test scene (saving must not touch the session's shared one); same roadmap cache."""
    folder = tmp_path / "scenes"
    folder.mkdir()
    shutil.copy(ui_scene_path, folder / ui_scene_path.name)
    wb = Workbench(load_scene(folder / ui_scene_path.name), executor="serial", defer_restore=True,
                   cache_dir=ui_scene_path.parent / ".cache")
    app = WorkbenchApp(wb, port=0, frame_loop=False).start()
    yield folder, app
    app.stop()


def test_saves_land_in_the_scene_folder(own_folder):
    folder, ui = own_folder
    scene_file = folder / "ui_table.toml"
    ui.request_move("crate", (0.35, 0.4, 0.9))
    ui.request_save()  # the scene's own file
    settle(ui)
    assert load_scene(scene_file, resolve=False).movable[0].position == (0.35, 0.4, 0.9)
    ui.request_save("copy.toml")  # relative: to the scene folder, not the server's working directory
    ui.request_save(folder / "abs.toml")
    settle(ui)
    assert (folder / "copy.toml").is_file() and (folder / "abs.toml").is_file()
    assert ui.save_md.content == f"saved {folder / 'abs.toml'}"


@pytest.mark.parametrize("make", [
    lambda f, out: out / "evil.toml",  # absolute, elsewhere
    lambda f, out: "../evil.toml",
    lambda f, out: "sub/evil.toml",
    lambda f, out: ".cache/evil.toml",
    lambda f, out: ".evil.toml",
    lambda f, out: "evil.txt",
    lambda f, out: "",
    lambda f, out: "a\x00b.toml",
    lambda f, out: "x" * 5000 + ".toml",
], ids=["absolute", "parent", "subfolder", "cache", "hidden", "suffix", "empty", "nul", "long"])
def test_saves_anywhere_else_are_refused(own_folder, tmp_path, make):
    folder, ui = own_folder
    (folder / "sub").mkdir(exist_ok=True)
    out = tmp_path / "outside"
    out.mkdir(exist_ok=True)
    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    ui.request_save(make(folder, out))
    settle(ui)
    refused(ui, "cannot save: ")
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before
    assert not any(out.iterdir()) and not (tmp_path / "evil.toml").exists()


def test_a_symlink_in_the_folder_cannot_lead_out(own_folder, tmp_path):
    folder, ui = own_folder
    target = tmp_path / "elsewhere.toml"
    target.write_text("# not a scene\n")
    (folder / "link.toml").symlink_to(target)
    ui.request_save("link.toml")
    settle(ui)
    refused(ui, "cannot save: ")
    assert target.read_text() == "# not a scene\n"


def test_save_target_needs_a_scene_folder(tmp_path):
    with pytest.raises(ChekhovError, match="not loaded from a file"):
        save_target("x.toml", None, None)
    assert save_target(None, tmp_path, tmp_path / "s.toml") == (tmp_path / "s.toml").resolve()


@pytest.fixture
def repo_like(tmp_path, monkeypatch):
    """A folder laid out like the repository (``scenes/s.toml``), the working directory at its root."""
    root = tmp_path / "repo"
    (root / "scenes").mkdir(parents=True)
    (root / "scenes" / "s.toml").write_text("# not read\n")
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(root)
    return root


def test_the_scenes_own_file_given_relative_is_where_a_save_goes(repo_like):
    """Issue 19, bug 1: ``chekhov serve scenes/wam_table.toml`` hands the scene's *relative* path over; it was joined
    to the already resolved folder (``.../scenes/scenes/wam_table.toml``) and every save was refused."""
    folder = Path("scenes").resolve()
    want = (repo_like / "scenes" / "s.toml").resolve()
    assert save_target(None, Path("scenes"), Path("scenes/s.toml")) == want
    assert save_target(None, folder, Path("scenes/s.toml")) == want
    assert save_target(None, folder, Path("scenes/../scenes/./s.toml")) == want
    assert save_target(None, folder, want) == want


def test_save_target_resolves_dot_dot_before_the_check(repo_like):
    folder = (repo_like / "scenes").resolve()
    (folder / "sub").mkdir()
    (repo_like / "out").mkdir()
    (folder / "away").symlink_to(repo_like / "out")
    assert save_target("../scenes/t.toml", folder, None) == folder / "t.toml"  # back into the folder: fine
    assert save_target("sub/../t.toml", folder, None) == folder / "t.toml"
    for bad in ("../t.toml", "sub/../../t.toml", "away/../t.toml", "away/t.toml", "../out/t.toml",
                str(repo_like / "out" / "t.toml"), "./sub/t.toml"):
        with pytest.raises(ChekhovError, match=r"^save: .* is outside the scenes folder"):
            save_target(bad, folder, None)
    with pytest.raises(ChekhovError, match=r"^save: .* is outside the scenes folder"):
        save_target(None, folder, Path("../elsewhere/s.toml"))  # the default may not lead out either
    (folder / "loop.toml").symlink_to(folder / "loop.toml")
    with pytest.raises(ChekhovError, match=r"^save: "):
        save_target("loop.toml", folder, None)


def test_a_scene_served_by_a_relative_path_saves_from_any_working_directory(repo_like, ui_scene_path, monkeypatch):
    """The README's own start: cwd at the root, a relative scene path; the cwd may change later."""
    shutil.copy(ui_scene_path, repo_like / "scenes" / "s.toml")
    wb = Workbench(load_scene("scenes/s.toml"), executor="serial", defer_restore=True,
                   cache_dir=ui_scene_path.parent / ".cache")
    assert not wb.scene.path.is_absolute()
    ui = WorkbenchApp(wb, port=0, frame_loop=False).start()
    try:
        ui.request_move("crate", (0.35, 0.4, 0.9))
        ui.request_save()
        settle(ui)
        assert ui.status_text == "saved the scene to s.toml", ui.status_text
        assert load_scene(repo_like / "scenes" / "s.toml", resolve=False).movable[0].position == (0.35, 0.4, 0.9)
        monkeypatch.chdir(repo_like.parent / "elsewhere")
        ui.request_move("crate", (0.3, 0.4, 0.9))
        ui.request_save()
        ui.request_save("copy.toml")  # relative to the scene's folder, not to the new working directory
        settle(ui)
        assert ui.status_text == "saved the scene to copy.toml", ui.status_text
        for name in ("s.toml", "copy.toml"):
            assert load_scene(repo_like / "scenes" / name, resolve=False).movable[0].position == (0.3, 0.4, 0.9)
        assert sorted(p.name for p in (repo_like.parent / "elsewhere").iterdir()) == []
    finally:
        ui.stop()


# ------------------------------------------------------------------------------------------ (c) values


@pytest.mark.parametrize("size, position, why", [
    ((0.01, 0.1, 0.1), (0.45, 0.0, 1.35), "add box: size[0] = 0.01 m is outside 0.02..1 m"),
    ((0.1, 1.5, 0.1), (0.45, 0.0, 1.35), "add box: size[1] = 1.5 m is outside"),
    ((0.1, 0.1, math.nan), (0.45, 0.0, 1.35), "add box: size[2] = nan is not a finite number"),
    ((0.1, 0.1), (0.45, 0.0, 1.35), "add box: size has 2 numbers, expected 3"),
    (("big", 0.1, 0.1), (0.45, 0.0, 1.35), "add box: size = "),
    ((0.1, 0.1, 0.1), (0.45, 0.0, 9.0), "add box: position[2] = 9.0 m is outside the workspace 0..2.25 m"),
    ((0.1, 0.1, 0.1), (-2.0, 0.0, 1.0), "add box: position[0] = -2.0 m is outside the workspace"),
    ((0.1, 0.1, 0.1), (0.4, math.inf, 1.0), "add box: position[1] = inf is not a finite number"),
], ids=["thin", "huge", "nan-size", "short-size", "text-size", "high", "far", "inf-position"])
def test_out_of_range_boxes_are_refused(ui, wb, size, position, why):
    before = _state(wb)
    ui.request_add_box(size=size, position=position)
    settle(ui)
    refused(ui, why)
    assert _state(wb) == before and set(ui.obstacles.gizmos) == set(wb.obstacles)


def test_box_count_is_bounded(wb):
    ui = WorkbenchApp(wb, port=0, frame_loop=False, bounds=InputBounds(max_boxes=3)).start()
    try:
        ui.request_add_box()
        settle(ui)
        assert len(wb.obstacles) == 3
        before = _state(wb)
        ui.request_add_box(position=(0.3, 0.3, 1.2))
        settle(ui)
        refused(ui, "add box: already 3 movable boxes (at most 3)")
        assert _state(wb) == before
        ui.request_remove_box("box1")
        ui.request_add_box(position=(0.3, 0.3, 1.2))  # room again
        settle(ui)
        assert len(wb.obstacles) == 3 and ui.status_text.startswith("replan")
    finally:
        ui.stop()


@pytest.mark.parametrize("position, wxyz, why", [
    ((0.4, 0.0, 50.0), (1.0, 0.0, 0.0, 0.0), "move crate: position[2] = 50.0 m is outside the workspace"),
    ((math.nan, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), "move crate: position[0] = nan is not a finite number"),
    ((0.4, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0), "move crate: wxyz = [0.0, 0.0, 0.0, 0.0] is not a rotation"),
], ids=["high", "nan", "zero-quaternion"])
def test_out_of_range_moves_are_refused_and_the_gizmo_goes_back(ui, wb, position, wxyz, why):
    before = _state(wb)
    ui.request_move("crate", position, wxyz, from_gizmo=True)
    settle(ui)
    refused(ui, why)
    assert _state(wb) == before
    np.testing.assert_allclose(ui.obstacles.gizmos["crate"].position, wb.obstacles["crate"].position)


def test_a_gizmo_dragged_out_of_the_workspace_over_the_websocket_is_put_back(app, wb):
    start = tuple(wb.obstacles["parcel"].position)

    async def scenario():
        async with ViserWsClient(app.port) as c:
            for type_, fields in c.drag("/movable/parcel", [((0.5, 0.0, 1.0e6), (1.0, 0.0, 0.0, 0.0))]):
                await c.send(type_, **fields)
            await asyncio.sleep(0.2)
            assert app.wait_idle(10)
            await asyncio.sleep(0.2)
            return [m for m in c.messages if m.get("type") == "SetPositionMessage" and m.get("name") == "/movable/parcel"]

    moves = asyncio.run(asyncio.wait_for(scenario(), 60))
    refused(app, "move parcel: position[2] = 1000000.0 m is outside the workspace")
    assert tuple(wb.obstacles["parcel"].position) == start
    assert moves and np.allclose(moves[-1]["position"], start)  # the browser was told where the box really is


def _valid_ik(ui, wb):
    ui.request_authoring(True)
    T = wb.robot.fk(wb.nodes[wb.node_names["ready"]])
    T[:3, 3] += (0.0, 0.15, 0.0)
    ui.request_ik(T[:3, 3], _wxyz(T[:3, :3]))
    settle(ui)
    assert ui._ik_ok


@pytest.mark.parametrize("name, why", [
    ("p" * 65, "cannot add pose: name 'ppppp"),
    ("x" * 1_000_000, "cannot add pose: name 'xxxxx"),
    ("   ", "cannot add pose: the name is empty"),
    ("two\nlines", 'cannot add pose: "two\\nlines" is not a valid name'),  # the scene's own rule, escaped to one line
], ids=["65-chars", "megabyte", "blank", "newline"])
def test_bad_pose_names_are_refused(ui, wb, name, why):
    _valid_ik(ui, wb)
    before = _state(wb)
    ui.request_add_pose(name)
    settle(ui)
    text = refused(ui, "")
    assert why in text or text.startswith("error: " + why), text
    assert _state(wb) == before and set(ui.roadmap.labels) == set(wb.node_names)


def test_a_too_long_rename_is_refused(ui, wb):
    before = _state(wb)
    ui.request_rename_pose("ready", "r" * 65)
    settle(ui)
    refused(ui, "cannot rename pose \"ready\": name 'rrrr")
    assert _state(wb) == before


def test_pose_count_is_bounded(wb):
    ui = WorkbenchApp(wb, port=0, frame_loop=False, bounds=InputBounds(max_poses=len(wb.node_names) + 1)).start()
    try:
        _valid_ik(ui, wb)
        ui.request_add_pose("probe")
        settle(ui)
        assert "probe" in wb.node_names
        before = _state(wb)
        ui.request_add_pose("probe2")
        settle(ui)
        refused(ui, f'cannot add pose "probe2": already {len(wb.node_names)} named poses (at most {len(wb.node_names)})')
        assert _state(wb) == before
    finally:
        ui.stop()


def test_a_megabyte_pose_name_typed_into_the_page_is_cleared_and_refused(app, wb):
    """The real path: the text field's value set over the websocket, then the button clicked. The field is
    cleared at once (viser would replay a kept value to every client that connects), the add is refused."""
    app.request_authoring(True)
    settle(app)
    assert app._ik_ok  # the arm rests at home, a valid configuration
    before = _state(wb)
    big = 1 << 20

    async def scenario():
        async with ViserWsClient(app.port) as c:
            field = c.find("GuiTextMessage", label="new pose name")
            button = c.find("GuiButtonMessage", label="Add pre-grasp pose")
            await c.send("GuiUpdateMessage", uuid=field["uuid"], updates={"value": "n" * big})
            deadline = time.monotonic() + 10
            while app.pose_name.value and time.monotonic() < deadline:
                await asyncio.sleep(0.02)
            status = app.status_text
            await c.send("GuiUpdateMessage", uuid=button["uuid"], updates={"value": True})
            await asyncio.sleep(0.3)
            assert app.wait_idle(10)
        async with ViserWsClient(app.port) as late:  # what a browser connecting now is sent for the field
            sizes = [len(m["updates"]["value"]) for m in late.messages if m.get("type") == "GuiUpdateMessage"
                     and m.get("uuid") == field["uuid"] and "value" in m.get("updates", {})]
            sizes += [len(m["value"]) for m in late.messages if m.get("type") == "GuiTextMessage"
                      and m.get("uuid") == field["uuid"]]
        return status, sizes

    status, sizes = asyncio.run(asyncio.wait_for(scenario(), 60))
    assert app.pose_name.value == ""
    assert status == f"error: new pose name: at most 64 characters (got {big}); cleared"
    assert sizes and max(sizes) <= 64, sizes
    refused(app, "cannot add pose: the name is empty")
    assert _state(wb) == before


def test_bounds_validate_themselves():
    with pytest.raises(ValueError, match="box_size_m"):
        InputBounds(box_size_m=(0.0, 1.0))
    with pytest.raises(ValueError, match="workspace"):
        InputBounds(workspace_lo_m=(0.0, 0.0, 1.0), workspace_hi_m=(1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="max_poses"):
        InputBounds(max_poses=-1)
    b = InputBounds.around((0.0, 0.0, 0.75))
    assert b.workspace_lo_m == (-1.5, -1.5, 0.0) and b.workspace_hi_m == (1.5, 1.5, 2.25)

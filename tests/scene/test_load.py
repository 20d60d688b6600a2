"""load_scene: every class of bad input is one SceneError line naming file, field and value."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chekhov_app import SceneError
from chekhov_app.scene import Box, GoalChange, Pose, Push, load_scene, scene_from_toml
from chekhov_app.scene.load import MAX_FILE_BYTES

MESH = '\n[[static]]\nname = "m"\ntype = "mesh"\nfile = "{file}"\nposition = [0.5, 0.5, 1.0]\n'
LIMITS = '[robot.limits]\n{body}\n\n[[static]]\nname = "table"'

# (id, text to replace in base, replacement, expected field, expected value/problem text)
BROKEN = [
    ("unknown top-level section", "[roadmap]\n", "[extras]\na = 1\n\n[roadmap]\n", "extras", "unknown key"),
    ("unknown key", 'type = "box"\nsize', 'type = "box"\ncolour = "red"\nsize', 'static[0] "table".colour', "unknown key"),
    ("misspelt key", "neighbors = 6", "neighbours = 6", "roadmap.neighbours", "did you mean 'neighbors'"),
    ("wrong type string", "samples = 50", 'samples = "many"', "roadmap.samples", '"many"'),
    ("float for an integer", "samples = 50", "samples = 50.0", "roadmap.samples", "50.0"),
    ("bool for a number", "mount_yaw = 0.0", "mount_yaw = true", "robot.mount_yaw", "true"),
    ("date for a number", "mount_yaw = 0.0", "mount_yaw = 1979-05-27", "robot.mount_yaw", "1979-05-27"),
    ("table for an array", "[roadmap]", "[[roadmap]]", "roadmap", "expected a table"),
    ("array for a table", "[[movable]]", "[movable]", "movable", "expected an array of tables"),
    ("wrong length", "q = [0.0, -1.9, 0.0, 3.1, 0.0, 0.0, 0.0]", "q = [0.0, -1.9, 0.0, 3.1, 0.0, 0.0]", 'pose[0] "home".q', "expected 7 numbers, got 6"),
    ("NaN", "position = [0.9, -0.6, 0.8]", "position = [0.9, nan, 0.8]", 'static[2] "ball".position[1]', "nan"),
    ("infinity", "radius = 0.03", "radius = inf", 'static[1] "post".radius', "inf"),
    ("negative size", "size = [1.2, 1.6, 0.05]", "size = [1.2, -1.6, 0.05]", 'static[0] "table".size[1]', "-1.6"),
    ("oversized box", "size = [0.12, 0.12, 0.12]", "size = [0.12, 0.12, 50.0]", 'movable[0] "crate".size[2]', "50.0"),
    ("position far away", "position = [0.55, 0.3, 0.81]", "position = [0.55, 300.0, 0.81]", 'movable[0] "crate".position[1]', "300.0"),
    ("zero quaternion", "position = [0.55, 0.3, 0.81]", "position = [0.55, 0.3, 0.81]\nwxyz = [0, 0, 0, 0]", 'movable[0] "crate".wxyz', "zero length"),
    ("joint out of limits", "q = [0.3, 0.8, 0.0, 1.6, 0.0, 0.7, 0.0]", "q = [0.3, 0.8, 0.0, 3.5, 0.0, 0.7, 0.0]", 'pose[1] "bin".q[3]', "3.5 is outside the joint limits [-0.9, 3.1]"),
    ("joint out of overridden limits", '[[static]]\nname = "table"', LIMITS.format(body="position_upper = [0.2, 2.0, 2.8, 3.1, 1.24, 1.57, 2.95]"), 'pose[1] "bin".q[0]', "0.3 is outside the joint limits [-2.6, 0.2]"),
    ("limits widened", '[[static]]\nname = "table"', LIMITS.format(body="velocity = [9.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]"), "robot.limits.velocity[0]", "9.0 is above the hardware limit"),
    ("unknown limits field", '[[static]]\nname = "table"', LIMITS.format(body="speed = [1, 1, 1, 1, 1, 1, 1]"), "robot.limits.speed", "unknown key"),
    ("limits lower above upper", '[[static]]\nname = "table"', LIMITS.format(body="position_lower = [-2.6, -2.0, -2.8, -0.9, 1.3, -1.57, -2.95]"), "robot.limits.position_lower[4]", "1.3"),
    ("duplicate pose name", 'name = "bin"\nq', 'name = "home"\nq', 'pose[1] "home".name', "already used by pose[0]"),
    ("duplicate obstacle name", 'name = "crate"', 'name = "table"', 'movable[0] "table".name', "already used by static[0]"),
    ("invalid name", 'name = "bin"\nq', 'name = "b in"\nq', "pose[1].name", '"b in" is not a valid name'),
    ("name with a newline", 'name = "bin"\nq', 'name = "b\\nin"\nq', "pose[1].name", '"b\\nin"'),
    ("unknown goal pose", '{ pose = "bin", window', '{ pose = "nowhere", window', 'task[0] "pick".goals[0].pose', '"nowhere" is not a pose'),
    ("unknown start pose", 'start = "home"', 'start = "attic"', 'task[0] "pick".start', '"attic"'),
    ("missing required key", 'start = "home"\n', "", 'task[0] "pick".start', "missing"),
    ("unknown task", 'task = "pick"', 'task = "pik"', 'scenario[0] "push".task', '"pik" is not a task'),
    ("window a > b", "window = [0.5, 8.0]", "window = [8.0, 0.5]", 'task[0] "pick".goals[0].window', "[8, 0.5] is empty"),
    ("negative window", "window = [0.5, 8.0]", "window = [-0.5, 8.0]", 'task[0] "pick".goals[0].window[0]', "-0.5"),
    ("duration below the windows", "duration = [1.0, 20.0]", "duration = [0.1, 0.3]", 'task[0] "pick".duration', "0.5"),
    ("unknown disturbance kind", 'kind = "push"', 'kind = "shove"', 'scenario[0] "push".disturbance[0].kind', '"shove" is not one of'),
    ("push link out of range", "link = 4", "link = 0", 'scenario[0] "push".disturbance[0].link', "0 is outside [1, 7]"),
    ("disturbances out of order", "at_s = 1.0", "at_s = 5.0", 'scenario[0] "push".disturbance[1].at_s', "1.5 is before"),
    ("moving a static obstacle", 'at_s = 2.0\nname = "dropped"', 'at_s = 2.0\nname = "table"', 'scenario[0] "push".disturbance[2].name', "static obstacle"),
    ("adding an existing obstacle", 'name = "dropped"\nsize', 'name = "crate"\nsize', 'scenario[0] "push".disturbance[1].name', '"crate" is already an obstacle'),
    ("too many roadmap nodes", "samples = 50", "samples = 6000", "roadmap.samples", "6000 is outside [0, 5000]"),
    ("both q and a tool pose", "q = [0.3, 0.8, 0.0, 1.6, 0.0, 0.7, 0.0]", "q = [0.3, 0.8, 0.0, 1.6, 0.0, 0.7, 0.0]\ntool_position = [0.5, 0, 1]\ntool_wxyz = [0, 1, 0, 0]", 'pose[1] "bin".q', "not both"),
    ("tool pose without rotation", "q = [0.3, 0.8, 0.0, 1.6, 0.0, 0.7, 0.0]", "tool_position = [0.5, 0, 1]", 'pose[1] "bin".tool_wxyz', "missing"),
    ("malformed TOML", "samples = 50", "samples = ", "line ", "malformed TOML: Invalid value"),
    ("malformed TOML duplicate table", "[roadmap]", "[robot]", "line ", "malformed TOML"),
    ("mesh path escaping the folder", "[[movable]]", MESH.format(file="../outside.stl") + "\n[[movable]]", 'static[3] "m".file', '"../outside.stl" leaves'),
    ("absolute mesh path", "[[movable]]", MESH.format(file="/etc/mesh.stl") + "\n[[movable]]", 'static[3] "m".file', "is absolute"),
    ("missing mesh file", "[[movable]]", MESH.format(file="meshes/none.stl") + "\n[[movable]]", 'static[3] "m".file', '"meshes/none.stl" is not a readable file'),
    ("unsupported mesh type", "[[movable]]", MESH.format(file="part.gltf") + "\n[[movable]]", 'static[3] "m".file', "unsupported suffix"),
]


def _broken(base: str, old: str, new: str) -> str:
    assert old in base, f"test bug: {old!r} not in the base scene"
    return base.replace(old, new, 1)


def _assert_one_line(err: SceneError, path: Path, field: str, value: str) -> None:
    text = str(err)
    assert "\n" not in text and "\r" not in text
    assert text.startswith(f"{path}: "), text
    assert field in text, text
    assert value in text, text
    assert err.file == str(path)


def test_base_scene_is_valid(base, write):
    scene = load_scene(write(base), resolve=False)
    assert [p.name for p in scene.poses] == ["home", "bin"]
    assert scene.task("pick").goals[0].window == (0.5, 8.0)
    assert isinstance(scene.scenario("push").disturbances[0], Push)
    assert scene.scenario("push").disturbances[1].box == Box("dropped", (0.2, 0.2, 0.2), (0.5, 0.0, 1.0))


@pytest.mark.parametrize("case", BROKEN, ids=[b[0] for b in BROKEN])
def test_bad_input_is_one_line_naming_file_field_value(base, write, case):
    _, old, new, field, value = case
    path = write(_broken(base, old, new))
    before = path.read_bytes()
    with pytest.raises(SceneError) as info:
        load_scene(path, resolve=False)
    _assert_one_line(info.value, path, field, value)
    assert path.read_bytes() == before  # a failed load never touches the file


def test_malformed_toml_reports_line_and_column(base, write):
    path = write(_broken(base, "samples = 50", "samples = "))
    with pytest.raises(SceneError) as info:
        load_scene(path, resolve=False)
    line = base.splitlines().index("samples = 50") + 1
    assert info.value.field == f"line {line}, column 11"


def test_deeply_nested_toml_is_one_line(base, write):
    path = write("a = " + "[" * 5000)
    with pytest.raises(SceneError) as info:
        load_scene(path, resolve=False)
    assert "\n" not in str(info.value) and "malformed TOML" in str(info.value)


@pytest.mark.parametrize(
    "content, problem",
    [(b"[scene]\nname = \"\xff\"\n", "not UTF-8"), (b"x" * (MAX_FILE_BYTES + 1), "larger than")],
    ids=["not utf-8", "too large"],
)
def test_unreadable_bytes(base, tmp_path, content, problem):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(SceneError, match=problem) as info:
        load_scene(path, resolve=False)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_missing_file_and_directory(base, tmp_path):
    with pytest.raises(SceneError, match="no such file"):
        load_scene(tmp_path / "nope.toml")
    with pytest.raises(SceneError, match="directory"):
        load_scene(tmp_path)


def test_byte_order_mark_is_accepted(base, tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + base.encode())
    assert load_scene(path, resolve=False).name == "base"


def _box_stl(path: Path, extents=(0.1, 0.2, 0.3)) -> None:
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=extents).export(path)


def test_mesh_inside_the_folder_loads(base, write, tmp_path):
    _box_stl(tmp_path / "meshes" / "part.stl")
    scene = load_scene(write(_broken(base, "[[movable]]", MESH.format(file="meshes/part.stl") + "\n[[movable]]")), resolve=False)
    from chekhov_app.scene import read_mesh

    mesh = scene.obstacle("m")
    assert mesh.file == "meshes/part.stl"
    assert read_mesh(tmp_path, mesh).extents == pytest.approx([0.1, 0.2, 0.3])


def test_mesh_symlink_leaving_the_folder_is_rejected(base, tmp_path):
    outside = tmp_path / "outside"
    scene_dir = tmp_path / "scene"
    _box_stl(outside / "part.stl")
    scene_dir.mkdir()
    os.symlink(outside / "part.stl", scene_dir / "link.stl")
    path = scene_dir / "s.toml"
    path.write_text(_broken(base, "[[movable]]", MESH.format(file="link.stl") + "\n[[movable]]"))
    with pytest.raises(SceneError) as info:
        load_scene(path, resolve=False)
    _assert_one_line(info.value, path, 'static[3] "m".file', "resolves outside")


@pytest.mark.parametrize(
    "content, problem",
    [(b"solid x\nnot really an stl\n", "holds no triangles|not a readable mesh"), (None, "across")],
    ids=["garbage", "scaled too large"],
)
def test_bad_mesh_content(base, write, tmp_path, content, problem):
    if content is None:
        _box_stl(tmp_path / "big.stl", extents=(1.0, 1.0, 1.0))
        text = _broken(base, "[[movable]]", MESH.format(file="big.stl") + "scale = 10.0\n\n[[movable]]")
    else:
        (tmp_path / "big.stl").write_bytes(content)
        text = _broken(base, "[[movable]]", MESH.format(file="big.stl") + "\n[[movable]]")
    with pytest.raises(SceneError, match=problem) as info:
        load_scene(write(text), resolve=False)
    assert 'static[3] "m"' in str(info.value) and "\n" not in str(info.value)


def test_goal_change_checks_goal_index_and_pose(base, write):
    extra = '\n[[scenario.disturbance]]\nkind = "goal_change"\nat_s = 3.0\ngoal = {goal}\npose = "{pose}"\n'
    scene = load_scene(write(base + extra.format(goal=1, pose="bin")), resolve=False)
    assert scene.scenario("push").disturbances[-1] == GoalChange(3.0, 1, "bin")
    with pytest.raises(SceneError, match=r'disturbance\[3\]\.goal: 2 is not a goal index'):
        load_scene(write(base + extra.format(goal=2, pose="bin")), resolve=False)
    with pytest.raises(SceneError, match=r'disturbance\[3\]\.pose: "attic"'):
        load_scene(write(base + extra.format(goal=0, pose="attic")), resolve=False)


def test_obstacle_added_then_removed_can_be_added_again(base, write):
    extra = (
        '\n[[scenario.disturbance]]\nkind = "obstacle_remove"\nat_s = 3.0\nname = "dropped"\n'
        '\n[[scenario.disturbance]]\nkind = "obstacle_add"\nat_s = 4.0\nname = "dropped"\nsize = [0.1, 0.1, 0.1]\nposition = [0.5, 0.0, 1.2]\n'
    )
    assert len(load_scene(write(base + extra), resolve=False).scenario("push").disturbances) == 5
    moved_after_removal = base + extra.split("\n[[scenario.disturbance]]\nkind = \"obstacle_add\"")[0] + (
        '\n[[scenario.disturbance]]\nkind = "obstacle_move"\nat_s = 5.0\nname = "dropped"\nposition = [0, 0, 1]\n'
    )
    with pytest.raises(SceneError, match=r"disturbance\[4\]\.name: \"dropped\" is not a movable obstacle at that time"):
        load_scene(write(moved_after_removal), resolve=False)


def test_defaults_of_omitted_fields(base, write):
    scene = scene_from_toml('[scene]\nname = "empty"\n')
    assert scene.robot.mount_position == (0.0, 0.0, 0.75) and scene.robot.mount_yaw == 0.0
    assert (scene.roadmap.samples, scene.roadmap.neighbors, scene.roadmap.objective) == (300, 8, "duration")
    assert scene.static == scene.movable == scene.poses == scene.tasks == scene.scenarios == ()
    push = Push(at_s=0.0, link=3, force_n=(1, 2, 3))
    assert push.duration_s == 0.1 and push.torque_nm == (0.0, 0.0, 0.0) and push.force_n == (1.0, 2.0, 3.0)
    assert Pose("p", q=[0] * 7).q == (0.0,) * 7


@st.composite
def _mangled(draw, text: str) -> str:
    lines = text.splitlines(keepends=True)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["delete", "duplicate", "char", "truncate", "swap"]))
        i = draw(st.integers(0, len(lines) - 1))
        if op == "delete" and len(lines) > 1:
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "char" and lines[i]:
            k = draw(st.integers(0, len(lines[i]) - 1))
            lines[i] = lines[i][:k] + draw(st.sampled_from(list('[]{}"=,.-0123456789e\n\\ xq#'))) + lines[i][k + 1 :]
        elif op == "truncate":
            lines = lines[: i + 1]
    return "".join(lines)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mangled_files_never_escape_as_tracebacks(base, tmp_path, data):
    path = tmp_path / "fuzz.toml"
    path.write_text(data.draw(_mangled(base)), encoding="utf-8")
    try:
        load_scene(path, resolve=False)
    except SceneError as err:
        text = str(err)
        assert "\n" not in text and text.startswith(f"{path}: ")
        assert err.field or "cannot read" in text or "malformed" in text


def test_the_documented_example_is_a_valid_scene():
    import chekhov_app.scene as scene_module

    block = scene_module.__doc__.split(".. code-block:: toml")[1].split("Public API")[0]
    text = "\n".join(line[4:] for line in block.splitlines())
    scene = scene_from_toml(text, file="chekhov_app/scene/__init__.py")
    assert {p.name for p in scene.poses} == {"home", "above_bin"} and scene.scenarios[0].disturbances[0].link == 4
    assert scene.robot.limits.velocity[0] == 1.0

"""save_scene: canonical TOML that loads back equal, written atomically, never half-written."""

from __future__ import annotations

import os
import shutil
import stat
import tomllib
import warnings
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chekhov_app import SceneError
from chekhov_app.robot.limits import Limits
from chekhov_app.scene import (
    Box,
    Cylinder,
    Delay,
    Freeze,
    Goal,
    GoalChange,
    Mesh,
    ModelError,
    Noise,
    ObstacleAdd,
    ObstacleMove,
    ObstacleRemove,
    Pose,
    Push,
    RoadmapParams,
    RobotSpec,
    Scenario,
    Scene,
    Sphere,
    Task,
    load_scene,
    save_scene,
    scene_from_toml,
    scene_to_toml,
)
from chekhov_app.scene import save as save_module
from chekhov_app.scene.disturbance import MOTOR_TORQUE_NM

HW = Limits()
names = st.from_regex(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,15}", fullmatch=True)


def fl(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vec(n: int, lo: float, hi: float) -> st.SearchStrategy[tuple]:
    return st.tuples(*[fl(lo, hi)] * n)


quats = vec(4, -1, 1).filter(lambda q: sum(x * x for x in q) > 1e-4)
positions = vec(3, -10, 10)
sizes = vec(3, 1e-6, 5).filter(lambda s: min(s) > 0)
joint_q = st.tuples(*[fl(float(lo), float(hi)) for lo, hi in zip(HW.position_lower, HW.position_upper)])


@st.composite
def scenes(draw) -> Scene:
    obstacle_names = draw(st.lists(names, min_size=0, max_size=6, unique=True))
    n_static = draw(st.integers(0, len(obstacle_names)))
    static = []
    for n in obstacle_names[:n_static]:
        kind = draw(st.sampled_from(["box", "sphere", "cylinder"]))
        if kind == "box":
            static.append(Box(n, draw(sizes), draw(positions), draw(quats)))
        elif kind == "sphere":
            static.append(Sphere(n, draw(fl(1e-3, 5)), draw(positions)))
        else:
            static.append(Cylinder(n, draw(fl(1e-3, 5)), draw(fl(1e-3, 5)), draw(positions), draw(quats)))
    movable = [Box(n, draw(sizes), draw(positions), draw(quats)) for n in obstacle_names[n_static:]]
    pose_names = draw(st.lists(names, min_size=1, max_size=5, unique=True))
    poses = []
    for n in pose_names:
        if draw(st.booleans()):
            poses.append(Pose(n, q=draw(joint_q)))
        else:
            seed = draw(st.none() | joint_q)
            poses.append(Pose(n, tool_position=draw(positions), tool_wxyz=draw(quats), seed=seed))
    lo = draw(st.none() | vec(3, -5, 4))
    roadmap = RoadmapParams(
        samples=draw(st.integers(0, 4000)),
        neighbors=draw(st.integers(1, 64)),
        seed=draw(st.integers(0, 2**63 - 1)),
        margin_m=draw(fl(0, 0.2)),
        objective=draw(st.sampled_from(["duration", "path_length", "energy"])),
        edge_resolution_rad=draw(fl(1e-4, 0.5)),
        workspace_lo=lo,
        workspace_hi=None if lo is None else tuple(x + draw(fl(0.01, 5)) for x in lo),
    )
    scale = draw(st.none() | fl(0.2, 1.0))
    limits = HW if scale is None else Limits(velocity=HW.velocity * scale, acceleration=HW.acceleration * (1 + scale))
    robot = RobotSpec(draw(positions), draw(fl(-3.14159, 3.14159)), limits)
    tasks = []
    for t_name in draw(st.lists(names, min_size=0, max_size=3, unique=True)):
        goals, t = [], 0.0
        for _ in range(draw(st.integers(1, 4))):
            t += draw(fl(0.0, 5.0))
            window = None if draw(st.booleans()) else (max(0.0, t - draw(fl(0, 2))), t + draw(fl(0, 2)))
            goals.append(Goal(draw(st.sampled_from(pose_names)), window))
        duration = None if draw(st.booleans()) else (draw(fl(0, t)), t + draw(fl(0.01, 10)))
        tasks.append(Task(t_name, draw(st.sampled_from(pose_names)), tuple(goals), duration))
    scenarios = []
    if tasks:
        for s_name in draw(st.lists(names, min_size=0, max_size=3, unique=True)):
            task = draw(st.sampled_from(tasks))
            at = sorted(draw(st.lists(fl(0, 100), max_size=6)))
            present = [b.name for b in movable]
            ds = []
            for k, a in enumerate(at):
                kind = draw(st.sampled_from(["push", "delay", "freeze", "goal", "move", "add", "remove", "model", "noise"]))
                if kind == "push":
                    link = draw(st.integers(1, 7))  # components inside the push bounds' magnitudes (disturbance.py)
                    t = 2 * MOTOR_TORQUE_NM[link - 1] / 3**0.5 * 0.999
                    ds.append(Push(a, link, draw(vec(3, -577, 577)), draw(fl(1e-3, 2)), draw(vec(3, -t, t))))
                elif kind == "delay":
                    ds.append(Delay(a, draw(fl(1e-3, 60))))
                elif kind == "freeze":
                    ds.append(Freeze(a, draw(fl(1e-3, 60))))
                elif kind == "goal":
                    ds.append(GoalChange(a, draw(st.integers(0, len(task.goals) - 1)), draw(st.sampled_from(pose_names))))
                elif kind == "move" and present:
                    ds.append(ObstacleMove(a, draw(st.sampled_from(present)), draw(positions), draw(st.none() | quats), draw(fl(0, 60))))
                elif kind == "remove" and present:
                    gone = draw(st.sampled_from(present))
                    present.remove(gone)
                    ds.append(ObstacleRemove(a, gone))
                elif kind == "add":
                    new = f"added_{k}"
                    if new not in present and new not in obstacle_names:
                        present.append(new)
                        ds.append(ObstacleAdd(a, Box(new, draw(sizes), draw(positions), draw(quats))))
                elif kind == "model":
                    ds.append(ModelError(a, draw(st.tuples(*[fl(0.1, 10)] * 7))))
                elif kind == "noise":
                    ds.append(Noise(a, draw(fl(0, 0.5)), draw(fl(0, 5)), draw(st.none() | fl(1e-3, 100)), draw(st.integers(0, 2**63 - 1))))
            scenarios.append(Scenario(s_name, task.name, draw(st.text(max_size=40)), tuple(ds)))
    return Scene(
        name=draw(names),
        description=draw(st.text(max_size=60)),
        robot=robot,
        static=tuple(static),
        movable=tuple(movable),
        poses=tuple(poses),
        roadmap=roadmap,
        tasks=tuple(tasks),
        scenarios=tuple(scenarios),
    )


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_generated_scenes_round_trip_through_text(scene):
    text = scene_to_toml(scene)
    back = scene_from_toml(text)
    assert back == scene
    assert scene_to_toml(back) == text  # canonical: a second save writes the same bytes


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(scene=scenes())
def test_generated_scenes_round_trip_through_files(tmp_path, scene):
    path = tmp_path / "round.toml"
    saved = save_scene(scene, path)
    assert saved.path == path and saved == scene
    assert load_scene(path, resolve=False) == scene


def test_base_scene_round_trips_and_reads_well(write, base, tmp_path):
    scene = load_scene(write(base), resolve=False)
    out = tmp_path / "out.toml"
    save_scene(scene, out)
    assert load_scene(out, resolve=False) == scene
    text = out.read_text()
    assert "q = [0.0, -1.9, 0.0, 3.1, 0.0, 0.0, 0.0]\n" in text  # vectors stay on one line
    assert '    { pose = "bin", window = [0.5, 8.0] },\n' in text


def test_mesh_scene_round_trips_and_save_checks_the_mesh_at_the_new_place(tmp_path):
    import trimesh

    (tmp_path / "a" / "meshes").mkdir(parents=True)
    (tmp_path / "b").mkdir()
    trimesh.creation.box(extents=(0.2, 0.2, 0.2)).export(tmp_path / "a" / "meshes" / "fixture.stl")
    scene = Scene(name="m", static=(Mesh("fixture", "meshes/fixture.stl", (0.5, 0, 0.9), scale=0.5),))
    save_scene(scene, tmp_path / "a" / "m.toml")
    assert load_scene(tmp_path / "a" / "m.toml") == scene
    with pytest.raises(SceneError, match=r'm\.toml: static\[0\] "fixture"\.file: "meshes/fixture\.stl" is not a readable file'):
        save_scene(scene, tmp_path / "b" / "m.toml")
    assert not (tmp_path / "b" / "m.toml").exists() and os.listdir(tmp_path / "b") == []


@pytest.fixture
def existing(write, base):
    path = write(base, "scene.toml")
    return path, path.read_bytes(), load_scene(path, resolve=False)


def _only(path: Path) -> list[str]:
    return sorted(os.listdir(path.parent))


def test_failed_replace_leaves_the_old_file_byte_identical(existing, monkeypatch):
    path, before, scene = existing
    edited = scene.with_pose(Pose.joints("extra", [0.1] * 7))

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(save_module.os, "replace", broken_replace)
    with pytest.raises(SceneError) as info:
        save_scene(edited, path)
    assert str(info.value) == f"{path}: cannot write: No space left on device"
    assert path.read_bytes() == before
    assert _only(path) == ["scene.toml"]  # the temporary file is gone


def test_a_folder_where_no_temporary_file_can_be_made_leaves_the_old_file(write, base):
    """What a read-only folder does to a save (the temporary file cannot be created), for any user, root included
    (root ignores directory permissions): the folder's file-name limit. The target's name fits (241 characters),
    its hidden temporary sibling does not (NAME_MAX is 255)."""
    path = write(base, "s" * 236 + ".toml")
    before, scene = path.read_bytes(), load_scene(path, resolve=False)
    with pytest.raises(SceneError) as info:
        save_scene(scene.with_pose(Pose.joints("extra", [0.1] * 7)), path)
    assert str(info.value) == f"{path}: cannot write: File name too long (creating a temporary file in {path.parent})"
    assert path.read_bytes() == before and _only(path) == [path.name]


def test_no_free_file_descriptor_leaves_the_old_file(existing):
    """The same refusal from the process side, no mocks: a save in a child whose open-file limit is used up."""
    import subprocess
    import sys
    import textwrap

    path, before, _ = existing
    script = textwrap.dedent(
        f"""
        import os, resource, sys, warnings
        from chekhov_app import SceneError
        from chekhov_app.scene import Pose, load_scene, save_scene
        scene = load_scene({str(path)!r}, resolve=False).with_pose(Pose.joints("extra", [0.1] * 7))
        warnings.simplefilter("ignore")  # the file cannot even be read, so its layout is not kept; it is not written
        free = os.open(os.devnull, os.O_RDONLY)
        os.close(free)
        resource.setrlimit(resource.RLIMIT_NOFILE, (free, resource.getrlimit(resource.RLIMIT_NOFILE)[1]))
        try:
            save_scene(scene, {str(path)!r})
        except SceneError as err:
            print(err)
            sys.exit(0)
        sys.exit("save_scene did not fail")
        """
    )
    done = subprocess.run([sys.executable, "-c", script], cwd=Path(__file__).resolve().parents[2], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout == f"{path}: cannot write: Too many open files (creating a temporary file in {path.parent})\n"
    assert path.read_bytes() == before and _only(path) == ["scene.toml"]


def test_invalid_scene_is_never_written(existing, tmp_path):
    path, before, scene = existing
    with pytest.raises(SceneError, match="expected a Scene"):
        save_scene({"name": "not a scene"}, path)  # type: ignore[arg-type]
    mesh_scene = scene.with_static(Mesh("ghost", "missing.stl", (0, 0, 1)))
    with pytest.raises(SceneError, match=r'static\[3\] "ghost"\.file'):
        save_scene(mesh_scene, path)
    assert path.read_bytes() == before and _only(path) == ["scene.toml"]


def test_unwritable_targets(existing, tmp_path):
    path, before, scene = existing
    with pytest.raises(SceneError, match="is a directory"):
        save_scene(scene, tmp_path)
    with pytest.raises(SceneError, match="cannot write: No such file or directory"):
        save_scene(scene, tmp_path / "no" / "such" / "dir.toml")


def test_existing_mode_and_symlink_are_kept(existing, tmp_path):
    path, _, scene = existing
    path.chmod(0o640)
    link = tmp_path / "link.toml"
    link.symlink_to(path)
    edited = scene.with_pose(Pose.joints("extra", [0.1] * 7))
    save_scene(edited, link)
    assert link.is_symlink() and stat.S_IMODE(path.stat().st_mode) == 0o640
    assert load_scene(path, resolve=False) == edited


def test_new_file_gets_umask_permissions(tmp_path, base, write):
    scene = load_scene(write(base), resolve=False)
    old = os.umask(0o022)
    try:
        save_scene(scene, tmp_path / "new.toml")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "new.toml").stat().st_mode) == 0o644


def test_float_edge_values_round_trip():
    tiny = 5e-324
    scene = Scene(
        name="edges",
        description='quotes " and \\ backslash\nnew line\r\n\ttab \x00 nul \u2028 sep \U0001f916',
        movable=(Box("b", (tiny, 1e-300 + 0.1, 5.0), (-0.0, 1e-17, -10.0), (0.1, 0.2, 0.3, 0.4)),),
        poses=(Pose.joints("p", np.nextafter(HW.position_upper, 0)),),
    )
    back = scene_from_toml(scene_to_toml(scene))
    assert back == scene and back.description == scene.description
    assert str(back.movable[0].position[0]) == "0.0"  # -0.0 is normalised


def test_write_failing_midway_leaves_the_old_file(existing):
    """A real failure of write(2), no mocks: a file-size rlimit makes the temporary file overflow."""
    import subprocess
    import sys
    import textwrap

    path, before, _ = existing
    script = textwrap.dedent(
        f"""
        import resource, signal, sys
        from chekhov_app import SceneError
        from chekhov_app.scene import Pose, load_scene, save_scene
        scene = load_scene({str(path)!r}, resolve=False).with_pose(Pose.joints("extra", [0.1] * 7))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (512, 512))
        try:
            save_scene(scene, {str(path)!r})
        except SceneError as err:
            print(err)
            sys.exit(0)
        sys.exit("save_scene did not fail")
        """
    )
    done = subprocess.run([sys.executable, "-c", script], cwd=Path(__file__).resolve().parents[2], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout == f"{path}: cannot write: File too large\n"
    assert path.read_bytes() == before and _only(path) == ["scene.toml"]


# ------------------------------------------------------------------- comments and layout (issue 19, bug 3)

REPO = Path(__file__).resolve().parents[2]
ROADMAP_COMMENT = "# " + "-" * 94 + " roadmap\n"


@pytest.fixture
def table(tmp_path):
    """A copy of the shipped default scene (a hand-written file full of comments): path, text, scene."""
    path = tmp_path / "wam_table.toml"
    shutil.copy(REPO / "scenes" / "wam_table.toml", path)
    text = path.read_text()
    assert text.count(ROADMAP_COMMENT) == 1 and "size = [0.30, 0.24, 0.01]\n" in text
    return path, text, load_scene(path, resolve=False)


def _saved(scene, path: Path) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a save that could not keep the layout would warn
        save_scene(scene, path)
    return path.read_text()


def test_saving_an_unchanged_scene_keeps_the_file_byte_identical(table):
    """Bug 3: a save dropped every comment and rewrote numbers (``[0.30, 0.24, 0.01]`` became ``[0.3, ...]``)."""
    path, text, scene = table
    before = path.read_bytes()
    save_scene(scene, path)
    assert path.read_bytes() == before


def test_a_moved_box_changes_only_its_position_line(table):
    path, text, scene = table
    crate = scene.obstacle("crate")
    out = _saved(scene.with_movable(replace(crate, position=(0.35, 0.45, 0.9))), path)
    assert out == text.replace("position = [0.30, 0.45, 0.81]\n", "position = [0.35, 0.45, 0.9]\n")


def test_an_added_pose_adds_only_its_lines(table):
    path, text, scene = table
    out = _saved(scene.with_pose(Pose.joints("new_pose", [0.1, 0.5, 0.0, 1.5, 0.0, 0.25, 0.0])), path)
    block = '[[pose]]\nname = "new_pose"\nq = [0.1, 0.5, 0.0, 1.5, 0.0, 0.25, 0.0]\n\n'
    assert out == text.replace(ROADMAP_COMMENT, block + ROADMAP_COMMENT)


def test_a_renamed_pose_changes_its_name_line_and_the_goals_that_name_it(table):
    path, text, scene = table
    out = _saved(scene.rename_pose("handover", "hand_out"), path)
    assert out == text.replace('name = "handover" ', 'name = "hand_out" ').replace('{ pose = "handover" }',
                                                                                 '{ pose = "hand_out" }')
    out = _saved(load_scene(path, resolve=False).rename_pose("hand_out", "give"), path)  # shorter: comment column kept
    assert out == text.replace('name = "handover"                   #', 'name = "give"                       #'
                               ).replace('{ pose = "handover" }', '{ pose = "give" }')


SPARE = '[[pose]]\nname = "spare"                      # a hand-written spare pose\nq = [0.0, 0.5, 0.0, 1.5, 0.0, 0.3, 0.0]\n\n'


@pytest.mark.parametrize("before", ['[[pose]]\nname = "home"', '[[pose]]\nname = "above_bin"', ROADMAP_COMMENT],
                         ids=["first", "middle", "last"])
def test_a_deleted_pose_loses_only_its_lines(table, before):
    path, text, _ = table
    with_spare = text.replace(before, SPARE + before, 1)
    path.write_text(with_spare)
    scene = load_scene(path, resolve=False)
    assert scene.pose("spare").q is not None
    assert _saved(scene.without_pose("spare"), path) == text


def test_fields_the_file_leaves_out_are_not_added(write):
    """A field whose value is the default stays out of a file that left it out, whatever fields the dataclasses have
    (written from ``dataclasses.fields``, so a field added later to RoadmapParams is covered too)."""
    path = write('[scene]\nname = "bare"   # nothing else\n\n[roadmap]\nsamples = 50  # few\n')
    scene = load_scene(path, resolve=False)
    assert all(getattr(scene.roadmap, f.name) == f.default for f in fields(RoadmapParams) if f.name != "samples")
    out = _saved(scene.with_pose(Pose.joints("p", [0.1] * 7)), path)
    assert out == ('[scene]\nname = "bare"   # nothing else\n\n[roadmap]\nsamples = 50  # few\n\n'
                   '[[pose]]\nname = "p"\nq = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]\n')
    out = _saved(replace(load_scene(path, resolve=False), roadmap=RoadmapParams(samples=60, neighbors=5)), path)
    assert out.startswith('[scene]\nname = "bare"   # nothing else\n\n[roadmap]\nsamples = 60  # few\nneighbors = 5\n\n')
    assert set(tomllib.loads(out)["roadmap"]) == {"samples", "neighbors"}


def test_a_new_file_gets_the_canonical_layout(table, tmp_path):
    _, _, scene = table
    out = tmp_path / "fresh.toml"
    assert _saved(scene, out) == scene_to_toml(scene)
    assert scene_to_toml(scene).startswith(save_module.HEADER) and "not kept" not in save_module.HEADER
    assert "keeps them" in save_module.HEADER


def test_the_old_header_that_said_comments_are_lost_is_replaced(base, write):
    path = write(save_module.OLD_HEADERS[0] + "\n" + base)
    scene = load_scene(path, resolve=False)
    assert _saved(scene, path) == save_module.HEADER + "\n" + base


def test_a_file_the_editor_cannot_follow_gets_the_canonical_layout_with_a_warning(write):
    path = write('# poses as one inline array, not [[pose]] sections\n'
                 'pose = [{ name = "a", q = [0.0, 0.5, 0.0, 1.5, 0.0, 0.3, 0.0] }]\n\n[scene]\nname = "inline"\n')
    scene = load_scene(path, resolve=False).with_pose(Pose.joints("b", [0.1] * 7))
    with pytest.warns(RuntimeWarning, match=r"comments and layout not kept, wrote the canonical layout \(pose is not"):
        save_scene(scene, path)
    assert path.read_text() == scene_to_toml(scene) and load_scene(path, resolve=False) == scene


def _commented(text: str) -> str:
    """``text`` with a comment after every value line and a comment line in front of every header."""
    out = []
    for i, line in enumerate(text.splitlines()):
        if line.startswith("["):
            out += [f"# about the next {line}", line]
        elif " = " in line and not line.endswith("["):
            out.append(f"{line}   # c{i}")
        else:
            out.append(line)
    return "\n".join(out) + "\n"


@st.composite
def edits(draw):
    """A scene, and the same scene with poses added, renamed and moved and movable boxes moved."""
    a = draw(scenes())
    b = a
    for p in a.poses:
        op = draw(st.sampled_from(["keep", "rename", "move"]))
        if op == "rename" and p.name + "_r" not in {q.name for q in b.poses}:
            b = b.rename_pose(p.name, p.name + "_r")
        elif op == "move" and p.q is not None:
            b = b.with_pose(Pose.joints(p.name, [v * 0.5 for v in p.q]))
    for k in range(draw(st.integers(0, 3))):
        if f"added{k}" not in {q.name for q in b.poses}:
            b = b.with_pose(Pose.joints(f"added{k}", [0.25] * 7))
    for m in a.movable:
        if draw(st.booleans()):
            b = b.with_movable(replace(m, position=draw(positions)))
    return a, b


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edits())
def test_edits_of_a_commented_file_load_back_equal_and_undo_to_the_same_bytes(ab):
    a, b = ab
    text = _commented(scene_to_toml(a))
    assert scene_from_toml(text) == a and save_module.edit_toml(text, a) == text
    edited = save_module.edit_toml(text, b)  # raises LayoutError instead of falling back
    assert scene_from_toml(edited) == b
    assert save_module.edit_toml(edited, a) == text  # every comment and line of a came through


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(scenes(), scenes())
def test_any_scene_can_be_written_over_any_commented_file(a, b):
    edited = save_module.edit_toml(_commented(scene_to_toml(a)), b)
    assert scene_from_toml(edited) == b

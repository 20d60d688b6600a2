"""``chekhov bench mbm``: the MotionBenchMaker problem parser, the hash-verified fetch and a 2-problem smoke run.

The smoke run reads ``fixtures/mbm`` (two problems written by hand in MBM's MoveIt YAML layout, not MBM's files);
the real sets are fetched only by the bench. The fetch tests replace the network with a function that answers as
the index would (or fails as offline), so they never leave this machine.
"""

from __future__ import annotations

import hashlib
import importlib.metadata as md
import io
import json
import math
import tarfile
import urllib.error
from pathlib import Path

import numpy as np
import pytest

from chekhov_app.bench import mbm_data as data
from chekhov_app.scene import Box, Cylinder, Sphere

FIXTURE = Path(__file__).parent / "fixtures" / "mbm"


def _has_robots() -> bool:
    try:
        md.distribution("example-robot-data")
    except md.PackageNotFoundError:
        return False
    return True


requires_robots = pytest.mark.skipif(
    not _has_robots(), reason="needs the optional 'robots' extra (example-robot-data): pip install -e '.[robots]'")

REQUEST = b"""start_state:
  joint_state:
    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
    position: [0, 0.1, 0.2, -1.0, 0.4, 1.5, 0.6]
goal_constraints:
  - joint_constraints:
      - {joint_name: panda_joint7, position: 0.7}
      - {joint_name: panda_joint1, position: 0.1}
      - {joint_name: panda_joint2, position: 0.2}
      - {joint_name: panda_joint3, position: 0.3}
      - {joint_name: panda_joint4, position: -1.4}
      - {joint_name: panda_joint5, position: 0.5}
      - {joint_name: panda_joint6, position: 1.6}
"""


def _scene(prim: str, dims: str, pose: str = "{position: [0.1, 0.2, 0.3], orientation: [0, 0, 0, 1]}") -> bytes:
    return (f"world:\n  collision_objects:\n    - id: thing\n      primitives:\n        - {{type: {prim}, dimensions: "
            f"{dims}}}\n      primitive_poses:\n        - {pose}\n").encode()


# ------------------------------------------------------------------------------------------ parser


def test_fixture_parses_every_shape_with_moveit_conventions():
    files = data.read_source(FIXTURE)
    assert data.problem_indices(files, "table_pick") == [1, 2]
    probs = data.load_problems(files, "table_pick")
    assert [p.index for p in probs] == [1, 2]
    table, bottle, ball = probs[0].obstacles
    assert isinstance(table, Box) and table.size == (0.8, 1.2, 0.04)
    # MoveIt's cylinder is [height, radius]; its quaternion x, y, z, w becomes our w, x, y, z
    assert isinstance(bottle, Cylinder) and (bottle.length, bottle.radius) == (0.24, 0.035)
    assert bottle.wxyz == pytest.approx((0.9659258263, 0.0, 0.0, 0.2588190451))
    assert isinstance(ball, Sphere) and ball.radius == 0.05
    np.testing.assert_allclose(probs[0].start, [0, -0.785, 0, -2.356, 0, 1.571, 0.785])
    np.testing.assert_allclose(probs[1].goal, [-0.8, -0.2, 0.2, -2.2, 0.1, 2.0, 0.5])


def test_request_joints_are_read_by_name_not_order():
    start, goal = data.parse_request(REQUEST, "r.yaml")
    np.testing.assert_allclose(start, [0, 0.1, 0.2, -1.0, 0.4, 1.5, 0.6])
    np.testing.assert_allclose(goal, [0.1, 0.2, 0.3, -1.4, 0.5, 1.6, 0.7])


def test_several_primitives_of_one_object_get_distinct_names():
    text = (b"world:\n  collision_objects:\n    - id: shelf\n      primitives:\n        - {type: box, dimensions: "
            b"[0.1, 0.1, 0.1]}\n        - {type: sphere, dimensions: [0.05]}\n      primitive_poses:\n"
            b"        - {position: [0, 0, 0], orientation: [0, 0, 0, 1]}\n"
            b"        - {position: [0, 0, 1], orientation: [0, 0, 0, 1]}\n")
    a, b = data.parse_scene(text, "s.yaml")
    assert (a.name, b.name) == ("shelf.0", "shelf.1") and b.position == (0.0, 0.0, 1.0)


@pytest.mark.parametrize("text, field", [
    (_scene("cylinder", "[0.1]"), "world.collision_objects[0].primitives[0].dimensions"),
    (_scene("cone", "[0.1, 0.2]"), "world.collision_objects[0].primitives[0].type"),
    (_scene("box", "[0.1, -0.2, 0.3]"), "world.collision_objects[0].primitives[0].dimensions"),
    (_scene("box", "[0.1, 0.2, .nan]"), "world.collision_objects[0].primitives[0].dimensions[2]"),
    (_scene("box", "[0.1, 0.2, 0.3]", "{position: [0, 0], orientation: [0, 0, 0, 1]}"),
     "world.collision_objects[0].primitive_poses[0].position"),
    (_scene("box", "[0.1, 0.2, 0.3]", "{position: [0, 0, 0], orientation: [0, 0, 0, 0]}"),
     "world.collision_objects[0].primitives[0].orientation"),
    (b"world: {}\n", "world.collision_objects"),
    (b"world:\n  collision_objects: [1]\n", "world.collision_objects[0]"),
    (b"world: [unclosed\n", "(file)"),
    (b"- just a list\n", "(file)"),
    (b"\xff\xfe", "(file)"),
])
def test_bad_scene_file_is_one_line_naming_file_and_field(text, field):
    with pytest.raises(data.MbmDataError) as err:
        data.parse_scene(text, "cage_panda/scene0007.yaml")
    msg = str(err.value)
    assert msg.startswith(f"cage_panda/scene0007.yaml: {field}: ") and "\n" not in msg


@pytest.mark.parametrize("edit, field", [
    ((b"panda_joint7]", b"panda_joint8]"), "start_state.joint_state"),
    ((b"position: [0, 0.1, 0.2, -1.0, 0.4, 1.5, 0.6]", b"position: [0, 0.1]"), "start_state.joint_state.position"),
    ((b"{joint_name: panda_joint5, position: 0.5}", b"{joint_name: panda_joint5, position: fast}"),
     "goal_constraints[0].joint_constraints[5].position"),
    ((b"{joint_name: panda_joint6, position: 1.6}", b"{position: 1.6}"),
     "goal_constraints[0].joint_constraints[6].joint_name"),
    ((b"      - {joint_name: panda_joint3, position: 0.3}\n", b""), "goal_constraints[0].joint_constraints"),
    ((b"goal_constraints:", b"goals:"), "goal_constraints"),
])
def test_bad_request_file_is_one_line_naming_file_and_field(edit, field):
    text = REQUEST.replace(*edit)
    assert text != REQUEST
    with pytest.raises(data.MbmDataError) as err:
        data.parse_request(text, "box_panda/request0003.yaml")
    msg = str(err.value)
    assert msg.startswith(f"box_panda/request0003.yaml: {field}: ") and "\n" not in msg


def test_unknown_scene_names_are_refused():
    with pytest.raises(data.MbmDataError, match="--scenes: 'kitchen' is not an MBM Panda scene"):
        list(data.iter_scenes("box,kitchen"))
    assert list(data.iter_scenes("")) == list(data.SCENES)


# ------------------------------------------------------------------------------------------ fetch


def _archive(member_bytes: bytes) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        info = tarfile.TarInfo(data.MEMBER)
        info.size = len(member_bytes)
        tar.addfile(info, io.BytesIO(member_bytes))
    return buf.getvalue()


def test_offline_fetch_is_one_line(tmp_path):
    def offline(url: str) -> bytes:
        raise urllib.error.URLError("[Errno -3] Temporary failure in name resolution")

    with pytest.raises(data.MbmFetchError) as err:
        data.fetch(tmp_path, get=offline)
    assert "offline?" in str(err.value) and "\n" not in str(err.value)
    assert not any(tmp_path.iterdir())  # nothing half-written


def test_fetch_refuses_bytes_whose_digest_differs(tmp_path):
    fake = _archive(b"not the problems")
    index = {"releases": {data.VERSION: [{"packagetype": "sdist", "filename": data.SDIST, "url": "sdist-url",
                                         "digests": {"sha256": data.SDIST_SHA256}}]}}
    answers = {data.INDEX_JSON: json.dumps(index).encode(), "sdist-url": fake}
    with pytest.raises(data.MbmFetchError, match=f"downloaded bytes have sha256 {hashlib.sha256(fake).hexdigest()}"):
        data.fetch(tmp_path, get=answers.__getitem__)
    index["releases"][data.VERSION][0]["digests"]["sha256"] = "0" * 64  # the index itself lists another file
    answers[data.INDEX_JSON] = json.dumps(index).encode()
    with pytest.raises(data.MbmFetchError, match="the index lists sha256 0000"):
        data.fetch(tmp_path, get=answers.__getitem__)
    assert not (tmp_path / data.ARCHIVE).exists()


def test_a_corrupt_cached_archive_is_not_used(tmp_path):
    (tmp_path / data.ARCHIVE).write_bytes(b"truncated")

    def offline(url: str) -> bytes:
        raise urllib.error.URLError("no network")

    with pytest.raises(data.MbmFetchError, match="offline"):
        data.fetch(tmp_path, get=offline)  # it tried to fetch again rather than trust the file


def test_offline_bench_exits_2_with_one_line(tmp_path, monkeypatch, capsys):
    from chekhov_app.bench import mbm

    if not _has_robots():
        pytest.skip("needs the optional 'robots' extra (example-robot-data): pip install -e '.[robots]'")
    for var in ("https_proxy", "HTTPS_PROXY", "http_proxy", "HTTP_PROXY"):
        monkeypatch.setenv(var, "http://127.0.0.1:9")  # the discard port on loopback: refused, as offline
    monkeypatch.delenv("no_proxy", raising=False)
    monkeypatch.delenv("NO_PROXY", raising=False)
    assert mbm.main(["--cache-dir", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("chekhov bench mbm: cannot reach the package index") and "\n" not in err
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------------------ smoke


@requires_robots
def test_two_problem_smoke_run(tmp_path, monkeypatch):
    from chekhov_app.bench import mbm

    monkeypatch.setenv("CHEKHOV_CACHE_DIR", str(tmp_path / "cache"))  # capsule fits: this test's own
    out = tmp_path / "out"
    argv = ["--source", str(FIXTURE), "--scenes", "table_pick", "--quick", "--cache-dir", str(tmp_path / "mbm"),
            "--out", str(out)]
    assert mbm.main(argv) == 0
    doc = json.loads((out / "mbm.json").read_text())
    (s,) = doc["summary"]
    assert (s["scene"], s["problems"], s["valid"]) == ("table_pick", 2, 2)
    # judged on the Panda's own collision meshes too: free there as well, and never free for the capsules only
    assert (s["valid_mesh"], s["invalid_capsules_only"], s["invalid_mesh_only"]) == (2, 0, 0)
    assert s["boxed_obstacles"] == 4  # a cylinder and a sphere in each problem went in as their bounding boxes
    rows = doc["rows"]
    assert {(r["problem"], r["planner"]) for r in rows} == {(i, p) for i in (1, 2) for p in ("chekhov", "rrtconnect")}
    # both problems have a free path: both planners solve them, and our plans pass the exact shapes too
    assert all(r["success"] and r["exact_ok"] and r["waypoints"] >= 2 for r in rows), rows
    assert all(math.isfinite(r["time_s"]) and r["time_s"] > 0 for r in rows)
    md_text = (out / "mbm.md").read_text()
    assert "## Targets" in md_text and md_text.count("**met**") + md_text.count("**missed**") == 2
    assert "VAMP" in md_text and "valid (meshes)" in md_text and "panda_mbm" in md_text
    assert (out / "mbm.csv").read_text().count("\n") == 5 and (out / "mbm.png").stat().st_size > 1000

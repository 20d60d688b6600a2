"""The scene views on a real viser server: what the roadmap view draws and sends per obstacle event under its
toggles, and which arm poses are sent at all."""

from __future__ import annotations

import numpy as np
import pytest
import viser

from chekhov_app.ui.views import ARM_SEND_TOL_RAD, BLOCKED_EDGE, FREE_EDGE, ArmView, RoadmapView


@pytest.fixture
def server():
    s = viser.ViserServer(port=0, verbose=False)
    yield s
    s.stop()


def _roadmap(server, chunk: int = 4) -> RoadmapView:
    """Ten nodes on a line, each joined to the next both ways (nine pairs; pair k is directed edges 2k, 2k+1)."""
    xyz = np.column_stack([np.arange(10.0), np.zeros(10), np.ones(10)])
    edges = np.array([(i, i + 1) for i in range(9)] + [(i + 1, i) for i in range(9)])
    edges = edges[np.argsort(np.r_[np.arange(9) * 2, np.arange(9) * 2 + 1])]
    rm = RoadmapView(server.scene, chunk=chunk)
    rm.show_free = True
    rm.rebuild(xyz, edges, np.ones(10, bool), {"a": 0}, np.array([], np.int64))
    return rm


def _lengths(rm: RoadmapView) -> np.ndarray:
    pts = rm.segment_points()
    return np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1)


def test_a_delta_resends_only_the_chunks_it_flips_and_colours_blocked_edges(server):
    rm = _roadmap(server)
    assert len(rm.chunks) == 3 and len(rm.pairs) == 9
    assert rm.apply_delta(np.array([0, 1, 2]), np.array([], np.int64)) == 2  # pairs 0 and 1: chunk 0 only
    assert rm.sent_chunks == 1
    colors = rm.segment_colors()
    assert (colors[:2] == BLOCKED_EDGE).all() and (colors[2:] == FREE_EDGE).all()
    # freeing one of the two directed edges of pair 0 keeps it blocked; freeing both flips it back
    assert rm.apply_delta(np.array([], np.int64), np.array([0])) == 0 and rm.sent_chunks == 1
    assert rm.apply_delta(np.array([17]), np.array([1])) == 2  # pair 8 blocked (chunk 2), pair 0 freed (chunk 0)
    assert rm.sent_chunks == 3
    np.testing.assert_array_equal(rm.blocked_pairs, np.isin(np.arange(9), [1, 8]))


def test_hidden_edges_collapse_in_place_and_with_both_hidden_an_event_sends_nothing(server):
    rm = _roadmap(server)
    rm.apply_delta(np.array([2, 3]), np.array([], np.int64))  # pair 1 blocked
    rm.set_show_free(False)
    assert (_lengths(rm) > 0).tolist() == [k == 1 for k in range(9)]  # only the blocked pair is drawn
    rm.set_show_blocked(False)
    assert (_lengths(rm) == 0).all()
    sent = rm.sent_chunks
    rm.apply_delta(np.array([10, 11]), np.array([2, 3]))  # pair 5 blocked, pair 1 freed: nothing shown changes
    assert rm.sent_chunks == sent
    rm.set_show_blocked(True)  # shown again: every chunk resent from the current state
    assert (_lengths(rm) > 0).tolist() == [k == 5 for k in range(9)]
    assert (rm.segment_colors()[5] == BLOCKED_EDGE).all()
    rm.set_show_free(True)
    assert (_lengths(rm) > 0).all() and (rm.segment_colors()[1] == FREE_EDGE).all()


def test_an_arm_pose_within_the_tolerance_of_the_last_sent_is_not_sent(server, wb):
    arm = ArmView(server.scene, "/arm", wb.robot.mujoco_model())
    q = np.array(wb.nodes[wb.node_names["home"]], float)
    assert arm.set_q(q, force=True)
    assert not arm.set_q(q + 0.5 * ARM_SEND_TOL_RAD)  # a plant holding still: nothing sent
    assert arm.set_q(q + 3 * ARM_SEND_TOL_RAD)
    np.testing.assert_array_equal(arm.q, q + 3 * ARM_SEND_TOL_RAD)

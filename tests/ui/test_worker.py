"""The UI worker: one thread, submission order, latest-wins coalescing per key, errors contained."""

from __future__ import annotations

import threading
import time

from chekhov_app.ui.worker import Worker


def _worker(errors=None, idle=None):
    return Worker(on_error=(errors.append if errors is not None else lambda e: None), idle=idle).start()


def test_burst_under_one_key_runs_only_the_newest():
    gate = threading.Event()
    seen: list[int] = []
    w = _worker()
    try:
        w.submit(gate.wait)  # hold the thread so the burst piles up
        for i in range(200):
            w.submit(lambda i=i: seen.append(i), key="drag")
        gate.set()
        assert w.wait_idle(5)
        assert seen == [199]
        assert w.coalesced == 199
    finally:
        w.stop()


def test_order_is_submission_order_and_a_coalesced_key_keeps_its_slot():
    gate = threading.Event()
    seen: list[str] = []
    w = _worker()
    try:
        w.submit(gate.wait)
        w.submit(lambda: seen.append("a1"), key="a")
        w.submit(lambda: seen.append("fifo"))
        w.submit(lambda: seen.append("a2"), key="a")
        w.submit(lambda: seen.append("b"), key="b")
        gate.set()
        assert w.wait_idle(5)
        assert seen == ["a2", "fifo", "b"]
    finally:
        w.stop()


def test_a_requeued_stream_goes_behind_the_jobs_submitted_meanwhile():
    """A drag stream (requeue=True) never holds up a click that came after its first update."""
    gate = threading.Event()
    seen: list[str] = []
    w = _worker()
    try:
        w.submit(gate.wait)
        w.submit(lambda: seen.append("drag1"), key="drag", requeue=True)
        w.submit(lambda: seen.append("click"))
        w.submit(lambda: seen.append("other"), key="other")
        w.submit(lambda: seen.append("drag2"), key="drag", requeue=True)
        w.submit(lambda: seen.append("later"))
        gate.set()
        assert w.wait_idle(5)
        assert seen == ["click", "other", "drag2", "later"]
        assert w.coalesced == 1
    finally:
        w.stop()


def test_jobs_never_overlap_across_submitting_threads():
    active, peak, done = [0], [0], []
    lock = threading.Lock()

    def job():
        with lock:
            active[0] += 1
            peak[0] = max(peak[0], active[0])
        time.sleep(0.0005)
        with lock:
            active[0] -= 1
            done.append(1)

    w = _worker()
    try:
        threads = [threading.Thread(target=lambda: [w.submit(job) for _ in range(50)]) for _ in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert w.wait_idle(10)
        assert peak[0] == 1 and len(done) == 400
    finally:
        w.stop()


def test_a_failing_job_is_reported_and_the_worker_goes_on():
    errors: list[BaseException] = []
    seen = []
    w = _worker(errors)
    try:
        w.submit(lambda: 1 / 0)
        w.submit(lambda: seen.append("after"))
        assert w.wait_idle(5)
        assert seen == ["after"] and isinstance(errors[0], ZeroDivisionError)
    finally:
        w.stop()


def test_idle_hook_runs_when_the_queue_is_empty_and_waits_for_jobs_first():
    calls = []
    pending = [3]

    def idle():
        calls.append("idle")
        if pending[0]:
            pending[0] -= 1
            return True
        return False

    w = _worker(idle=idle)
    try:
        assert w.wait_idle(5)
        assert pending[0] == 0 and calls.count("idle") >= 4
    finally:
        w.stop()


def test_submit_after_stop_is_dropped():
    w = _worker()
    w.stop()
    w.submit(lambda: None)
    assert w.pending == 0

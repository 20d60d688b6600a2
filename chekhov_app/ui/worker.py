"""One worker thread that runs every state-changing UI job, in order, with latest-wins coalescing.

Browser callbacks (from any number of clients, on viser's threads) never touch the planner themselves: they
submit a job. A job submitted under a key that is still pending *replaces* the pending one in place, so a
burst of gizmo drag updates collapses to the newest pose and nothing queues behind a slow replan. A stream
submitted with ``requeue=True`` (the obstacle drags) goes to the back instead: twenty clients dragging keep
their boxes' jobs pending all the time, and in place they would always be ahead of a click that came later.
Jobs run one at a time on this thread, which is what serializes the clients. When the queue runs dry the
``idle`` hook runs (the UI uses it to finish deferred all-pairs restores between drags).
"""

from __future__ import annotations

import itertools
import threading
import time
from collections import OrderedDict
from typing import Callable

Job = Callable[[], None]


class Worker:
    """Single-thread job runner; ``submit(fn, key=...)`` coalesces, ``submit(fn)`` always appends."""

    def __init__(self, *, on_error: Callable[[BaseException], None], idle: Callable[[], bool] | None = None,
                 name: str = "chekhov-ui-worker"):
        self._on_error = on_error
        self._idle = idle
        self._jobs: OrderedDict[object, Job] = OrderedDict()
        self._cv = threading.Condition()
        self._busy = False
        self._stop = False
        self._fifo = itertools.count()
        self.submitted = 0
        self.executed = 0
        self.coalesced = 0
        self.idle_poll_s = 0.1  # how often the idle hook is retried while nothing is queued
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> "Worker":
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        with self._cv:
            self._stop = True
            self._jobs.clear()
            self._cv.notify_all()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    def submit(self, fn: Job, key: object | None = None, *, requeue: bool = False) -> None:
        """Queue ``fn``; under a pending ``key`` it replaces that job (latest value), in its slot, or with
        ``requeue`` at the back (latest slot: for a stream that must not hold up the jobs submitted after it)."""
        with self._cv:
            if self._stop:
                return
            self.submitted += 1
            if key is None:
                key = ("fifo", next(self._fifo))
            elif key in self._jobs:
                self.coalesced += 1
            self._jobs[key] = fn
            if requeue:
                self._jobs.move_to_end(key)
            self._cv.notify_all()

    @property
    def pending(self) -> int:
        with self._cv:
            return len(self._jobs)

    def wait_idle(self, timeout_s: float = 10.0) -> bool:
        """Block until no job is pending or running (tests and scripted drivers); False on timeout."""
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while self._jobs or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._jobs and not self._stop:
                    if self._idle is not None:
                        self._busy = True
                        self._cv.release()
                        try:
                            more = self._call(self._idle)
                        finally:
                            self._cv.acquire()
                            self._busy = False
                            self._cv.notify_all()
                        if more or self._jobs or self._stop:
                            continue
                    self._cv.wait(self.idle_poll_s)
                if self._stop:
                    return
                _, fn = self._jobs.popitem(last=False)
                self._busy = True
            try:
                self._call(fn)
            finally:
                with self._cv:
                    self._busy = False
                    self.executed += 1
                    self._cv.notify_all()

    def _call(self, fn: Callable[[], object]) -> object:
        try:
            return fn()
        except Exception as err:  # a failed job must never kill the only thread that mutates state
            try:
                self._on_error(err)
            except Exception:
                pass
            return None

"""The executive's modes as one explicit state machine: what it is doing, and which changes are allowed.

Before, five private fields (``_stopped``, ``_retreating``, ``_partial``, ``_done``, ``_dispatch_hold_until``) held
this state between them, and nothing said which combinations could occur. Every change of mode now goes through
``Mode.to`` and must be listed in ``TRANSITIONS``; anything else is a bug and raises at once.
"""

from __future__ import annotations

from enum import StrEnum


class Mode(StrEnum):
    """What the executive does with the arm right now."""

    IDLE = "idle"  # no plan yet (before the first plan of a task)
    FLYING = "flying"  # flying a plan to every remaining goal
    PARTIAL = "partial"  # flying a plan to the reachable head of the goals; at its end it waits (stopped), retrying
    HOLD = "hold"  # a dispatch is withheld (a delay): at rest on the plan's waypoint until the hold ends
    RETREATING = "retreating"  # no plan to the goals: backing off to a node it came through, then stopped
    STOPPED = "stopped"  # braked at rest, no plan to the remaining goals; retrying
    DONE = "done"  # every goal reached: the arm holds the last one
    YIELDED = "yielded"  # done, then an obstacle was put onto the arm: braked where it is, nothing left to plan

    @property
    def flying(self) -> bool:
        """A plan is dispatched and the monitor watches the tracking error."""
        return self in _FLYING

    @property
    def stopped(self) -> bool:
        """Braked at rest with no plan to fly (retrying, unless the task is done)."""
        return self in (Mode.STOPPED, Mode.YIELDED)

    @property
    def done(self) -> bool:
        return self in (Mode.DONE, Mode.YIELDED)

    def to(self, new: "Mode") -> "Mode":
        """``new`` if the machine allows ``self -> new``; else ``ModeError`` naming both."""
        if new not in TRANSITIONS[self]:
            raise ModeError(f"executive: no transition {self.value} -> {new.value} "
                            f"(allowed: {', '.join(sorted(m.value for m in TRANSITIONS[self])) or 'none'})")
        return new


class ModeError(RuntimeError):
    """A change of mode the state machine does not allow: a bug in the executive, never a user error."""


_FLYING = frozenset({Mode.FLYING, Mode.PARTIAL, Mode.RETREATING})
_PLANNED = frozenset({Mode.FLYING, Mode.PARTIAL, Mode.HOLD, Mode.DONE})  # what a new plan may put it in
_LOST = frozenset({Mode.RETREATING, Mode.STOPPED})  # no plan: back off, or brake

#: The allowed changes, in one place (``Mode.to`` enforces them; tests/executive/test_modes.py walks them).
#: A new plan (start, replan, resume) leads to FLYING / PARTIAL / HOLD (it starts later) / DONE (no motion
#: left); a failed one to RETREATING or STOPPED. HOLD ends in FLYING or PARTIAL when its time comes.
TRANSITIONS: dict[Mode, frozenset[Mode]] = {
    Mode.IDLE: _PLANNED,
    Mode.FLYING: _PLANNED | _LOST,
    Mode.PARTIAL: _PLANNED | _LOST,
    Mode.HOLD: _PLANNED | _LOST,
    # a retreat ends parked at its node (stopped), is itself blocked (stopped), or a plan exists again
    Mode.RETREATING: _PLANNED | {Mode.STOPPED},
    Mode.STOPPED: _PLANNED | {Mode.STOPPED},
    Mode.DONE: frozenset({Mode.YIELDED}),
    Mode.YIELDED: frozenset(),
}

"""Reactive planner: the live graph over the roadmap, single-pair and all-pairs answers, the QCP and its schedule."""

from .plan import Plan, PlanSource, make_plan, total_window
from .reactive import Delta, ReactiveGraph
from .schedule import Schedule, SegmentBounds, Windows, propagate, reschedule, schedule
from .search import CSRGraph, SinglePair

__all__ = ["CSRGraph", "Delta", "Plan", "PlanSource", "ReactiveGraph", "Schedule", "SegmentBounds", "SinglePair", "Windows",
           "make_plan", "propagate", "reschedule", "schedule", "total_window"]

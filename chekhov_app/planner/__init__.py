"""Reactive planner: connect start/goal, query the dynamic APSP, build the Qualitative Control Plan."""

"""Planners: oracle (gold programs), LLM planner, replanner with failure history."""

"""planner package (see README)."""

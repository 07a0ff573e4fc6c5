"""Baseline planners in continuous space: time-aware RRT and the potential field."""

"""File formats: plan directories (trajectories.csv, plan.json, scenario.yaml)."""

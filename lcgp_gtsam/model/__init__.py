"""The problem model: scenarios, constraints, noise, world geometry and the roadmap (no GTSAM)."""

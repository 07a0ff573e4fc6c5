"""lcgp-gtsam: localizability-constrained prioritized planning for range-only robot networks."""

__version__ = "0.1.0"

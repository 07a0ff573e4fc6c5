"""Bundled data, shipped in the wheel as ``lcgp_gtsam.data``: scenarios and the paper's Table I."""

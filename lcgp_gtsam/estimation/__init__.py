from lcgp_gtsam.estimation.noise import RangeNoise

__all__ = ["RangeNoise"]

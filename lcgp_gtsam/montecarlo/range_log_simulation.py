"""Simulated range logs: the ranges, anchors, truth and odometry frames of a trajectory.

What a team would have measured while executing ``positions`` (T, n, d), drawn with the
scenario's range noise (bias, outliers, NLOS behind obstacles) and, optionally, odometry; the
frames have the columns of :mod:`lcgp_gtsam.model.range_log` and are written by
``lcgp simulate-ranges``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.noise import RangeNoise
from lcgp_gtsam.model.range_log import ODOMETRY_FORMS, UNICYCLE_COLUMNS, positions_frame
from lcgp_gtsam.model.scenario import AXES, Scenario

__all__ = ["nlos_mask", "simulate_odometry_log", "simulate_range_log"]


def nlos_mask(scenario: Scenario, positions: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(k,) whether the straight segment of each pair at ``positions`` (n, d) crosses an
    obstacle of the scenario (not inflated by the robot radius): a non-line-of-sight range."""
    import shapely

    from lcgp_gtsam.model.world import World

    polys = [shapely.Polygon(p) for ob in scenario.obstacles for p in ob.polygons()]
    bounds = np.array(scenario.bounds, dtype=float)
    world = World.build(scenario.dimension, bounds, polys, 0.0, scenario.circle_obstacles())
    if pairs.shape[0] == 0 or world.inflated.is_empty:
        return np.zeros(pairs.shape[0], dtype=bool)
    coords = np.stack([positions[pairs[:, 0], :2], positions[pairs[:, 1], :2]], axis=1)
    hit = shapely.intersects(world.inflated, shapely.linestrings(coords))
    return np.asarray(hit, dtype=bool)


def simulate_range_log(
    scenario: Scenario,
    trajectories: np.ndarray,
    seed: int,
    noise: RangeNoise | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """A range log of a team following ``trajectories`` (T, n, d): (ranges, anchors, truth).

    At every timestep t = 0..T-1 each pair closer than the sensing radius measures one range,
    drawn with ``noise`` (default the scenario's) from ``numpy.random.default_rng(seed)`` in
    timestep order (one ``noise.sample`` call for the whole log; NLOS pairs found with shapely
    when the noise has an NLOS effect), negative draws clipped to 0 (``ranges.csv`` holds no
    negative range). Rows are in (t, pair) order; no sigma column. The
    anchors frame holds every anchor at every t; the truth frame every robot.
    """
    from lcgp_gtsam.estimation.graph import measured_pairs, pair_distances

    traj = np.asarray(trajectories, dtype=float)
    n, d = len(scenario.robots), scenario.dimension
    if traj.ndim != 3 or traj.shape[1:] != (n, d) or traj.shape[0] == 0:
        raise InputError("trajectories", f"expected a (T, {n}, {d}) array, got {traj.shape}")
    if not np.all(np.isfinite(traj)):
        raise InputError("trajectories", "contains NaN or infinite coordinates")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError("seed", f"must be a non-negative integer, got {seed!r}")
    noise = scenario.noise if noise is None else noise
    T = traj.shape[0]
    per_t = [measured_pairs(traj[t], scenario.sensing_radius) for t in range(T)]
    counts = np.array([p.shape[0] for p in per_t], dtype=np.int64)
    pairs = np.concatenate(per_t, axis=0) if per_t else np.zeros((0, 2), np.int64)
    tt = np.repeat(np.arange(T), counts)
    lengths = np.concatenate([pair_distances(traj[t], per_t[t]) for t in range(T)])
    blocked = None
    if noise.needs_world:
        blocked = np.concatenate([nlos_mask(scenario, traj[t], per_t[t]) for t in range(T)])
    # a radio reports no negative distance: Gaussian draws below zero are clipped to zero
    z = np.maximum(noise.sample(lengths, np.random.default_rng(int(seed)), blocked=blocked), 0.0)
    names = np.array(scenario.robot_names, dtype=object)
    ranges = pd.DataFrame(
        {"t": tt, "robot_a": names[pairs[:, 0]], "robot_b": names[pairs[:, 1]], "range": z}
    )
    times = np.arange(T)
    anchors = positions_frame(scenario, traj, times, scenario.anchors)
    truth = positions_frame(scenario, traj, times)
    return ranges, anchors, truth


def simulate_odometry_log(
    scenario: Scenario,
    trajectories: np.ndarray,
    seed: int,
    sigma: float,
    *,
    form: str = "world",
    heading_sigma: float = 0.05,
) -> pd.DataFrame:
    """``robot,t,dx,dy[,dz]`` odometry of every non-anchor following ``trajectories`` (T, n, d):
    the true displacement from t to t + 1 plus ``N(0, sigma^2)`` per axis, drawn from
    ``numpy.random.default_rng([seed, 1])`` (independent of the ranges of the same seed).

    ``form="unicycle"`` (2-D): ``robot,t,distance,heading_change`` instead, with the headings
    of the true motion (the direction of each step; a robot that waits keeps its heading,
    :func:`~lcgp_gtsam.estimation.smoother.initial_headings`): the step length plus
    ``N(0, sigma^2)`` and the heading change (wrapped to [-pi, pi)) plus
    ``N(0, heading_sigma^2)``."""
    if form not in ODOMETRY_FORMS:
        raise InputError("odometry_form", f"unknown form {form!r} (use world or unicycle)")
    if form == "unicycle":
        return _simulate_unicycle(scenario, trajectories, seed, sigma, heading_sigma)
    traj = np.asarray(trajectories, dtype=float)
    n, d = len(scenario.robots), scenario.dimension
    if traj.ndim != 3 or traj.shape[1:] != (n, d) or traj.shape[0] < 2:
        raise InputError("trajectories", f"expected a (T >= 2, {n}, {d}) array, got {traj.shape}")
    if not (np.isfinite(sigma) and sigma >= 0):
        raise InputError("odometry_sigma", f"must be a number >= 0, got {sigma!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError("seed", f"must be a non-negative integer, got {seed!r}")
    step = np.diff(traj, axis=0)
    step = step + np.random.default_rng([int(seed), 1]).normal(0.0, float(sigma), step.shape)
    robots = ~scenario.anchors
    frame = positions_frame(scenario, step, np.arange(step.shape[0]), robots)
    return frame.rename(columns={a: f"d{a}" for a in AXES[:d]})


def _simulate_unicycle(
    scenario: Scenario, trajectories: np.ndarray, seed: int, sigma: float, heading_sigma: float
) -> pd.DataFrame:
    from lcgp_gtsam.estimation.smoother import initial_headings

    traj = np.asarray(trajectories, dtype=float)
    n = len(scenario.robots)
    if scenario.dimension != 2:
        raise InputError("odometry_form", "unicycle odometry needs a 2-D scenario")
    if traj.ndim != 3 or traj.shape[1:] != (n, 2) or traj.shape[0] < 2:
        raise InputError("trajectories", f"expected a (T >= 2, {n}, 2) array, got {traj.shape}")
    for name, value in (("odometry_sigma", sigma), ("odometry_heading_sigma", heading_sigma)):
        if not (np.isfinite(value) and value >= 0):
            raise InputError(name, f"must be a number >= 0, got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError("seed", f"must be a non-negative integer, got {seed!r}")
    heading = initial_headings(traj)
    distance = np.linalg.norm(np.diff(traj, axis=0), axis=-1)
    turn = (np.diff(heading, axis=0) + np.pi) % (2.0 * np.pi) - np.pi
    rng = np.random.default_rng([int(seed), 1])
    distance = distance + rng.normal(0.0, float(sigma), distance.shape)
    turn = turn + rng.normal(0.0, float(heading_sigma), turn.shape)
    steps = np.stack([distance, turn], axis=-1)
    robots = ~scenario.anchors
    frame = positions_frame(scenario, steps, np.arange(steps.shape[0]), robots)
    return frame.rename(columns={"x": UNICYCLE_COLUMNS[0], "y": UNICYCLE_COLUMNS[1]})

"""The RRT and potential-field baselines, checked with geometry of their own.

Every plan is checked against exact disc geometry (``Scenario.circle_obstacles``) by dense
sampling of each timestep's straight motion, and against inter-robot collisions by dense time
sampling of the simultaneous motions: neither check reuses the planners' shapely or
closed-form queries. The checkers themselves are shown to catch a violation.
"""

from __future__ import annotations

import numpy as np
import pytest

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_numpy
from lcgp_gtsam.model.noise import RangeNoise
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.planning import plan, planners
from lcgp_gtsam.planning.baselines.potential_field import lambda_min_gradient

SAMPLES = 41  # points per timestep in the independent checks (ends included)


# -- independent checkers -------------------------------------------------------------------


def dense_motion(traj: np.ndarray, samples: int = SAMPLES) -> np.ndarray:
    """(n, T, samples, d): positions at evenly spaced instants of every timestep's motion."""
    s = np.linspace(0.0, 1.0, samples)[None, None, :, None]
    a, b = traj[:, :-1, None, :], traj[:, 1:, None, :]
    return a + s * (b - a)


def obstacle_clearance(scn: Scenario, traj: np.ndarray) -> float:
    """The smaller of: distance from a sampled centre to the nearest disc edge minus the robot
    radius, and the centre's distance inside the bounds. Negative means a violation."""
    pts = dense_motion(traj).reshape(-1, traj.shape[-1])
    discs = scn.circle_obstacles()
    gap = np.inf
    if len(discs):
        d = np.linalg.norm(pts[:, None, :2] - discs[None, :, :2], axis=2) - discs[None, :, 2]
        gap = float(d.min()) - scn.robot_radius
    lo, hi = np.array(scn.bounds).T
    inside = float(min((pts - lo).min(), (hi - pts).min()))
    return min(gap, inside)


def min_robot_separation(traj: np.ndarray) -> float:
    """Smallest centre distance between two robots over all sampled instants."""
    pts = dense_motion(traj)  # (n, T, S, d)
    n = len(traj)
    best = np.inf
    for i in range(n):
        for j in range(i + 1, n):
            best = min(best, float(np.linalg.norm(pts[i] - pts[j], axis=-1).min()))
    return best


def assert_plan_valid(result) -> None:
    scn = result.scenario
    traj = result.trajectories
    assert traj.shape[0] == len(scn.robots) and traj.shape[2] == scn.dimension
    np.testing.assert_array_equal(traj[:, 0], scn.starts)
    if result.success:
        np.testing.assert_allclose(traj[:, -1], scn.goals, atol=1e-12)
    assert obstacle_clearance(scn, traj) >= -1e-9, "a robot crosses an obstacle"
    assert min_robot_separation(traj) >= 2 * scn.robot_radius - 1e-9, "robots collide"
    if traj.shape[1] > 1:
        steps = np.linalg.norm(np.diff(traj, axis=1), axis=2)
        assert steps.max() <= 1.0 + 1e-9  # one step (1.0 m by default) per timestep


# -- small worlds -------------------------------------------------------------------------


def gap_world(**kw) -> Scenario:
    """A 10 x 10 box split by a wall of discs at x = 5 with one 1.0 m gap (for the robot's
    centre, after the 0.2 m radius); two robots cross left to right, two right to left."""
    wall = [
        {"circle_row": {"from": [5, 0], "to": [5, 4], "count": 9, "radius": 0.3}},
        {"circle_row": {"from": [5, 6], "to": [5, 10], "count": 9, "radius": 0.3}},
    ]
    data = {
        "name": "gap",
        "bounds": {"x": [0, 10], "y": [0, 10]},
        "obstacles": wall,
        "robots": [
            {"name": "a0", "start": [1, 1], "goal": [9, 9], "anchor": True},
            {"name": "a1", "start": [9, 8], "goal": [1, 2], "anchor": True},
            {"name": "a2", "start": [1, 8], "goal": [9, 2], "anchor": True},
            {"name": "n0", "start": [9, 1], "goal": [1, 9], "anchor": False},
        ],
        "seed": 3,
    }
    data.update(kw)
    return Scenario.from_dict(data)


def blocked_world() -> Scenario:
    """A wall of discs right across the straight line from the starts to the goals; the way
    round it (over the top) exists, but the field has to move away from the goals to use it."""
    return Scenario.from_dict(
        {
            "name": "wall",
            "bounds": {"x": [0, 20], "y": [0, 12]},
            "obstacles": [
                {"circle_row": {"from": [10, 0], "to": [10, 9], "count": 19, "radius": 0.5}}
            ],
            "robots": [
                {"name": "a0", "start": [2, 4], "goal": [18, 4], "anchor": True},
                {"name": "a1", "start": [2, 6], "goal": [18, 6], "anchor": True},
                {"name": "a2", "start": [4, 5], "goal": [16, 5], "anchor": True},
                {"name": "n0", "start": [3, 5], "goal": [17, 5], "anchor": False},
            ],
        }
    )


def test_checkers_catch_violations():
    scn = gap_world()
    through_wall = np.array([[[4.0, 2.0], [6.0, 2.0]]])  # one step straight through a disc
    assert obstacle_clearance(scn, through_wall) < 0
    # two robots swapping places along the same line meet half way
    swap = np.array([[[0.0, 0.0], [1.0, 0.0]], [[1.0, 0.0], [0.0, 0.0]]])
    assert min_robot_separation(swap) < 1e-9


# -- RRT ----------------------------------------------------------------------------------


def test_planners_registered():
    known = planners()
    assert (known["rrt"].motion, known["rrt"].prioritized) == ("continuous", True)
    field = known["potential-field"]
    assert (field.motion, field.prioritized) == ("continuous", False)


def test_rrt_never_crosses_obstacles_or_robots_over_many_seeds():
    scn = gap_world()
    for seed in range(12):
        result = plan(scn, "rrt", seed=seed)
        assert result.success, (seed, result.reason)
        assert_plan_valid(result)
        # the wall really is in the way: every robot crosses x = 5 through the gap
        crossing = result.trajectories[:, :, 0]
        assert ((crossing.min(axis=1) < 5) & (crossing.max(axis=1) > 5)).all()


def test_rrt_avoids_planned_robots_in_a_crowd():
    """Twelve robots through one gap: later robots must wait or detour around earlier ones."""
    robots = [
        {"name": f"a{k}", "start": [1, 1 + 2 * k], "goal": [9, 9 - 2 * k], "anchor": True}
        for k in range(3)
    ]
    robots += [
        {"name": f"l{k}", "start": [2.5, 1.5 + 1.4 * k], "goal": [8.5, 1.5 + 1.4 * k]}
        for k in range(5)
    ]
    robots += [
        {"name": f"r{k}", "start": [7, 2 + 1.5 * k], "goal": [3.5, 2 + 1.5 * k]} for k in range(4)
    ]
    scn = gap_world(robots=robots)
    result = plan(scn, "rrt", seed=1)
    assert result.success, result.reason
    assert_plan_valid(result)
    assert result.info["search"]["waits"] > 0 or result.num_timesteps > 20


def test_rrt_deterministic_per_seed():
    scn = gap_world()
    a = plan(scn, "rrt", seed=5)
    b = plan(scn, "rrt", seed=5)
    c = plan(scn, "rrt", seed=6)
    np.testing.assert_array_equal(a.trajectories, b.trajectories)
    assert a.trajectories.shape != c.trajectories.shape or not np.array_equal(
        a.trajectories, c.trajectories
    )
    # without a seed the scenario's own seed is used
    np.testing.assert_array_equal(
        plan(scn, "rrt").trajectories, plan(scn, "rrt", seed=scn.seed).trajectories
    )


def test_rrt_budget_exhaustion_is_reported():
    result = plan(gap_world(), "rrt", max_iterations=5, max_orderings=2)
    assert not result.success
    assert "iteration budget of 5" in result.reason and "robot" in result.reason
    assert len(result.attempts) == 2
    assert set(result.timing) == {"setup", "search", "total"}


def test_rrt_solves_paper_case_1(case_files):
    result = plan(load_scenario(case_files[1]), "rrt")
    assert result.success, result.reason
    assert_plan_valid(result)
    assert result.lambda_min is not None and len(result.lambda_min) == result.num_timesteps


# -- potential field ----------------------------------------------------------------------


def random_network(rng: np.random.Generator, n: int, d: int, radius: float) -> np.ndarray:
    """Robots in a box, pairwise apart and away from the sensing-radius cutoff."""
    while True:
        pos = rng.uniform(0.0, 6.0, size=(n, d))
        dist = np.linalg.norm(pos[:, None] - pos[None], axis=2)[np.triu_indices(n, 1)]
        if dist.min() > 0.6 and np.abs(dist - radius).min() > 0.3:
            return pos


@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
@pytest.mark.parametrize("d", [2, 3])
def test_lambda_min_gradient_matches_finite_differences(model, d):
    noise = RangeNoise(model=model, sigma=0.25)
    rng = np.random.default_rng(11 if model == "gaussian" else 12)
    n, radius, h = 7, 4.5, 1e-6
    anchors = np.array([True, True, True, False, False, False, False])
    checked = 0
    while checked < 5:
        pos = random_network(rng, n, d, radius)
        evals = np.linalg.eigvalsh(fim_numpy(pos, anchors, radius, noise))
        if evals[0] < 1e-3 or evals[1] - evals[0] < 1e-2 * evals[-1]:
            continue  # singular or nearly repeated: lambda_min is not differentiable there
        lam, grad = lambda_min_gradient(pos, anchors, radius, noise)
        assert lam == pytest.approx(evals[0], rel=1e-12)
        fd = np.zeros_like(pos)
        for i in range(n):
            for k in range(d):
                dp = np.zeros_like(pos)
                dp[i, k] = h
                up = np.linalg.eigvalsh(fim_numpy(pos + dp, anchors, radius, noise))[0]
                dn = np.linalg.eigvalsh(fim_numpy(pos - dp, anchors, radius, noise))[0]
                fd[i, k] = (up - dn) / (2 * h)
        np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
        assert np.abs(grad[anchors]).max() > 0  # anchors move too: they get a gradient
        checked += 1


def test_lambda_min_gradient_without_non_anchors():
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    lam, grad = lambda_min_gradient(pos, np.ones(3, bool), 8.0, RangeNoise())
    assert lam == np.inf and not grad.any()


def test_potential_field_succeeds_on_paper_case_1(case_files):
    scn = load_scenario(case_files[1])
    result = plan(scn, "potential-field")
    assert result.success, result.reason
    assert result.reason is None and result.planned.all()
    assert_plan_valid(result)
    # nearly straight lines, as in the paper (AD 34.6 m there)
    straight = np.linalg.norm(scn.goals - scn.starts, axis=1)
    assert result.path_lengths().mean() < 1.1 * straight.mean()
    assert set(result.timing) == {"setup", "search", "total"}


def test_potential_field_deterministic_and_takes_no_order_or_seed(case_files):
    scn = load_scenario(case_files[1])
    a, b = plan(scn, "potential-field"), plan(scn, "potential-field")
    np.testing.assert_array_equal(a.trajectories, b.trajectories)
    # simultaneous and deterministic: an order or a seed would have no effect, so neither is
    # an option of it
    for option in ({"seed": 99}, {"order": "file"}, {"max_orderings": 2}):
        with pytest.raises(InputError, match="not an option of planner potential-field"):
            plan(scn, "potential-field", **option)


def test_potential_field_reports_local_minimum_behind_a_wall():
    scn = blocked_world()
    result = plan(scn, "potential-field")
    assert not result.success
    assert "local minimum" in result.reason
    assert result.attempts[0].failed_robot in scn.robot_names
    assert result.attempts[0].failed_timestep == result.num_timesteps - 1
    assert_plan_valid(result)  # the partial trajectories never penetrate the wall
    assert (result.trajectories[:, -1, 0] < 10).all()  # nobody got past it
    # the way round exists: the prioritized RRT finds it
    assert plan(scn, "rrt").success


def test_potential_field_iteration_budget():
    result = plan(blocked_world(), "potential-field", max_iterations=3)
    assert not result.success and "iteration budget of 3" in result.reason
    assert result.num_timesteps == 4

"""Risk-bounded planning: predicted CRLB blocks, margins, k from delta, feasibility, options.

The oracle for every covariance is GTSAM's FIM (``fim_gtsam``, the definition) of the network
in question, inverted with numpy; margins of a plan are recomputed by brute force from its
trajectories (every pair, every obstacle, every step's closest approach).
"""

from __future__ import annotations

import math
import re

import networkx as nx
import numpy as np
import pytest
import shapely

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_gtsam
from lcgp_gtsam.estimation.fim_perturbation import lambda_min_drop
from lcgp_gtsam.estimation.predicted_covariance import CandidateCovariance, crlb_blocks
from lcgp_gtsam.model.noise import RangeNoise
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.planning import check_feasibility, plan
from lcgp_gtsam.planning.motion import closest_approach
from lcgp_gtsam.planning.risk import (
    RiskSettings,
    k_at,
    replan_options,
    roadmap_clearance,
    widest_route,
)
from lcgp_gtsam.planning.roadmap_search.planner import RoadmapContext


def box(x0: float, y0: float, x1: float, y1: float) -> dict:
    return {"polygon": {"points": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}}


ANCHORS = [
    {"name": "a0", "start": [2, 2], "goal": [2, 2], "anchor": True},
    {"name": "a1", "start": [2, 8], "goal": [2, 8], "anchor": True},
    {"name": "a2", "start": [18, 5], "goal": [18, 5], "anchor": True},
]
CROSSING = [
    {"name": "n0", "start": [5, 3], "goal": [15, 7]},
    {"name": "n1", "start": [5, 7], "goal": [15, 3]},
]


def scenario(robots: list[dict] | None = None, **kw) -> Scenario:
    """20 x 10 m, a block in the middle that both non-anchors must pass, rho = 20."""
    data = {
        "name": "risk",
        "bounds": {"x": [0, 20], "y": [0, 10]},
        "robots": robots if robots is not None else [*ANCHORS, *CROSSING],
        "obstacles": [box(9, 3.5, 11, 6.5)],
        "sensing_radius": 20.0,
        "constraints": {"e_bound": 1.0},
        "roadmap": {"samples": 400, "max_edge": 2.0, "neighbors": 8},
    }
    data.update(kw)
    return Scenario.from_dict(data)


def gtsam_blocks(positions: np.ndarray, anchors: np.ndarray, rho: float, noise) -> np.ndarray:
    """Every non-anchor's block of the inverse of GTSAM's FIM, (n, d, d) (anchors: 0)."""
    n, d = positions.shape
    out = np.zeros((n, d, d))
    inv = np.linalg.inv(fim_gtsam(positions, anchors, rho, noise))
    for k, i in enumerate(np.flatnonzero(~anchors)):
        out[i] = inv[k * d : (k + 1) * d, k * d : (k + 1) * d]
    return out


def worst_sigma(blocks: np.ndarray) -> np.ndarray:
    return np.sqrt(np.array([np.linalg.eigvalsh(b)[-1] for b in blocks]))


# -- predicted covariance against GTSAM -------------------------------------------------------


@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_candidate_block_is_the_gtsam_crlb_block(model):
    rng = np.random.default_rng(3)
    noise = RangeNoise(model=model, sigma=0.2)
    planned = rng.uniform(0, 10, size=(7, 2))
    anchors = np.array([True, True, True, False, False, False, False])
    cands = rng.uniform(0, 10, size=(5, 2))
    got = CandidateCovariance(planned, anchors, 7.0, noise).blocks(cands)
    for c, block in zip(cands, got, strict=True):
        full = np.vstack([planned, c])
        want = gtsam_blocks(full, np.append(anchors, False), 7.0, noise)[-1]
        np.testing.assert_allclose(block, want, rtol=1e-8, atol=1e-12)


def test_candidate_block_when_the_planned_network_is_singular():
    # n0 hears one anchor only: F_old is singular, the candidate makes the network rigid
    noise = RangeNoise(sigma=0.25)
    planned = np.array([[0.0, 0.0], [6.0, 0.0], [12.0, 0.0]])
    anchors = np.array([True, True, False])
    cov = CandidateCovariance(planned, anchors, 9.0, noise)
    assert cov.singular
    cand = np.array([[5.0, 4.0], [0.0, -5.0]])
    got = cov.blocks(cand)
    want = gtsam_blocks(np.vstack([planned, cand[0]]), np.array([1, 1, 0, 0], bool), 9.0, noise)
    np.testing.assert_allclose(got[0], want[-1], rtol=1e-8)
    # the second candidate leaves n0 with one range: singular, an infinite block
    assert np.all(np.isinf(got[1]))


def test_crlb_blocks_and_adding_robots_only_shrinks_them():
    rng = np.random.default_rng(5)
    noise = RangeNoise(sigma=0.25)
    pos = rng.uniform(0, 8, size=(8, 2))
    anchors = np.arange(8) < 3
    blocks = crlb_blocks(pos, anchors, 9.0, noise)
    np.testing.assert_allclose(blocks, gtsam_blocks(pos, anchors, 9.0, noise), rtol=1e-8)
    # each prefix network's predicted block bounds the final one (Loewner order)
    for m in range(4, 8):
        prefix = CandidateCovariance(pos[:m], anchors[:m], 9.0, noise).blocks(pos[m])[0]
        diff = prefix - blocks[m]
        assert np.linalg.eigvalsh(diff)[0] >= -1e-12


# -- k from delta ------------------------------------------------------------------------------


def test_k_from_delta_is_the_documented_union_bound():
    delta, events = 0.01, 6
    for t in (0, 1, 10, 500):
        share = delta * 6 / (math.pi**2 * (t + 1) ** 2) / events
        k2 = float(k_at(delta, events, t, 2))
        assert k2 == pytest.approx(math.sqrt(-2 * math.log(share)), rel=1e-12)
        # 3-D: the chi-square(3) tail in closed form
        k3 = float(k_at(delta, events, t, 3))
        tail = math.erfc(k3 / math.sqrt(2)) + math.sqrt(2 / math.pi) * k3 * math.exp(-(k3**2) / 2)
        assert tail == pytest.approx(share, rel=1e-9)
    # the shares over every timestep and event sum to delta
    t = np.arange(200_000)
    total = (delta * 6 / (math.pi**2 * (t + 1.0) ** 2)).sum()
    assert total == pytest.approx(delta, rel=1e-5)
    assert RiskSettings(0.1, pair_margin="rss").events(5) == 15
    assert RiskSettings(0.1, pair_margin="sum").events(5) == 5


def test_gaussian_tail_bound_holds_for_an_anisotropic_error():
    rng = np.random.default_rng(0)
    cov = np.array([[0.09, 0.03], [0.03, 0.02]])
    sigma = math.sqrt(np.linalg.eigvalsh(cov)[-1])
    e = rng.multivariate_normal([0, 0], cov, size=200_000)
    for k in (1.5, 2.5, 3.0):
        assert np.mean(np.linalg.norm(e, axis=1) > k * sigma) <= math.exp(-(k**2) / 2)


# -- the certified lambda_min drop -------------------------------------------------------------


@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_lambda_min_drop_bounds_every_perturbation(model):
    rng = np.random.default_rng(11)
    noise = RangeNoise(model=model, sigma=0.25)
    pos = rng.uniform(0, 10, size=(7, 2))
    anchors = np.arange(7) < 3
    radii = np.where(anchors, 0.0, 0.3)
    lam = np.linalg.eigvalsh(fim_gtsam(pos, anchors, 8.0, noise))[0]
    drop = lambda_min_drop(pos, anchors, radii, 8.0, noise)
    assert drop > 0
    worst = math.inf
    for _ in range(300):
        angle = rng.uniform(0, 2 * math.pi, size=7)
        r = radii * np.sqrt(rng.uniform(size=7))
        moved = pos + r[:, None] * np.c_[np.cos(angle), np.sin(angle)]
        worst = min(worst, np.linalg.eigvalsh(fim_gtsam(moved, anchors, 8.0, noise))[0])
    assert worst >= lam - drop


# -- plans keep their margins ------------------------------------------------------------------


def final_sigmas(scn: Scenario, traj: np.ndarray) -> np.ndarray:
    """(n, T) worst-axis sigma of every robot in the final network at each timestep (GTSAM)."""
    n, T, _ = traj.shape
    out = np.zeros((n, T))
    for t in range(T):
        out[:, t] = worst_sigma(
            gtsam_blocks(traj[:, t], scn.anchors, scn.sensing_radius, scn.noise)
        )
    return out


def footprint_distance(scn: Scenario, a: np.ndarray, b: np.ndarray) -> float:
    geom = shapely.union_all([shapely.Polygon(p) for ob in scn.obstacles for p in ob.polygons()])
    seg = shapely.LineString([a, b]) if np.any(a != b) else shapely.Point(a)
    return float(geom.distance(seg))


def brute_force_bound(
    scn: Scenario,
    traj: np.ndarray,
    gain: float,
    motion: float,
    pair_margin: str,
    start_sigma: float = 0.0,
) -> float:
    """The certificate of docs/risk.md recomputed from scratch: GTSAM sigmas, the deviation
    recursion written out, every obstacle and pair event with its Gaussian tail."""
    n, T, _ = traj.shape
    r = scn.robot_radius
    sig = final_sigmas(scn, traj)
    u = np.zeros((n, T))
    for t in range(1, T):
        u[:, t] = np.sqrt(
            (1 - gain) ** 2 * u[:, t - 1] ** 2 + gain**2 * sig[:, t - 1] ** 2 + motion**2
        )
    # a start off by start_sigma: its share (1 - g)^t d_0 adds to the standard deviation
    u += start_sigma * (1 - gain) ** np.arange(T)[None, :]
    u[scn.anchors] = 0.0

    def tail(c: float, sd: float) -> float:
        if sd == 0:
            return 0.0 if c >= 0 else 1.0
        return math.exp(-(max(c, 0.0) ** 2) / (2 * sd * sd))  # chi^2_2 tail

    total = 0.0
    for t in range(1, T):
        steps = [t - 1] + ([t] if t < T - 1 else [])
        for i in range(n):
            c = min(footprint_distance(scn, traj[i, s], traj[i, s + 1]) for s in steps) - r
            total += tail(c, u[i, t])
            for j in range(i + 1, n):
                c = min(
                    float(closest_approach(traj[i, s], traj[i, s + 1], traj[j, s], traj[j, s + 1]))
                    for s in steps
                )
                sd = u[i, t] + u[j, t] if pair_margin == "sum" else math.hypot(u[i, t], u[j, t])
                total += tail(c - 2 * r, sd)
    return total


@pytest.mark.parametrize(
    ("planner", "pair_margin", "controller"),
    [("lcgp", "rss", "waypoint"), ("lcgp", "sum", "tracking"), ("astar", "rss", "tracking")],
)
def test_risk_plan_certificate_is_the_brute_force_bound_and_within_delta(
    planner, pair_margin, controller
):
    scn = scenario()
    delta = 0.01
    res = plan(scn, planner, risk=delta, pair_margin=pair_margin, controller=controller)
    assert res.success
    info = res.info["risk"]
    gain = info["gain"]
    assert (gain == 1.0) == (controller == "waypoint")
    bound = brute_force_bound(scn, res.trajectories, gain, 0.05, pair_margin)
    assert bound <= delta
    assert info["certificate"]["bound"] == pytest.approx(bound, rel=1e-4, abs=1e-12)
    # plain planning passes the block and the other robot far closer: its bound is large
    plain = plan(scn, planner)
    assert brute_force_bound(scn, plain.trajectories, gain, 0.05, pair_margin) > 10 * delta


def test_a_replan_from_estimates_is_certified_with_the_estimates_sigma_at_its_start():
    scn = scenario()
    delta = 0.01
    opts = {"risk": delta, "controller": "tracking", "gain": 0.3}
    res = plan(scn, "lcgp", **opts, start_sigma=0.4)
    assert res.success
    info = res.info["risk"]
    assert info["start_sigma"] == 0.4
    bound = brute_force_bound(scn, res.trajectories, 0.3, 0.05, "rss", start_sigma=0.4)
    assert bound <= delta
    assert info["certificate"]["bound"] == pytest.approx(bound, rel=1e-4, abs=1e-12)
    # the same plan judged as if the team stood at its starts is bounded by less
    assert brute_force_bound(scn, res.trajectories, 0.3, 0.05, "rss") < bound
    with pytest.raises(InputError, match="start_sigma"):
        plan(scn, "lcgp", **opts, start_sigma=-1.0)


GAP = [box(9.5, 0, 10.5, 4.6), box(9.5, 5.4, 10.5, 10)]


def test_widest_route_is_the_brute_force_maximin_clearance():
    scn = scenario([*ANCHORS, {"name": "n0", "start": [5, 5], "goal": [15, 5]}], obstacles=GAP)
    context = RoadmapContext.shared(scn)
    roadmap = context.roadmap
    geom = shapely.union_all([shapely.Polygon(p) for ob in scn.obstacles for p in ob.polygons()])
    graph = nx.Graph()
    for a, nbs in enumerate(roadmap.neighbors):
        for b in nbs:
            seg = shapely.LineString([roadmap.positions[a], roadmap.positions[b]])
            graph.add_edge(a, int(b), c=float(geom.distance(seg)))
    start, goal = int(roadmap.start_nodes[3]), int(roadmap.goal_nodes[3])
    # the largest c for which start and goal stay connected by edges of clearance >= c

    def connected(c: float) -> bool:
        sub = graph.edge_subgraph([(u, v) for u, v, d in graph.edges(data=True) if d["c"] >= c])
        return start in sub and goal in sub and nx.has_path(sub, start, goal)

    best = max(c for c in {d["c"] for *_, d in graph.edges(data=True)} if connected(c))
    clearance = roadmap_clearance(context.world, roadmap)
    room, a, b = widest_route(clearance, roadmap, start, goal)
    assert room == pytest.approx(best, abs=1e-9)
    # the route must pass the gap: at most half its width from a wall
    assert room <= 0.4 + 1e-9
    assert 9.0 <= roadmap.positions[a][0] <= 11.0 or 9.0 <= roadmap.positions[b][0] <= 11.0
    # the failing risk plan names that room and a margin that does not fit it
    res = plan(scn, "lcgp", risk=0.01, motion_noise=0.1)
    assert not res.success
    found = re.search(
        r"widest route passes ([0-9.]+) m beyond r at .*?needs k ([0-9.]+) x sd ([0-9.]+) m "
        r"= ([0-9.]+) m",
        res.reason,
    )
    assert found, res.reason
    r_room, k, sd, need = (float(v) for v in found.groups())
    assert r_room == pytest.approx(best - scn.robot_radius, abs=0.006)
    assert need == pytest.approx(k * sd, abs=0.01)
    assert need > r_room
    assert sd >= 0.1  # the motion noise alone
    # and, at the timestep where it failed, the state that came closest to the obstacle margin
    found = re.search(
        r"at t=\d+: obstacle \d+.*?closest .*? has ([0-9.]+) m beyond r, needs ([0-9.]+) m = "
        r"k ([0-9.]+) x sd ([0-9.]+) m",
        res.reason,
    )
    assert found, res.reason
    m_room, m_need, m_k, m_sd = (float(v) for v in found.groups())
    assert m_room < m_need and m_k == pytest.approx(k)
    assert m_need == pytest.approx(m_k * m_sd, abs=0.01)


def test_replan_options_take_the_estimates_largest_sigma():
    scn = scenario()
    belief = scn.starts + np.array([[0, 0], [0, 0], [0, 0], [0.3, -0.2], [-0.1, 0.4]])
    opts = {"risk": 0.01, "controller": "tracking", "gain": 0.3}
    out = replan_options(opts, scn, belief)
    expected = worst_sigma(gtsam_blocks(belief, scn.anchors, scn.sensing_radius, scn.noise))
    assert out["start_sigma"] == pytest.approx(expected[~scn.anchors].max(), rel=1e-9)
    assert {k: v for k, v in out.items() if k != "start_sigma"} == opts
    # the team's own sigmas, per robot (the anchors' are ignored) or one for all
    sig = np.array([9.0, 9.0, 9.0, 0.2, 0.35])
    assert replan_options(opts, scn, belief, sig)["start_sigma"] == 0.35
    assert replan_options(opts, scn, belief, 0.25)["start_sigma"] == 0.25
    # without risk the options are the plan's own
    assert replan_options({"seed": 3}, scn, belief) == {"seed": 3}
    with pytest.raises(InputError, match="belief"):
        replan_options(opts, scn, belief[:3])
    with pytest.raises(InputError, match="sigma"):
        replan_options(opts, scn, belief, np.array([0, 0, 0, 0.1, np.nan]))


def test_crlb_max_plan_meets_the_accuracy_target_at_every_timestep():
    scn = scenario()
    target = 0.5
    res = plan(scn, "lcgp", crlb_max=target)
    assert res.success
    traj = res.trajectories
    for t in range(traj.shape[1]):
        blocks = gtsam_blocks(traj[:, t], scn.anchors, scn.sensing_radius, scn.noise)
        rms = np.sqrt(np.trace(blocks, axis1=1, axis2=2))
        assert np.all(rms[~scn.anchors] <= target + 1e-12)
    # and the target binds: the plain plan misses it somewhere
    plain = plan(scn, "lcgp").trajectories
    worst = max(
        np.sqrt(
            np.trace(
                gtsam_blocks(plain[:, t], scn.anchors, scn.sensing_radius, scn.noise),
                axis1=1,
                axis2=2,
            )
        ).max()
        for t in range(plain.shape[1])
    )
    assert worst > target


def test_default_risk_none_is_the_plain_plan_bit_for_bit():
    scn = scenario()
    for planner in ("lcgp", "astar"):
        a = plan(scn, planner)
        b = plan(scn, planner, risk=None, crlb_max=None)
        assert np.array_equal(a.trajectories, b.trajectories)
        assert "risk" not in a.info["search"] and "risk" not in a.info


# -- feasibility and hostile values ------------------------------------------------------------


def test_goal_that_cannot_meet_the_obstacle_margin_is_reported_before_any_search():
    # n0's goal hugs the block: 0.05 m beyond the radius, and the motion noise of its last
    # step alone (0.05 m per axis) leaves it there with a probability far above delta
    robots = [*ANCHORS, {"name": "n0", "start": [5, 3], "goal": [8.75, 5.0]}]
    scn = scenario(robots)
    assert plan(scn, "lcgp").success
    rep = check_feasibility(scn, planner="lcgp", risk=RiskSettings(0.01))
    kinds = [r.kind for r in rep.reasons]
    assert kinds == ["goal_risk"]
    assert rep.reasons[0].robots == ("n0",)
    assert "n0 obstacle: 0.05 m beyond the radius, P >= 0.607" in rep.reasons[0].evidence
    res = plan(scn, "lcgp", risk=0.01)
    assert not res.success and res.attempts == [] and res.orderings_tried == 0
    assert res.info["infeasible"][0]["kind"] == "goal_risk"
    assert "cannot meet the risk bound" in res.reason


def test_cli_reports_infeasible_margins_in_one_line(tmp_path, capsys):
    import yaml

    robots = [*ANCHORS, {"name": "n0", "start": [5, 3], "goal": [8.75, 5.0]}]
    scn = scenario(robots)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(scn.to_dict()))
    assert main(["plan", str(path), "--out", str(tmp_path / "p"), "--risk", "0.01"]) == 1
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if "goal configuration cannot meet" in ln]
    assert len(lines) == 1 and "n0 obstacle" in lines[0]


def test_cli_prints_the_certified_bound_of_a_tracking_plan(tmp_path, capsys):
    import json

    import yaml

    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(scenario().to_dict()))
    out_dir = tmp_path / "p"
    args = ["plan", str(path), "--out", str(out_dir), "--risk", "0.01"]
    assert main([*args, "-O", "controller=tracking", "-O", "gain=0.4"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("risk:")]
    risk = json.loads((out_dir / "plan.json").read_text())["risk"]
    assert risk["controller"] == "tracking" and risk["gain"] == 0.4
    bound = risk["certificate"]["bound"]
    assert 0.0 <= bound <= 0.01
    assert lines == [
        f"risk: certified P(any collision or intrusion) <= {bound:.3g} (delta 0.01; snapshot "
        "estimator, tracking controller (gain 0.4), motion noise 0.05 m)"
    ]
    # a plan from estimates says how far off its start is assumed
    again = [*args[:3], str(tmp_path / "q"), *args[4:], "-O", "controller=tracking"]
    assert main([*again, "-O", "gain=0.4", "-O", "start_sigma=0.2"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("risk:")]
    risk = json.loads((tmp_path / "q" / "plan.json").read_text())["risk"]
    assert risk["start_sigma"] == 0.2 and risk["certificate"]["bound"] <= 0.01
    assert lines and lines[0].endswith(
        "tracking controller (gain 0.4), start deviation sd 0.2 m, motion noise 0.05 m)"
    )


@pytest.mark.parametrize("value", [0, 1, 1.5, -0.1, math.nan, math.inf, "often", True])
def test_hostile_risk_values_are_input_errors(value):
    with pytest.raises(InputError) as err:
        plan(scenario(), "lcgp", risk=value)
    assert err.value.field == "risk"


@pytest.mark.parametrize("value", ["0", "1", "-0.5", "nan", "inf", "often"])
def test_hostile_risk_flags_are_one_line_errors(tmp_path, capsys, value):
    import yaml

    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(scenario().to_dict()))
    assert main(["plan", str(path), "--out", str(tmp_path / "p"), "--risk", value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --risk:")


def test_risk_options_are_not_taken_by_rrt_and_crlb_max_must_be_positive():
    with pytest.raises(InputError):
        plan(scenario(), "rrt", risk=0.1)
    with pytest.raises(InputError):
        plan(scenario(), "lcgp", crlb_max=0.0)


def test_risk_min_finds_a_delta_within_an_unlimited_budget():
    res = plan(scenario(), "lcgp", risk="min", distance_budget=None)
    assert res.success
    info = res.info["min_risk"]
    reached = info["delta_reached"]
    assert reached is not None and 0 < reached <= 0.5
    assert res.info["risk"]["delta"] == reached
    tried = [a["delta"] for a in info["attempts"]]
    ok = [a["delta"] for a in info["attempts"] if a["within_budget"]]
    assert min(ok) == reached
    # the bracket below the reached delta failed, within the resolution
    failed = [d for d in tried if d < reached]
    assert info["stop_reason"] == "smallest delta reached" or (
        failed and reached / max(failed) <= 2.0 + 1e-12
    )


def test_a_smaller_k_after_a_failed_search_is_tried_once_on_its_furthest_order():
    from dataclasses import replace

    from scipy.stats import chi2

    from lcgp_gtsam.model.world import World
    from lcgp_gtsam.planning.budget import Deadline
    from lcgp_gtsam.planning.result import OrderingAttempt
    from lcgp_gtsam.planning.risk_certified import plan_certified

    scn = scenario()
    plain = plan(scn, "lcgp")
    names = scn.robot_names
    tried = [
        OrderingAttempt([*names[:3], "n0", "n1"], False, "n0", 3, "no path", robots_planned=3),
        OrderingAttempt([*names[:3], "n1", "n0"], False, "n0", 5, "no path", robots_planned=4),
        OrderingAttempt([*names[:3], "n0", "n1"], False, "n1", 2, "no path", robots_planned=4),
    ]
    calls: list[tuple[float, dict]] = []

    def plan_once(settings, **overrides):
        calls.append((settings.k_search, overrides))
        return replace(plain, success=False, reason="no path", attempts=tried)

    settings = RiskSettings(0.01).resolved(scn)
    res = plan_certified(plan_once, scn, World.from_scenario(scn), settings, Deadline())
    assert not res.success
    k_first = math.sqrt(chi2.isf(0.01 / 2, 2))
    k_small = math.sqrt(chi2.isf(0.01, 2))
    assert [k for k, _ in calls] == pytest.approx([k_first, k_small], rel=1e-9)
    # the first search tries every order; the retry the last of those that planned the most
    assert calls[0][1] == {}
    assert calls[1][1] == {"order": [*names[:3], "n0", "n1"], "max_orderings": 1}


def test_clearances_of_points_and_segments_to_discs_and_polygons():
    from lcgp_gtsam.model.world import World
    from lcgp_gtsam.planning.risk import point_clearance, segment_clearance

    square = shapely.Polygon([(10, 0), (12, 0), (12, 2), (10, 2)])
    world = World.build(
        2, np.array([[0, 20], [0, 20]]), [square], 0.2, circles=np.array([[5.0, 5.0, 1.0]])
    )
    pts = np.array([[5.0, 8.0], [9.0, 1.0], [5.0, 5.5]])
    np.testing.assert_allclose(point_clearance(world, pts), [2.0, 1.0, 0.0], atol=1e-12)
    a = np.array([[0.0, 7.0], [8.0, 4.0], [3.0, 3.0]])
    b = np.array([[10.0, 7.0], [14.0, 4.0], [3.0, 3.0]])
    want = [1.0, 2.0, math.hypot(2, 2) - 1.0]
    np.testing.assert_allclose(segment_clearance(world, a, b), want, atol=1e-12)


def test_certified_loop_raises_k_after_a_large_bound_and_reports_the_best_plan():
    from dataclasses import replace

    from scipy.stats import chi2

    from lcgp_gtsam.model.world import World
    from lcgp_gtsam.planning.budget import Deadline
    from lcgp_gtsam.planning.risk_certificate import certify
    from lcgp_gtsam.planning.risk_certified import SAFETY, plan_certified

    scn = scenario()
    plain = plan(scn, "lcgp")  # passes the block and the other robot closely: a large bound
    asked: list[float] = []

    def plan_once(settings, **overrides):
        asked.append(settings.k_search)
        assert overrides == {}  # raising k after a certificate searches every order again
        if len(asked) == 1:
            return plain
        return replace(plain, success=False, reason="no path")

    settings = RiskSettings(0.01).resolved(scn)
    res = plan_certified(plan_once, scn, World.from_scenario(scn), settings, Deadline())
    cert = certify(scn, World.from_scenario(scn), plain.trajectories, settings.deviation)
    assert cert.total > 0.01
    k0 = math.sqrt(chi2.isf(0.01 / 2, 2))  # tail delta / m, m = 2 non-anchors
    count = cert.total / chi2.sf(k0 * k0, 2)
    k1 = max(math.sqrt(chi2.isf(0.01 / (SAFETY * count), 2)), 1.05 * k0)
    assert asked == pytest.approx([k0, k1], rel=1e-9)
    assert not res.success
    assert res.info["risk"]["best_bound"] == pytest.approx(cert.total, rel=1e-5)
    assert [a["success"] for a in res.info["risk"]["attempts"]] == [True, False]
    assert f"certified P(any collision or intrusion) <= {cert.total:.3g} > delta 0.01" in (
        res.reason
    )

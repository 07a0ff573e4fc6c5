"""Write the bundled scenario files: the paper's five cases and a family of larger ones.

The five cases are the exact data of the paper's section V (data/paper_table1.csv
holds the table they reproduce). The scaling family keeps the case-5 density: n robots start
in a block in the lower-left of a square world of side 35 * sqrt(n / 20) with an S-shaped pair
of dividers and must reach a block in the upper-right; every seventh robot is an anchor.
Run: python benchmarks/make_scale_scenarios.py
"""

from __future__ import annotations

import math
from pathlib import Path

import yaml

OUT = Path(__file__).resolve().parent.parent / "data" / "scenarios"
S = 35.0
#: Team sizes of the scaling family (scale-<n>robots.yaml).
SCALE_ROBOTS = (20, 50, 100, 200)

COMMON = {
    "sensing_radius": 8.0,
    "noise": {"model": "gaussian", "sigma": 0.25},
    "constraints": {"e_bound": 0.25, "a_bound": None},
    "robot_radius": 0.2,
    "roadmap": {"samples": 850, "max_edge": 2.0, "neighbors": 9, "margin": 0.1},
    "seed": 0,
}


def row(a, b, count, radius=0.75):
    return {"circle_row": {"from": list(a), "to": list(b), "count": count, "radius": radius}}


def walls(count, side=S):
    return [
        row((0, 0), (0, side), count),
        row((side, 0), (side, side), count),
        row((0, 0), (side, 0), count),
        row((0, side), (side, side), count),
    ]


ENVS = {
    "rectangle": walls(70),
    "curve_maze": walls(65)
    + [row((S / 3, 0), (S / 3, 17.5), 65), row((2 * S / 3, 17.5), (2 * S / 3, S), 65)],
    "adversarial1": walls(65)
    + [row((S / 3, 0), (S / 3, 28), 65), row((2 * S / 3, 7), (2 * S / 3, S), 65)],
}

CASES = {
    1: (
        "rectangle",
        "low",
        "(3,3) (4,2) (2,3) (6,6) (5,3) (2,6)",
        "(26,31) (27,28) (28,27) (26,28) (30,31) (29,28)",
    ),
    2: (
        "curve_maze",
        "medium",
        "(2,2) (2,4) (4,2) (4,4) (6,4) (6,6) (8,6) (8,8)",
        "(26,27) (26,29) (28,27) (28,29) (30,29) (30,31) (32,31) (32,33)",
    ),
    3: (
        "adversarial1",
        "high",
        "(2,2) (2,4) (4,2) (4,4) (6,4) (6,6) (8,6) (8,8)",
        "(26,27) (26,29) (28,27) (28,29) (30,29) (30,31) (32,31) (32,33)",
    ),
    4: (
        "adversarial1",
        "high",
        "(2,2) (2,4) (2,6) (4,2) (4,4) (4,6) (6,2) (6,4) (6,6) (8,2) (8,4) (8,6)",
        "(26,27) (26,29) (26,31) (28,27) (28,29) (28,31) (30,27) (30,29) (30,31) (32,27) "
        "(32,29) (32,31)",
    ),
    5: (
        "adversarial1",
        "high",
        "(2,8) (8,2) (4,8) (8,10) (6,6) (2,6) (6,4) (4,10) (6,2) (4,4) "
        "(8,6) (8,8) (4,2) (2,10) (2,2) (6,10) (6,8) (8,4) (2,4) (4,6)",
        "(26,26) (32,20) (28,26) (32,28) (30,24) (26,24) (30,22) (28,28) (30,20) (28,22) "
        "(32,24) (32,26) (28,20) (26,28) (26,20) (30,28) (30,26) (32,22) (26,22) (28,24)",
    ),
}


def points(text):
    return [[float(v) for v in p.strip("()").split(",")] for p in text.split()]


def case_file(case):
    env, complexity, starts, goals = CASES[case]
    starts, goals = points(starts), points(goals)
    robots = [
        {"name": f"r{k}", "start": s, "goal": g, "anchor": k < 3}
        for k, (s, g) in enumerate(zip(starts, goals, strict=True))
    ]
    name = f"case{case}-{env.replace('_', '-')}-{len(robots)}robots"
    return name, {
        "name": name,
        "description": f"Paper case {case}: {len(robots)} robots, {env} "
        f"({complexity} complexity); the first three robots are anchors.",
        "dimension": 2,
        "bounds": {"x": [0.0, S], "y": [0.0, S]},
        "obstacles": ENVS[env],
        "robots": robots,
        **COMMON,
    }


def scaled_file(n):
    """An adversarial1-like world grown so the robot density matches case 5.

    Anchors keep case 5's share (3 of 20): every seventh robot, spread through the block, so
    the anchors are never collinear and no non-anchor is many hops from one.
    """
    side = round(S * math.sqrt(n / 20.0), 1)
    count = round(65 * side / S)
    cols = math.ceil(math.sqrt(n))
    robots = []
    for k in range(n):
        r, c = divmod(k, cols)
        start = [2.0 + 2.0 * c, 2.0 + 2.0 * r]
        goal = [side - 2.0 - 2.0 * (cols - 1) + 2.0 * c, side - 2.0 - 2.0 * r]
        robots.append({"name": f"r{k}", "start": start, "goal": goal, "anchor": k % 7 == 0})
    obstacles = walls(count, side) + [
        row((side / 3, 0), (side / 3, side * 0.8), count),
        row((2 * side / 3, side * 0.2), (2 * side / 3, side), count),
    ]
    samples = round(850 * (side / S) ** 2)
    name = f"scale-{n}robots"
    return name, {
        "name": name,
        "description": f"Scaling benchmark: {n} robots in an S-corridor world of side {side} m "
        "(case-5 density); every seventh robot is an anchor.",
        "dimension": 2,
        "bounds": {"x": [0.0, side], "y": [0.0, side]},
        "obstacles": obstacles,
        "robots": robots,
        **{**COMMON, "roadmap": {**COMMON["roadmap"], "samples": samples}},
    }


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    files = [case_file(c) for c in CASES] + [scaled_file(n) for n in SCALE_ROBOTS]
    for name, data in files:
        path = OUT / f"{name}.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
        print(path.relative_to(OUT.parent.parent))


if __name__ == "__main__":
    main()

"""The bundled case files hold exactly the data of the paper's five cases (section V).

The expected values are typed in here from the paper-cases document, independently of the
script that wrote the files.
"""

from __future__ import annotations

import numpy as np
import pytest

from lcgp_gtsam.model.scenario import load_scenario

STARTS_2_3 = "(2,2) (2,4) (4,2) (4,4) (6,4) (6,6) (8,6) (8,8)"
GOALS_2_3 = "(26,27) (26,29) (28,27) (28,29) (30,29) (30,31) (32,31) (32,33)"
EXPECTED = {
    1: ("(3,3) (4,2) (2,3) (6,6) (5,3) (2,6)", "(26,31) (27,28) (28,27) (26,28) (30,31) (29,28)"),
    2: (STARTS_2_3, GOALS_2_3),
    3: (STARTS_2_3, GOALS_2_3),
    4: (
        "(2,2) (2,4) (2,6) (4,2) (4,4) (4,6) (6,2) (6,4) (6,6) (8,2) (8,4) (8,6)",
        "(26,27) (26,29) (26,31) (28,27) (28,29) (28,31) (30,27) (30,29) (30,31) (32,27) "
        "(32,29) (32,31)",
    ),
    5: (
        "(2,8) (8,2) (4,8) (8,10) (6,6) (2,6) (6,4) (4,10) (6,2) (4,4) (8,6) (8,8) (4,2) "
        "(2,10) (2,2) (6,10) (6,8) (8,4) (2,4) (4,6)",
        "(26,26) (32,20) (28,26) (32,28) (30,24) (26,24) (30,22) (28,28) (30,20) (28,22) "
        "(32,24) (32,26) (28,20) (26,28) (26,20) (30,28) (30,26) (32,22) (26,22) (28,24)",
    ),
}


def pts(s: str) -> np.ndarray:
    return np.array([[float(v) for v in p.strip("()").split(",")] for p in s.split()])


def line(a, b, n):
    return np.column_stack([np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n)])


def walls(n):
    return [
        line((0, 0), (0, 35), n),
        line((35, 0), (35, 35), n),
        line((0, 0), (35, 0), n),
        line((0, 35), (35, 35), n),
    ]


ENV = {
    1: walls(70),
    2: walls(65) + [line((35 / 3, 0), (35 / 3, 17.5), 65), line((70 / 3, 17.5), (70 / 3, 35), 65)],
    3: walls(65) + [line((35 / 3, 0), (35 / 3, 28), 65), line((70 / 3, 7), (70 / 3, 35), 65)],
}
ENV[4] = ENV[5] = ENV[3]


def as_set(centres: np.ndarray) -> set[tuple[float, float]]:
    return {(round(x, 9), round(y, 9)) for x, y in centres}


@pytest.mark.parametrize("case", [1, 2, 3, 4, 5])
def test_case_file_matches_paper(case, case_files):
    scn = load_scenario(case_files[case])
    starts, goals = (pts(s) for s in EXPECTED[case])
    assert len(scn.robots) == len(starts)
    np.testing.assert_array_equal(scn.starts, starts)
    np.testing.assert_array_equal(scn.goals, goals)
    assert scn.anchors.tolist() == [True] * 3 + [False] * (len(starts) - 3)
    assert scn.bounds == ((0.0, 35.0), (0.0, 35.0))
    assert scn.sensing_radius == 8.0
    assert scn.noise.model == "gaussian" and scn.noise.sigma == 0.25
    assert scn.constraints.e_bound == 0.25 and scn.constraints.a_bound is None
    assert (scn.roadmap.samples, scn.roadmap.max_edge, scn.roadmap.neighbors) == (850, 2.0, 9)
    circles = scn.circle_obstacles()
    expected = np.vstack(ENV[case])
    assert len(circles) == len(expected)  # rows overlap at corners: count with duplicates
    assert np.all(circles[:, 2] == 0.75)
    assert as_set(circles[:, :2]) == as_set(expected)

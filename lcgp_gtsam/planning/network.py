"""The robots planned so far, as positions over time: what prioritized planning conditions on.

Planners only ever ask "where is everybody planned so far at timestep t" and "from when on is
nobody moving", so the network stores positions (not roadmap nodes) and works for graph and
continuous planners alike. A robot that has arrived holds its last position forever.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PlannedNetwork:
    """Trajectories of the planned robots, each held at its last position after it ends."""

    dimension: int
    robots: list[int] = field(default_factory=list)  # scenario indices, in planning order
    anchors: list[bool] = field(default_factory=list)
    _trajectories: list[np.ndarray] = field(default_factory=list)
    _stack: np.ndarray | None = None
    _end: int = 0

    def add(self, robot: int, anchor: bool, trajectory: np.ndarray) -> None:
        traj = np.asarray(trajectory, dtype=float).reshape(-1, self.dimension)
        self.robots.append(robot)
        self.anchors.append(bool(anchor))
        self._trajectories.append(traj)
        self._stack = None
        self._end = max(self._end, len(traj) - 1)

    def __len__(self) -> int:
        return len(self.robots)

    @property
    def end(self) -> int:
        """Last timestep at which a planned robot may still move; static from here on."""
        return self._end

    @property
    def anchor_mask(self) -> np.ndarray:
        return np.array(self.anchors, dtype=bool)

    def stacked(self) -> np.ndarray:
        """All planned trajectories padded to a common length: (m, end + 1, d)."""
        if self._stack is None:
            T = self.end + 1
            out = np.empty((len(self.robots), T, self.dimension))
            for k, traj in enumerate(self._trajectories):
                out[k, : len(traj)] = traj
                out[k, len(traj) :] = traj[-1]
            self._stack = out
        return self._stack

    def at(self, t: int) -> np.ndarray:
        """Positions (m, d) of the planned robots at timestep t (held after their end)."""
        if not self.robots:
            return np.empty((0, self.dimension))
        s = self.stacked()
        return s[:, min(t, s.shape[1] - 1), :]

    def trajectory(self, robot: int) -> np.ndarray:
        return self._trajectories[self.robots.index(robot)]

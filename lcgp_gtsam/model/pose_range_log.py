"""Range logs of robots with poses: the data of a PyFactorGraph (``.pyfg``) problem, as frames.

A :class:`PoseRangeLog` is a range log (docs/formats.md, "Range logs") whose robots have
poses (2-D: position and heading; 3-D: position and unit quaternion) and whose odometry is a
relative pose with its covariance, as in the ``.pyfg`` files of PyFactorGraph and CORA. Every
frame has one row per record, in the order the records came:

    poses              robot,t,time,<pose>                       a pose (robot letter, index t)
    beacons            robot,x,y[,z]                             a landmark, named L<k>
    odometry           robot,t,robot_to,t_to,time,<delta>,cov_*  a relative pose t -> t_to
    ranges             t,robot_a,robot_b,t_b,range,sigma,time    t / t_b the pose index of a / b
                                                                 (-1 at a beacon end)
    pose_priors        robot,t,time,<pose>,cov_*                 a prior on a pose
    beacon_priors      robot,time,x,y[,z],cov_*                  a prior on a beacon
    relative_positions robot,t,beacon,time,x,y[,z],cov_*         a beacon seen from a pose

``<pose>`` is ``x,y,theta`` (2-D) or ``x,y,z,qx,qy,qz,qw`` (3-D); ``<delta>`` the same with a
``d`` prefix (``dx,dy,dtheta``). The covariance columns are the upper triangle, row by row, of
the covariance over the tangent axes ``x,y,theta`` (2-D) or ``x,y,z,rx,ry,rz`` (3-D: translation
first, as in PyFactorGraph), named ``cov_<a>_<b>``. ``sigma`` is a standard deviation (a
``.pyfg`` file stores the variance). No file access here: :mod:`lcgp_gtsam.io.pyfg` reads and
writes the files.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = [
    "BEACON_PREFIX",
    "PoseRangeLog",
    "cov_columns",
    "covariance_matrices",
    "pose_columns",
    "tangent_axes",
]

#: Beacon (landmark) names are this letter and a number; robots are the other capitals.
BEACON_PREFIX = "L"


def pose_columns(dimension: int, prefix: str = "") -> list[str]:
    """The value columns of a pose (``prefix`` "d" for a relative pose)."""
    if dimension == 2:
        return [f"{prefix}x", f"{prefix}y", f"{prefix}theta"]
    return [f"{prefix}x", f"{prefix}y", f"{prefix}z", "qx", "qy", "qz", "qw"]


def tangent_axes(dimension: int, pose: bool = True) -> list[str]:
    """The axes of a covariance: a pose's tangent axes, or a position's."""
    if not pose:
        return ["x", "y", "z"][:dimension]
    return ["x", "y", "theta"] if dimension == 2 else ["x", "y", "z", "rx", "ry", "rz"]


def cov_columns(dimension: int, pose: bool = True) -> list[str]:
    """The covariance columns (upper triangle, row by row)."""
    axes = tangent_axes(dimension, pose)
    return [f"cov_{a}_{b}" for i, a in enumerate(axes) for b in axes[i:]]


def covariance_matrices(frame: pd.DataFrame, dimension: int, pose: bool = True) -> np.ndarray:
    """(m, k, k) symmetric covariance matrices of the rows of ``frame``."""
    k = len(tangent_axes(dimension, pose))
    upper = frame[cov_columns(dimension, pose)].to_numpy(dtype=float)
    out = np.zeros((len(frame), k, k))
    rows, cols = np.triu_indices(k)
    out[:, rows, cols] = upper
    out[:, cols, rows] = upper
    return out


@dataclass(frozen=True)
class PoseRangeLog:
    """The records of a pose-and-range problem (layout: the module docstring).

    ``dimension`` 2 or 3; ``robots`` the robot letters in the order of their first pose.
    """

    dimension: int
    poses: pd.DataFrame
    beacons: pd.DataFrame
    odometry: pd.DataFrame
    ranges: pd.DataFrame
    pose_priors: pd.DataFrame
    beacon_priors: pd.DataFrame
    relative_positions: pd.DataFrame

    @property
    def robots(self) -> list[str]:
        return list(dict.fromkeys(self.poses["robot"].tolist()))

    @property
    def beacon_names(self) -> list[str]:
        return self.beacons["robot"].tolist()

    def counts(self) -> dict[str, int]:
        """How many records of each kind the log holds."""
        return {
            "poses": len(self.poses),
            "beacons": len(self.beacons),
            "odometry": len(self.odometry),
            "ranges": len(self.ranges),
            "pose_priors": len(self.pose_priors),
            "beacon_priors": len(self.beacon_priors),
            "relative_positions": len(self.relative_positions),
        }

    def positions(self) -> np.ndarray:
        """(N, d) positions of the pose vertices (rows of ``poses``)."""
        return self.poses[["x", "y", "z"][: self.dimension]].to_numpy(dtype=float)

    def beacon_positions(self) -> np.ndarray:
        """(B, d) positions of the beacons (rows of ``beacons``)."""
        return self.beacons[["x", "y", "z"][: self.dimension]].to_numpy(dtype=float)

    def range_sigmas(self) -> np.ndarray:
        return self.ranges["sigma"].to_numpy(dtype=float)

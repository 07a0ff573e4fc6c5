"""Timed waypoints a controller can follow: time, position, heading and speed of every row.

A plan moves every robot at constant velocity along a straight segment during each timestep,
so its timed waypoints are the plan's positions with

    heading   the direction (rad, counter-clockwise from +x, in (-pi, pi]) of the robot's next
              motion in the x-y plane: a robot that waits keeps the heading it will leave with,
              after its last motion it keeps that motion's heading, and one that never moves
              faces +x (heading 0)
    speed     the speed (m/s) of the motion from this row to the next (0 in the last row)

With ``turn_in_place`` (unicycle kinematics: no sideways motion), a row is added wherever the
heading changes on arrival: the robot arrives with the heading it came with and speed 0, then
the row of the plan, at the same time and position, gives the new heading; the plan's timing
assumes that turn takes no time. ``yaw_quaternions`` turns headings into the (qx, qy, qz, qw)
of a rotation about z, what TUM files and ROS poses hold.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

#: Displacements shorter than this (m) in the x-y plane have no direction (waits, z-only).
STILL = 1e-12


def headings(xy: np.ndarray) -> np.ndarray:
    """The heading of every row of a (T, 2+) path (see the module docstring)."""
    pos = np.asarray(xy, dtype=float)[:, :2]
    T = len(pos)
    out = np.zeros(T)
    if T < 2:
        return out
    step = np.diff(pos, axis=0)
    moving = np.hypot(step[:, 0], step[:, 1]) > STILL
    if not moving.any():
        return out
    direction = np.arctan2(step[:, 1], step[:, 0])
    # each row: the direction of the first motion at or after it, else the last motion's
    moves = np.flatnonzero(moving)
    nxt = np.searchsorted(moves, np.arange(T), side="left")
    nxt = np.minimum(nxt, len(moves) - 1)
    return direction[moves[nxt]]


def speeds(positions: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Speed (m/s) of the motion leaving every row of a (T, d) path; 0 in the last row."""
    pos = np.asarray(positions, dtype=float)
    t = np.asarray(times, dtype=float)
    out = np.zeros(len(pos))
    if len(pos) > 1:
        out[:-1] = np.linalg.norm(np.diff(pos, axis=0), axis=1) / np.diff(t)
    return out


def yaw_quaternions(heading: np.ndarray) -> np.ndarray:
    """(T, 4) quaternions ``qx qy qz qw`` of rotations by ``heading`` about z."""
    h = np.asarray(heading, dtype=float)
    q = np.zeros((len(h), 4))
    q[:, 2] = np.sin(h / 2)
    q[:, 3] = np.cos(h / 2)
    return q


def waypoint_table(
    times: np.ndarray, positions: np.ndarray, *, turn_in_place: bool = False
) -> pd.DataFrame:
    """One robot's timed waypoints: columns ``time, x, y[, z], heading, speed``.

    ``positions`` is (T, 2) or (T, 3) with increasing ``times`` (s); the columns follow the
    module docstring, ``turn_in_place`` adds the turn rows of a unicycle.
    """
    t = np.asarray(times, dtype=float)
    pos = np.asarray(positions, dtype=float)
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("waypoint times must increase")
    head = headings(pos)
    rows = (t, pos, head, speeds(pos, t))
    if turn_in_place and len(pos) > 1:
        rows = _with_turns(*rows)
    every_t, every_p, every_h, every_v = rows
    table = pd.DataFrame({"time": every_t})
    for k, axis in enumerate("xyz"[: pos.shape[1]]):
        table[axis] = every_p[:, k]
    table["heading"] = every_h
    table["speed"] = every_v
    return table


def _with_turns(
    t: np.ndarray, pos: np.ndarray, head: np.ndarray, speed: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rows (time, position, heading, speed) with a turn row before every plan row that a
    move reaches with another heading than it leaves with: same time and position, the
    arrival heading, speed 0."""
    step = np.diff(pos[:, :2], axis=0)
    arrived = np.hypot(step[:, 0], step[:, 1]) > STILL  # row k + 1 is reached by a move
    arrival = np.arctan2(step[:, 1], step[:, 0])
    turn = np.flatnonzero(arrived & (np.abs(_wrap(head[1:] - arrival)) > STILL)) + 1
    # each turn row goes just before the plan row of the same time
    order = np.argsort(np.concatenate([np.arange(len(t)) * 2 + 1, turn * 2]), kind="stable")
    return (
        np.concatenate([t, t[turn]])[order],
        np.concatenate([pos, pos[turn]])[order],
        np.concatenate([head, arrival[turn - 1]])[order],
        np.concatenate([speed, np.zeros(len(turn))])[order],
    )


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi

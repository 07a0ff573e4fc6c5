"""Timed waypoints as ROS 2 ``nav_msgs/msg/Path`` messages in a rosbag2, through ``rosbags``.

One topic per robot, ``/<name>/path``, holds one ``nav_msgs/msg/Path``: a ``PoseStamped`` per
waypoint (:mod:`lcgp_gtsam.io.waypoints`), stamped with the waypoint's time (seconds from the
start of the plan), positioned at it (z = 0 in 2-D) and oriented by its heading (a rotation
about z), all in the frame ``frame_id``. The bag is MCAP (``storage="mcap"``) or SQLite 3
(``"sqlite3"``), rosbag2 version 9, readable by ``ros2 bag`` and by ``rosbags`` without ROS.

``rosbags`` is an optional dependency (``pip install 'lcgp-gtsam[ros]'``): it is imported only
here, when a bag is written or read, and its absence is one ``InputError``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.waypoints import yaw_quaternions

STORAGES = ("mcap", "sqlite3")
PATH_TYPE = "nav_msgs/msg/Path"
#: The frame of every pose unless told otherwise.
FRAME_ID = "map"

_TOPIC_UNSAFE = re.compile(r"[^A-Za-z0-9_]")


def require_rosbags() -> tuple[ModuleType, ModuleType]:
    """``rosbags.rosbag2`` and ``rosbags.typesys``, or ``InputError`` saying how to install."""
    try:
        import rosbags.rosbag2 as rosbag2
        import rosbags.typesys as typesys
    except ImportError:
        raise InputError(
            "format nav-path",
            "needs the rosbags library: pip install 'lcgp-gtsam[ros]' (or pip install rosbags)",
        ) from None
    return rosbag2, typesys


def topic_names(stems: Mapping[str, str]) -> dict[str, str]:
    """A ROS topic ``/<name>/path`` for every robot from its file stem (letters, digits and
    ``_`` only, starting with a letter; distinct)."""
    out: dict[str, str] = {}
    taken: set[str] = set()
    for robot, stem in stems.items():
        name = _TOPIC_UNSAFE.sub("_", stem)
        if not name or not name[0].isalpha():
            name = "r" + name
        candidate, k = name, 1
        while candidate in taken:
            k += 1
            candidate = f"{name}_{k}"
        taken.add(candidate)
        out[robot] = f"/{candidate}/path"
    return out


def _stamp(store: Any, seconds: float) -> Any:
    sec = int(np.floor(seconds))
    nanosec = min(round((seconds - sec) * 1e9), 999_999_999)
    return store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def path_message(store: Any, table: pd.DataFrame, frame_id: str) -> Any:
    """A ``nav_msgs/msg/Path`` of one robot's waypoint table."""
    t = store.types
    quats = yaw_quaternions(table["heading"].to_numpy(dtype=float))
    z = table["z"].to_numpy(dtype=float) if "z" in table else np.zeros(len(table))
    poses = []
    for k, (time, x, y) in enumerate(table[["time", "x", "y"]].itertuples(index=False)):
        header = t["std_msgs/msg/Header"](stamp=_stamp(store, float(time)), frame_id=frame_id)
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z[k])),
            orientation=t["geometry_msgs/msg/Quaternion"](
                x=float(quats[k, 0]),
                y=float(quats[k, 1]),
                z=float(quats[k, 2]),
                w=float(quats[k, 3]),
            ),
        )
        poses.append(t["geometry_msgs/msg/PoseStamped"](header=header, pose=pose))
    start = float(table["time"].iloc[0]) if len(table) else 0.0
    header = t["std_msgs/msg/Header"](stamp=_stamp(store, start), frame_id=frame_id)
    return t[PATH_TYPE](header=header, poses=poses)


def write_nav_path_bag(
    bag: str | Path,
    tables: Mapping[str, pd.DataFrame],
    topics: Mapping[str, str],
    *,
    storage: str = "mcap",
    frame_id: str = FRAME_ID,
) -> None:
    """Write a rosbag2 folder ``bag`` (must not exist) with one Path per robot of ``tables``
    on ``topics[robot]``; each message is logged at its path's first time."""
    if storage not in STORAGES:
        raise InputError("storage", f"must be one of {', '.join(STORAGES)}, got {storage!r:.40}")
    rosbag2, typesys = require_rosbags()
    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    plugin = rosbag2.StoragePlugin.MCAP if storage == "mcap" else rosbag2.StoragePlugin.SQLITE3
    with rosbag2.Writer(Path(bag), version=9, storage_plugin=plugin) as writer:
        for robot, table in tables.items():
            conn = writer.add_connection(topics[robot], PATH_TYPE, typestore=store)
            msg = path_message(store, table, frame_id)
            start = float(table["time"].iloc[0]) if len(table) else 0.0
            writer.write(conn, round(start * 1e9), store.serialize_cdr(msg, PATH_TYPE))


def read_nav_path_bag(bag: str | Path) -> dict[str, pd.DataFrame]:
    """Every ``nav_msgs/msg/Path`` of a bag, by topic: a frame of its poses with columns
    ``time, x, y, z, qx, qy, qz, qw, frame_id`` (the last message of a topic)."""
    rosbag2, typesys = require_rosbags()
    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    out: dict[str, pd.DataFrame] = {}
    with rosbag2.Reader(Path(bag)) as reader:
        conns = [c for c in reader.connections if c.msgtype == PATH_TYPE]
        for conn, _, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            rows = [
                {
                    "time": p.header.stamp.sec + p.header.stamp.nanosec * 1e-9,
                    "x": p.pose.position.x,
                    "y": p.pose.position.y,
                    "z": p.pose.position.z,
                    "qx": p.pose.orientation.x,
                    "qy": p.pose.orientation.y,
                    "qz": p.pose.orientation.z,
                    "qw": p.pose.orientation.w,
                    "frame_id": p.header.frame_id,
                }
                for p in msg.poses
            ]
            out[conn.topic] = pd.DataFrame(rows)
    return out

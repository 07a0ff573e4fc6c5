"""PyFactorGraph ``.pyfg`` files: read into, and write from, a :class:`PoseRangeLog`.

A ``.pyfg`` file (the text format of PyFactorGraph and CORA) has one record per line, fields
separated by spaces. The records, with the meaning PyFactorGraph's own reader and writer give
them (``py_factor_graph/io/pyfg_text.py``):

    VERTEX_SE2 time A12 x y theta                        a pose of robot A, index 12
    VERTEX_SE3:QUAT time A12 x y z qx qy qz qw
    VERTEX_XY L0 x y                                     a landmark (here: a known beacon)
    VERTEX_XYZ L0 x y z
    VERTEX_SE2:PRIOR time A0 x y theta C(6)              a prior on a pose
    VERTEX_SE3:QUAT:PRIOR time A0 x y z qx qy qz qw C(21)
    VERTEX_XY:PRIOR time L0 x y C(3)                     a prior on a landmark
    VERTEX_XYZ:PRIOR time L0 x y z C(6)
    EDGE_SE2 time A0 A1 dx dy dtheta C(6)                relative pose of A1 in the frame of A0
    EDGE_SE3:QUAT time A0 A1 dx dy dz qx qy qz qw C(21)
    EDGE_SE2_XY time A0 L3 x y C(3)                      a landmark's position in a pose's frame
    EDGE_SE3_XYZ time A0 L3 x y z C(6)
    EDGE_RANGE time A7 L0 range variance                 a range and its variance (not sigma)

``C(k)`` is the upper triangle, row by row, of a covariance (pose tangent order x, y, theta;
3-D x, y, z, rx, ry, rz: translation first). Robots are the capital letters other than ``L``;
a pose's name is its robot letter and index. One file holds one dimension.

Every problem of a file is an :class:`~lcgp_gtsam.errors.InputError` whose field names the
file, line and field (``run.pyfg line 7: range``). :func:`write_pyfg` writes every record of a
log back (floats in their shortest exact form), so reading what it wrote gives the same log.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from lcgp_gtsam._input_file import MAX_DATA_BYTES, read_input_text
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.pose_range_log import (
    BEACON_PREFIX,
    PoseRangeLog,
    cov_columns,
    pose_columns,
)

__all__ = ["RECORDS", "parse_pyfg", "pyfg_text", "read_pyfg", "write_pyfg"]

_POSE = {2: "VERTEX_SE2", 3: "VERTEX_SE3:QUAT"}
_LANDMARK = {2: "VERTEX_XY", 3: "VERTEX_XYZ"}
_POSE_PRIOR = {2: "VERTEX_SE2:PRIOR", 3: "VERTEX_SE3:QUAT:PRIOR"}
_LANDMARK_PRIOR = {2: "VERTEX_XY:PRIOR", 3: "VERTEX_XYZ:PRIOR"}
_EDGE = {2: "EDGE_SE2", 3: "EDGE_SE3:QUAT"}
_EDGE_XY = {2: "EDGE_SE2_XY", 3: "EDGE_SE3_XYZ"}
_RANGE = "EDGE_RANGE"
#: Every record type a ``.pyfg`` file may hold.
RECORDS: tuple[str, ...] = (
    *_POSE.values(),
    *_LANDMARK.values(),
    *_POSE_PRIOR.values(),
    *_LANDMARK_PRIOR.values(),
    *_EDGE.values(),
    *_EDGE_XY.values(),
    _RANGE,
)
_DIMENSION = {name: d for table in (_POSE, _LANDMARK, _POSE_PRIOR, _LANDMARK_PRIOR, _EDGE, _EDGE_XY)
              for d, name in table.items()}  # fmt: skip
_POSE_NAME = re.compile(r"^([A-KM-Z])(\d+)$")
_BEACON_NAME = re.compile(rf"^{BEACON_PREFIX}\d+$")
#: Largest allowed distance of a quaternion's norm from 1.
_QUAT_TOLERANCE = 1e-3


class _Reader:
    """Parses the lines of one file into record rows."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.dimension: int | None = None
        self.rows: dict[str, list[list[object]]] = {
            k: []
            for k in (
                "poses",
                "beacons",
                "odometry",
                "ranges",
                "pose_priors",
                "beacon_priors",
                "relative_positions",
            )
        }
        self.pose_names: set[str] = set()
        self.beacon_set: set[str] = set()
        self.row_lines: dict[str, list[int]] = {k: [] for k in self.rows}
        self.line = 0

    def put(self, kind: str, row: list[object]) -> None:
        self.rows[kind].append(row)
        self.row_lines[kind].append(self.line)

    def where(self, field: str) -> str:
        return f"{self.source} line {self.line}: {field}"

    def number(self, text: str, field: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise InputError(self.where(field), f"not a number: {text!r}") from None
        if not math.isfinite(value):
            raise InputError(self.where(field), f"must be finite, got {text!r}")
        return value

    def numbers(self, parts: list[str], names: list[str]) -> list[float]:
        return [self.number(p, n) for p, n in zip(parts, names, strict=True)]

    def pose_name(self, text: str, field: str) -> tuple[str, int]:
        m = _POSE_NAME.match(text)
        if not m:
            raise InputError(
                self.where(field),
                f"not a pose name (a robot letter other than {BEACON_PREFIX} and an index, "
                f"e.g. A12): {text!r}",
            )
        return m.group(1), int(m.group(2))

    def beacon_name(self, text: str, field: str) -> str:
        if not _BEACON_NAME.match(text):
            raise InputError(
                self.where(field), f"not a landmark name ({BEACON_PREFIX} and a number): {text!r}"
            )
        return text

    def covariance(self, parts: list[str], k: int, field: str = "covariance") -> list[float]:
        values = self.numbers(parts, [field] * len(parts))
        mat = np.zeros((k, k))
        rows, cols = np.triu_indices(k)
        mat[rows, cols] = values
        mat[cols, rows] = values
        try:
            np.linalg.cholesky(mat)
        except np.linalg.LinAlgError:
            raise InputError(self.where(field), "is not positive definite") from None
        return values

    def quaternion(self, q: list[float]) -> None:
        norm = math.sqrt(sum(v * v for v in q))
        if abs(norm - 1.0) > _QUAT_TOLERANCE:
            raise InputError(self.where("quaternion"), f"norm {norm:.6g} is not 1")

    def set_dimension(self, kind: str) -> int:
        d = _DIMENSION.get(kind)
        if d is None:
            return self.dimension or 2
        if self.dimension is None:
            self.dimension = d
        elif d != self.dimension:
            raise InputError(
                self.where("record"),
                f"{kind} is a {d}-D record in a {self.dimension}-D file",
            )
        return d

    def expect(self, parts: list[str], count: int) -> None:
        if len(parts) != count:
            raise InputError(
                self.where(parts[0]),
                f"expected {count} fields, got {len(parts)}",
            )

    def read_line(self, text: str) -> None:
        parts = text.split()
        if not parts or parts[0].startswith("#"):
            return
        kind = parts[0]
        handler = self._handlers().get(kind)
        if handler is None:
            raise InputError(
                self.where("record"),
                f"unknown record {kind!r} (known: {', '.join(RECORDS)})",
            )
        handler(kind, parts)

    def _handlers(self) -> dict[str, Callable[[str, list[str]], None]]:
        out: dict[str, Callable[[str, list[str]], None]] = {}
        for table, fn in (
            (_POSE, self.pose),
            (_LANDMARK, self.landmark),
            (_POSE_PRIOR, self.pose_prior),
            (_LANDMARK_PRIOR, self.landmark_prior),
            (_EDGE, self.edge),
            (_EDGE_XY, self.edge_xy),
        ):
            for name in table.values():
                out[name] = fn
        out[_RANGE] = self.range
        return out

    def pose_values(self, parts: list[str], d: int) -> list[float]:
        names = pose_columns(d)
        values = self.numbers(parts, names)
        if d == 3:
            self.quaternion(values[3:])
        return values

    def pose(self, kind: str, parts: list[str]) -> None:
        d = self.set_dimension(kind)
        self.expect(parts, 3 + len(pose_columns(d)))
        time = self.number(parts[1], "time")
        robot, t = self.pose_name(parts[2], "name")
        if parts[2] in self.pose_names:
            raise InputError(self.where("name"), f"a second pose {parts[2]!r}")
        self.pose_names.add(parts[2])
        self.put("poses", [robot, t, time, *self.pose_values(parts[3:], d)])

    def landmark(self, kind: str, parts: list[str]) -> None:
        d = self.set_dimension(kind)
        self.expect(parts, 2 + d)
        name = self.beacon_name(parts[1], "name")
        if name in self.beacon_set:
            raise InputError(self.where("name"), f"a second landmark {name!r}")
        self.beacon_set.add(name)
        self.put("beacons", [name, *self.numbers(parts[2:], ["x", "y", "z"][:d])])

    def pose_prior(self, kind: str, parts: list[str]) -> None:
        d = self.set_dimension(kind)
        n, k = len(pose_columns(d)), len(cov_columns(d))
        self.expect(parts, 3 + n + k)
        time = self.number(parts[1], "time")
        robot, t = self.pose_name(parts[2], "name")
        values = self.pose_values(parts[3 : 3 + n], d)
        cov = self.covariance(parts[3 + n :], 3 if d == 2 else 6)
        self.put("pose_priors", [robot, t, time, *values, *cov])

    def landmark_prior(self, kind: str, parts: list[str]) -> None:
        d = self.set_dimension(kind)
        self.expect(parts, 3 + d + len(cov_columns(d, pose=False)))
        time = self.number(parts[1], "time")
        name = self.beacon_name(parts[2], "name")
        values = self.numbers(parts[3 : 3 + d], ["x", "y", "z"][:d])
        cov = self.covariance(parts[3 + d :], d)
        self.put("beacon_priors", [name, time, *values, *cov])

    def edge(self, kind: str, parts: list[str]) -> None:
        d = self.set_dimension(kind)
        n, k = len(pose_columns(d)), len(cov_columns(d))
        self.expect(parts, 4 + n + k)
        time = self.number(parts[1], "time")
        robot, t = self.pose_name(parts[2], "from")
        robot_to, t_to = self.pose_name(parts[3], "to")
        values = self.pose_values(parts[4 : 4 + n], d)
        cov = self.covariance(parts[4 + n :], 3 if d == 2 else 6)
        self.put("odometry", [robot, t, robot_to, t_to, time, *values, *cov])

    def edge_xy(self, kind: str, parts: list[str]) -> None:
        d = self.set_dimension(kind)
        self.expect(parts, 4 + d + len(cov_columns(d, pose=False)))
        time = self.number(parts[1], "time")
        robot, t = self.pose_name(parts[2], "pose")
        name = self.beacon_name(parts[3], "landmark")
        values = self.numbers(parts[4 : 4 + d], ["x", "y", "z"][:d])
        cov = self.covariance(parts[4 + d :], d)
        self.put("relative_positions", [robot, t, name, time, *values, *cov])

    def end(self, text: str, field: str) -> tuple[str, int]:
        if _BEACON_NAME.match(text):
            return text, -1
        return self.pose_name(text, field)

    def range(self, kind: str, parts: list[str]) -> None:
        self.expect(parts, 6)
        time = self.number(parts[1], "time")
        a, ta = self.end(parts[2], "first")
        b, tb = self.end(parts[3], "second")
        if parts[2] == parts[3]:
            raise InputError(self.where("second"), f"{parts[2]!r} measured against itself")
        z = self.number(parts[4], "range")
        if z < 0:
            raise InputError(self.where("range"), f"must be >= 0, got {parts[4]!r}")
        variance = self.number(parts[5], "variance")
        if variance <= 0:
            raise InputError(self.where("variance"), f"must be positive, got {parts[5]!r}")
        self.put("ranges", [ta, a, b, tb, z, math.sqrt(variance), time])

    def check_references(self) -> None:
        """Every edge, range and prior names a vertex of the file."""
        poses = self.pose_names
        beacons = self.beacon_set

        def pose(robot: object, t: object) -> str:
            return str(robot) if int(t) < 0 else f"{robot}{t}"  # type: ignore[call-overload]

        ends = {
            "odometry": (lambda r: [pose(r[0], r[1]), pose(r[2], r[3])], "to"),
            "ranges": (lambda r: [pose(r[1], r[0]), pose(r[2], r[3])], "second"),
            "pose_priors": (lambda r: [pose(r[0], r[1])], "name"),
            "beacon_priors": (lambda r: [str(r[0])], "name"),
            "relative_positions": (lambda r: [pose(r[0], r[1]), str(r[2])], "landmark"),
        }
        for kind, (names, field) in ends.items():
            for row, line in zip(self.rows[kind], self.row_lines[kind], strict=True):
                for name in names(row):
                    pool = beacons if name.startswith(BEACON_PREFIX) else poses
                    if name not in pool:
                        self.line = line
                        raise InputError(self.where(field), f"names {name!r}, which has no vertex")

    def log(self) -> PoseRangeLog:
        d = self.dimension or 2
        if not self.rows["poses"]:
            raise InputError(self.source, "has no pose vertices")
        self.check_references()
        xyz = ["x", "y", "z"][:d]
        layouts = {
            "poses": ["robot", "t", "time", *pose_columns(d)],
            "beacons": ["robot", *xyz],
            "odometry": ["robot", "t", "robot_to", "t_to", "time", *pose_columns(d, "d")]
            + cov_columns(d),
            "ranges": ["t", "robot_a", "robot_b", "t_b", "range", "sigma", "time"],
            "pose_priors": ["robot", "t", "time", *pose_columns(d), *cov_columns(d)],
            "beacon_priors": ["robot", "time", *xyz, *cov_columns(d, pose=False)],
            "relative_positions": ["robot", "t", "beacon", "time", *xyz]
            + cov_columns(d, pose=False),
        }
        frames = {k: _frame(self.rows[k], cols) for k, cols in layouts.items()}
        return PoseRangeLog(dimension=d, **frames)


def _frame(rows: list[list[object]], columns: list[str]) -> pd.DataFrame:
    frame = pd.DataFrame(rows, columns=columns)
    for c in ("t", "t_to", "t_b"):
        if c in frame.columns:
            frame[c] = frame[c].astype(np.int64)
    for c in columns:
        if c not in ("robot", "robot_to", "robot_a", "robot_b", "beacon", "t", "t_to", "t_b"):
            frame[c] = frame[c].astype(float)
    for c in ("robot", "robot_to", "robot_a", "robot_b", "beacon"):
        if c in frame.columns:
            frame[c] = frame[c].astype(object)
    return frame


def parse_pyfg(text: str, *, source: str = "<pyfg>") -> PoseRangeLog:
    """The records of ``.pyfg`` text as a :class:`PoseRangeLog` (checked; see the module)."""
    reader = _Reader(source)
    for number, line in enumerate(text.splitlines(), start=1):
        reader.line = number
        reader.read_line(line)
    return reader.log()


def read_pyfg(path: str | Path) -> PoseRangeLog:
    """Read a ``.pyfg`` file (errors name the file, line and field)."""
    p = Path(path)
    if not p.exists():
        raise InputError(str(p), "no such .pyfg file")
    if p.is_dir():
        raise InputError(str(p), "is a folder, not a .pyfg file")
    text = read_input_text(p, limit=MAX_DATA_BYTES)
    return parse_pyfg(text, source=str(p))


def _num(value: object) -> str:
    return repr(float(value))  # type: ignore[arg-type]


def _nums(row: dict[str, object], columns: list[str]) -> str:
    return " ".join(_num(row[c]) for c in columns)


def pyfg_text(log: PoseRangeLog) -> str:
    """Every record of ``log`` as ``.pyfg`` text, in PyFactorGraph's order of record kinds
    (poses, landmarks, pose priors, landmark priors, edges, EDGE_XY records, ranges)."""
    d = log.dimension
    if d not in (2, 3):
        raise InputError("dimension", f"must be 2 or 3, got {d!r}")
    xyz = ["x", "y", "z"][:d]
    lines: list[str] = []
    pc, dc, cc, pcc = pose_columns(d), pose_columns(d, "d"), cov_columns(d), cov_columns(d, False)
    for r in log.poses.to_dict("records"):
        lines.append(f"{_POSE[d]} {_num(r['time'])} {r['robot']}{int(r['t'])} {_nums(r, pc)}")
    for r in log.beacons.to_dict("records"):
        lines.append(f"{_LANDMARK[d]} {r['robot']} {_nums(r, xyz)}")
    for r in log.pose_priors.to_dict("records"):
        lines.append(
            f"{_POSE_PRIOR[d]} {_num(r['time'])} {r['robot']}{int(r['t'])} "
            f"{_nums(r, pc)} {_nums(r, cc)}"
        )
    for r in log.beacon_priors.to_dict("records"):
        lines.append(
            f"{_LANDMARK_PRIOR[d]} {_num(r['time'])} {r['robot']} {_nums(r, xyz)} {_nums(r, pcc)}"
        )
    for r in log.odometry.to_dict("records"):
        lines.append(
            f"{_EDGE[d]} {_num(r['time'])} {r['robot']}{int(r['t'])} "
            f"{r['robot_to']}{int(r['t_to'])} {_nums(r, dc)} {_nums(r, cc)}"
        )
    for r in log.relative_positions.to_dict("records"):
        lines.append(
            f"{_EDGE_XY[d]} {_num(r['time'])} {r['robot']}{int(r['t'])} {r['beacon']} "
            f"{_nums(r, xyz)} {_nums(r, pcc)}"
        )
    for r in log.ranges.to_dict("records"):
        a = str(r["robot_a"]) if int(r["t"]) < 0 else f"{r['robot_a']}{int(r['t'])}"
        b = str(r["robot_b"]) if int(r["t_b"]) < 0 else f"{r['robot_b']}{int(r['t_b'])}"
        variance = float(r["sigma"]) ** 2
        lines.append(f"{_RANGE} {_num(r['time'])} {a} {b} {_num(r['range'])} {_num(variance)}")
    return "\n".join(lines) + "\n"


def write_pyfg(log: PoseRangeLog, path: str | Path) -> Path:
    """Write every record of ``log`` to the ``.pyfg`` file ``path`` (atomically)."""
    from lcgp_gtsam._atomic import atomic_write_text

    p = Path(path)
    atomic_write_text(p, pyfg_text(log))
    return p

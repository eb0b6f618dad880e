"""The 3D scene of a run: the chair, its path and the reference path as markers (pure: no rclpy).

What a 3D viewer (Foxglove's 3D panel, RViz) draws, as ``visualization_msgs/MarkerArray`` in
the frame ``odom`` (REP-105; z up, the ground at z = 0):

- ``chair`` id 0: the body, a CUBE of Table 1's length ``l`` by the track width ``L`` less one
  wheel width, :data:`BODY_HEIGHT` tall, its rear at the drive axle less ``R`` (the chair
  drives forward, x of ``base_link``), from ``R / 2`` above the ground;
- ``chair`` ids 1, 2: the right and left driving wheels, CYLINDERs of radius ``R`` and
  :data:`WHEEL_WIDTH`, their axes along the axle at y = -L/2 and +L/2 of ``base_link``
  (right wheel on the right: REP-103's y points left);
- ``path`` id 0: the chair's path, a LINE_STRIP of the axle's centre, a point every
  :data:`PATH_SPACING_S` of simulated time;
- ``reference`` id 0: the reference path, a LINE_STRIP of the pose the reference wheel speeds
  give (:class:`ReferencePose`: v = (v_r + v_l) / 2, ψ' = (v_r - v_l) / L of the wheels' rim
  speeds, from the start pose at the origin).

A path keeps at most :data:`MAX_PATH_POINTS` points: past that, every other point goes and the
spacing doubles (the whole path stays, coarser).

Table 1 gives ``l``, ``L`` and ``R``; the wheel width and the body height are drawing sizes
only.  :func:`~epw_msgs_py.codec.markers.encode_marker_array` writes the CDR bytes (the
nodes publish bytes, as their other topics); :func:`chair_outline` is the same chair seen
from above, for the report's figure.  A view needs :data:`SCENE_HZ` frames a second of
simulated time, not every 1 ms sample (:func:`scene_every`).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field

from epw_msgs_py.codec.markers import (
    CUBE,
    CYLINDER,
    LINE_STRIP,
    Color,
    Marker,
    Points,
    encode_marker_array,
    pack_points,
)
from epw_plant.params import EPWParams

WHEEL_WIDTH = 0.06  # m, drawing size (not in Table 1)
BODY_HEIGHT = 0.35  # m, drawing size (not in Table 1)
PATH_SPACING_S = 0.05  # s of simulated time between two points of a path
MAX_PATH_POINTS = 1000
SCENE_HZ = 30.0  # scene frames per second of simulated time
BODY_COLOR: Color = (0.35, 0.45, 0.6, 0.85)
WHEEL_COLOR: Color = (0.1, 0.1, 0.1, 1.0)
PATH_COLOR: Color = (0.17, 0.42, 0.69, 1.0)
REFERENCE_COLOR: Color = (0.75, 0.34, 0.13, 1.0)
PATH_WIDTH = 0.03  # m, line width of the paths


def scene_every(ts: float) -> int:
    """Samples between two scene frames at sample period ``ts`` (s): about SCENE_HZ."""
    return max(1, round(1.0 / (SCENE_HZ * ts)))


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def _mul(a: tuple[float, float, float, float],
         b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


_WHEEL_AXIS = (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))  # z axis onto y


@dataclass(frozen=True)
class ChairShape:
    """The chair's sizes (m) from Table 1 (``l``, ``L``, ``R``) and the drawing sizes."""

    length: float
    track: float
    radius: float
    wheel_width: float = WHEEL_WIDTH
    body_height: float = BODY_HEIGHT

    @classmethod
    def of(cls, p: EPWParams) -> ChairShape:
        return cls(length=p.l, track=p.L, radius=p.R)

    @property
    def body_width(self) -> float:
        return max(self.track - self.wheel_width, self.wheel_width)

    @property
    def body_centre(self) -> tuple[float, float, float]:
        """The body's centre in base_link (x ahead of the axle, z above the ground)."""
        return (0.5 * self.length - self.radius, 0.0,
                0.5 * self.radius + 0.5 * self.body_height)

    def wheel_centres(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Right and left wheel centres in base_link."""
        h = 0.5 * self.track
        return (0.0, -h, self.radius), (0.0, h, self.radius)


def _to_odom(x: float, y: float, yaw: float,
             p: tuple[float, float, float]) -> tuple[float, float, float]:
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (x + cy * p[0] - sy * p[1], y + sy * p[0] + cy * p[1], p[2])


def chair_markers(shape: ChairShape, x: float, y: float, yaw: float) -> list[Marker]:
    """Body and both wheels at the pose (x, y, yaw) of base_link in odom."""
    q = _yaw_quat(yaw)
    out = [Marker("chair", 0, CUBE, _to_odom(x, y, yaw, shape.body_centre), q,
                  (shape.length, shape.body_width, shape.body_height), BODY_COLOR)]
    d = 2.0 * shape.radius
    for i, centre in enumerate(shape.wheel_centres(), start=1):
        out.append(Marker("chair", i, CYLINDER, _to_odom(x, y, yaw, centre), _mul(q, _WHEEL_AXIS),
                          (d, d, shape.wheel_width), WHEEL_COLOR))
    return out


def path_marker(ns: str, points: Points, color: Color) -> Marker:
    return Marker(ns, 0, LINE_STRIP, scale=(PATH_WIDTH, 0.0, 0.0), color=color, points=points)


def chair_outline(shape: ChairShape, x: float, y: float,
                  yaw: float) -> list[list[tuple[float, float]]]:
    """The chair from above in odom: the body's and both wheels' rectangles (closed)."""
    def rect(cx: float, cy: float, ln: float, w: float) -> list[tuple[float, float]]:
        corners = [(cx + a * ln / 2, cy + b * w / 2) for a, b in
                   ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))]
        return [_to_odom(x, y, yaw, (px, py, 0.0))[:2] for px, py in corners]
    bx, by, _ = shape.body_centre
    out = [rect(bx, by, shape.length, shape.body_width)]
    for cx, cy, _ in shape.wheel_centres():
        out.append(rect(cx, cy, 2.0 * shape.radius, shape.wheel_width))
    return out


@dataclass
class PathTrace:
    """The points of a path, one every ``spacing`` s of simulated time (and always the
    newest, so the line ends at the chair), kept packed as the marker sends them."""

    spacing: float = PATH_SPACING_S
    limit: int = MAX_PATH_POINTS
    _packed: bytearray = field(default_factory=bytearray)
    _last_t: float = -math.inf

    def add(self, t: float, x: float, y: float) -> bytes:
        """Add the pose at time ``t`` (s); the path with the newest point last, packed
        (:func:`~epw_msgs_py.codec.markers.pack_points`)."""
        point = _POINT.pack(x, y, 0.0)
        if t - self._last_t >= self.spacing - 1e-9:
            if len(self._packed) >= self.limit * _POINT.size:
                pts = list(_POINT.iter_unpack(self._packed))[::2]
                self._packed = bytearray(pack_points(pts))
                self.spacing *= 2.0
            self._packed += point
            self._last_t = t
            return bytes(self._packed)
        return bytes(self._packed) + point


_POINT = struct.Struct("<3d")


@dataclass
class ReferencePose:
    """The pose the reference wheel speeds drive: the differential-drive kinematics of track
    ``L`` (m) over one sample period ``ts`` (s), an arc per sample (exact for speeds held
    over the sample)."""

    L: float
    ts: float
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def step(self, v_r: float, v_l: float) -> tuple[float, float, float]:
        """Advance one sample with the wheels' rim speeds (m/s); the new pose."""
        v = 0.5 * (v_r + v_l)
        dyaw = (v_r - v_l) / self.L * self.ts
        mid = self.yaw + 0.5 * dyaw
        chord = v * self.ts * (math.sin(0.5 * dyaw) / (0.5 * dyaw) if abs(dyaw) > 1e-12 else 1.0)
        self.x += chord * math.cos(mid)
        self.y += chord * math.sin(mid)
        self.yaw += dyaw
        return self.x, self.y, self.yaw


# --- what the nodes hold ------------------------------------------------------------------
class ChairScene:
    """The plant's scene: every :func:`scene_every` samples the chair at its pose and its
    path so far, as MarkerArray bytes (``payload``), from Table 1's sizes ``params``."""

    def __init__(self, params: EPWParams, ts: float, frame: str) -> None:
        self.shape = ChairShape.of(params)
        self.every = scene_every(ts)
        self.ts = ts
        self.frame = frame
        self.trace = PathTrace()

    def due(self, k: int) -> bool:
        return k % self.every == 0

    def payload(self, k: int, stamp_ns: int, pose: Sequence[float]) -> bytes:
        x, y, yaw = pose[0], pose[1], pose[2]
        path = self.trace.add(k * self.ts, x, y)
        markers = [*chair_markers(self.shape, x, y, yaw),
                   path_marker("path", path, PATH_COLOR)]
        return encode_marker_array(markers, stamp_ns, self.frame)


class ReferenceScene:
    """The reference node's scene: :meth:`step` takes each sample's reference rim speeds
    (m/s), in order, and every :func:`scene_every` samples gives the reference path so far
    as MarkerArray bytes (None between)."""

    def __init__(self, track: float, ts: float, frame: str) -> None:
        self.pose = ReferencePose(track, ts)
        self.every = scene_every(ts)
        self.ts = ts
        self.frame = frame
        self.trace = PathTrace()

    def step(self, j: int, stamp_ns: int, v_r: float, v_l: float) -> bytes | None:
        pose = self.pose
        out = None
        if j % self.every == 0:
            path = self.trace.add(j * self.ts, pose.x, pose.y)
            out = encode_marker_array([path_marker("reference", path, REFERENCE_COLOR)],
                                      stamp_ns, self.frame)
        pose.step(v_r, v_l)
        return out

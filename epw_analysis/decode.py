"""Per topic, the fast decoder of a serialized message into columns of a joined sample.

The stamped topics' handlers return ``(stamp_ns, first column, values)``; the headerless ones
(a Float64 grade) and the steering input (its stamp is a front-end's clock) only their raw
decoder, whose value is held.  Decoding
errors are one of :data:`DECODE_ERRORS`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from epw_analysis.topics import (
    DCMD,
    GRADE_C,
    ID_L,
    ID_R,
    JS,
    OM_R,
    OX,
    POS_R,
    RP_R,
    V3S,
    VD_L,
    VD_R,
)
from epw_msgs_py import codec
from epw_msgs_py import contract as c

DECODE_ERRORS = (codec.CdrError, IndexError, ValueError)
"""What a handler raises on bytes it cannot decode."""


class _Order:
    """(right, left) indices of a JointState/JointTrajectory by joint names, cached."""

    def __init__(self, joints: tuple[str, str]) -> None:
        self.joints = joints
        self.names: tuple[str, ...] | None = None
        self.idx = (0, 1)

    def __call__(self, names: tuple[str, ...]) -> tuple[int, int]:
        if names is self.names or names == self.names:
            return self.idx
        try:
            idx = (names.index(self.joints[0]), names.index(self.joints[1]))
        except ValueError:
            raise codec.CdrError(
                f"joint names {list(names)}: expected {list(self.joints)}"
            ) from None
        self.names, self.idx = names, idx
        return idx


Handler = Callable[[bytes], tuple[int, int, Sequence[float]]]
"""Decodes one message to ``(stamp_ns, first column, values)``."""


def handlers(types: dict[str, str]) -> dict[str, tuple[Handler | None, Callable[..., Any]]]:
    """Per usable project topic of ``types`` (topic -> type name): (stamped handler or None,
    raw decoder)."""
    out: dict[str, tuple[Handler | None, Callable[..., Any]]] = {}

    def v3(col: int, n: int) -> Handler:
        def h(b: bytes) -> tuple[int, int, Sequence[float]]:
            t, x, y, z = codec.read_vector3_stamped(b)
            return t, col, (x, y, z)[:n]
        return h

    for topic, typ in types.items():
        if topic == c.WHEEL_STATES:
            dec_ws = codec.JointStateDecoder()
            order_ws = _Order(c.WHEEL_JOINTS)

            def h_ws(b: bytes, dec=dec_ws, order=order_ws) -> tuple[int, int, Sequence[float]]:
                t, names, p, v, _e = dec(b)
                i, j = order(names)
                return t, POS_R, (p[i], p[j], v[i], v[j])
            out[topic] = (h_ws, dec_ws)
        elif topic == c.MOTOR_STATES:
            dec_ms = codec.JointStateDecoder()
            order_ms = _Order(c.MOTOR_JOINTS)

            def h_ms(b: bytes, dec=dec_ms, order=order_ms) -> tuple[int, int, Sequence[float]]:
                t, names, _p, v, e = dec(b)
                i, j = order(names)
                return t, OM_R, (v[i], v[j], e[i], e[j])
            out[topic] = (h_ms, dec_ms)
        elif topic == c.WHEEL_REFERENCE:
            dec_ref = codec.JointTrajectoryDecoder()
            order_ref = _Order(c.WHEEL_JOINTS)

            def h_ref(b: bytes, dec=dec_ref, order=order_ref) -> tuple[int, int, Sequence[float]]:
                t, names, pts = dec(b)
                i, j = order(names)
                p, v, a = pts[0][0], pts[0][1], pts[0][2]
                return t, RP_R, (p[i], p[j], v[i], v[j], a[i], a[j])
            out[topic] = (h_ref, dec_ref)
        elif topic == c.RIGHT_MOTOR_VOLTAGE:
            out[topic] = (v3(VD_R, 3), codec.read_vector3_stamped)
        elif topic == c.LEFT_MOTOR_VOLTAGE:
            out[topic] = (v3(VD_L, 3), codec.read_vector3_stamped)
        elif topic == c.RIGHT_MOTOR_CURRENT:
            out[topic] = (v3(ID_R, 2), codec.read_vector3_stamped)
        elif topic == c.LEFT_MOTOR_CURRENT:
            out[topic] = (v3(ID_L, 2), codec.read_vector3_stamped)
        elif topic == c.STEERING_STATE:
            out[topic] = (v3(DCMD, 3), codec.read_vector3_stamped)
        elif topic == c.GRADE:
            if typ == V3S:
                out[topic] = (v3(GRADE_C, 1), codec.read_vector3_stamped)
            else:
                out[topic] = (None, codec.read_float64)
        elif topic == c.STEERING_ANGLE:  # held by log time (its stamp: a sender's clock)
            if typ == JS:
                dec_steer = codec.JointStateDecoder()

                def r_steer(b: bytes, dec: Any = dec_steer) -> float:
                    _t, names, p, _v, _e = dec(b)
                    if names != (c.STEERING_JOINT,) or len(p) != 1:
                        raise codec.CdrError(f"steering: names {list(names)}, {len(p)} "
                                             f"positions: expected [{c.STEERING_JOINT!r}], 1")
                    return p[0]
                out[topic] = (None, r_steer)
            else:  # (std_msgs/Float64: the angle alone)
                out[topic] = (None, codec.read_float64)
        elif topic == c.ODOM:
            def h_odom(b: bytes) -> tuple[int, int, Sequence[float]]:
                t, x, y, yaw, _v, _w = codec.read_odometry(b)
                return t, OX, (x, y, yaw)
            out[topic] = (h_odom, codec.read_odometry)
    return out


"""Deterministic sample data on every contract topic, for tests of bag consumers."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from epw_bag.writer import Rosbag2Writer
from epw_msgs_py import codec, contract, convert

Sample = dict[str, tuple[Any, ...]]


def rosbag2_fixtures() -> Path:
    """The small bags rosbag2 itself wrote: ``$EPW_SHARED_DIR/fixtures/rosbag2``, by default
    ``shared/`` beside the checkout (``../shared``)."""
    shared = os.environ.get("EPW_SHARED_DIR")
    base = Path(shared) if shared else Path(__file__).resolve().parents[2] / "shared"
    return base / "fixtures" / "rosbag2"


ROSBAG2_FIXTURES = rosbag2_fixtures()


def sample_values(step: int, dt_ns: int = 1_000_000) -> Sample:
    """Plain values of every contract topic at sample ``step`` (period ``dt_ns``); each value
    is the argument tuple of the topic's encoder in :mod:`epw_msgs_py.convert`."""
    t = step * dt_ns
    s = step * dt_ns * 1e-9
    w = 2.0 + math.sin(s)
    return {
        contract.CLOCK: (t,),
        contract.WHEEL_STATES: (t, (w * s, 0.9 * w * s), (w, 0.9 * w), (1.5 + s, -1.25 - s)),
        contract.MOTOR_STATES: (t, (10 * w * s, 9 * w * s), (10 * w, 9 * w), (0.15, -0.125)),
        contract.RIGHT_MOTOR_CURRENT: (t, 0.01 * step, 3.0 + s, 0.0),
        contract.LEFT_MOTOR_CURRENT: (t, -0.01 * step, 2.5 - s, 0.0),
        contract.RIGHT_MOTOR_VOLTAGE: (t, 1.0 + s, 20.0 - s, math.hypot(1.0 + s, 20.0 - s)),
        contract.LEFT_MOTOR_VOLTAGE: (t, 1.5 - s, 19.0 + s, math.hypot(1.5 - s, 19.0 + s)),
        contract.DRIVE_STATE: (
            t, contract.STATE_JOINTS, (w * s, 0.9 * w * s, 0.01 * step, -0.01 * step),
            (w, 0.9 * w, 3.0 + s, 2.5 - s), (1.5 + s, -1.25 - s, 0.15, -0.125),
            contract.PROTOCOL),
        contract.DRIVE_COMMAND: (t, contract.MOTOR_JOINTS, (1.0 + 2 * s, 1.5 - 2 * s),
                                 (20.5, 19.5), (0.0, 0.0), contract.PROTOCOL),
        contract.WHEEL_REFERENCE: (
            t, dt_ns, (s, 0.8 * s), (1.0, 0.8), (0.1, 0.08),
            (s + 1e-3, 0.8 * s + 8e-4), (1.0001, 0.8001), (0.1, 0.08),
        ),
        contract.STEERING_ANGLE: (t, 0.05 * math.sin(s)),
        contract.STEERING_STATE: (t, 0.05 * math.sin(s), 0.04 * math.sin(s), 0.05 * math.cos(s)),
        contract.ODOM: (t, 1.2 * s, 0.1 * s * s, 0.2 * s, 1.2, 0.2),
        contract.CMD_VEL: (t, 1.2, 0.2),
        contract.SLIDING_SURFACE: (t, 0.5 - s, -0.25 + s, 0.0),
        contract.GRADE: (t, 0.1 if step % 2 else 0.0, 0.0997 if step % 2 else 0.0, 0.0),
    }


ENCODERS = {
    contract.CLOCK: convert.clock,
    contract.WHEEL_STATES: convert.wheel_states,
    contract.MOTOR_STATES: convert.motor_states,
    contract.RIGHT_MOTOR_CURRENT: convert.vector3_stamped,
    contract.LEFT_MOTOR_CURRENT: convert.vector3_stamped,
    contract.RIGHT_MOTOR_VOLTAGE: convert.vector3_stamped,
    contract.LEFT_MOTOR_VOLTAGE: convert.vector3_stamped,
    contract.DRIVE_STATE: convert.joint_state,
    contract.DRIVE_COMMAND: convert.joint_state,
    contract.WHEEL_REFERENCE: convert.wheel_reference,
    contract.STEERING_ANGLE: convert.steering,
    contract.STEERING_STATE: convert.vector3_stamped,
    contract.ODOM: convert.odometry,
    contract.CMD_VEL: convert.twist_stamped,
    contract.SLIDING_SURFACE: convert.vector3_stamped,
    contract.GRADE: convert.vector3_stamped,
}
"""Contract topic -> encoder taking the tuple of :func:`sample_values`."""


def write_sample_bag(
    bag_dir: str | os.PathLike[str], steps: int = 100, dt_ns: int = 1_000_000,
    **writer_kwargs: Any,
) -> list[tuple[str, int, tuple[Any, ...]]]:
    """Write ``steps`` samples of every contract topic (log time = sample time) into a new
    bag; returns ``[(topic, log_time_ns, values), ...]`` in write order."""
    written: list[tuple[str, int, tuple[Any, ...]]] = []
    with Rosbag2Writer(bag_dir, **writer_kwargs) as bag:
        bag.add_contract_topics()
        for step in range(steps):
            t = step * dt_ns
            for topic, values in sample_values(step, dt_ns).items():
                bag.write(topic, codec.serialize(ENCODERS[topic](*values)), t)
                written.append((topic, t, values))
    return written


def rosbags_copy(
    src: str | os.PathLike[str], out: str | os.PathLike[str], *, storage: str = "sqlite3",
    compression: str = "", version: int = 9,
) -> Path:
    """Copy the bag ``src`` with rosbags' writer (an independent one) into the new bag
    ``out``: ``storage`` 'sqlite3' or 'mcap', ``compression`` '', 'file' or 'message' (zstd),
    metadata ``version`` 8 or 9.  Every message keeps its topic, log time, bytes and order;
    topics keep type, QoS, type hash and stored definition."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.rosbag2.metadata import parse_qos

    from epw_bag.opener import open_bag

    dst = Path(out)
    w = Writer(dst, version=version, storage_plugin=StoragePlugin[storage.upper()])
    if compression:
        w.set_compression(CompressionMode[compression.upper()], CompressionFormat.ZSTD)
    with open_bag(src) as bag, w:
        defs = bag.definitions()
        conns = {}
        for name, t in bag.topics.items():
            conns[name] = w.add_connection(
                name, t.type, msgdef=defs.get(t.type, ("", ""))[1],
                rihs01=t.type_description_hash or "RIHS01_" + "0" * 64,
                serialization_format=t.serialization_format,
                offered_qos_profiles=parse_qos([dict(q) for q in t.offered_qos_profiles]),
            )
        for topic, lt, data in bag.messages():
            w.write(conns[topic], lt, data)
    return dst

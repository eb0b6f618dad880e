"""The one CDR codec: the contract's messages as bytes, and the exact length of any message.

Classic (XCDR1) CDR as ROS 2 writes it: a 4-byte encapsulation header (``00 01`` little
endian, ``00 00`` big endian), then the payload; every primitive is aligned to its own size
*relative to the payload start* (byte 4); a string is a uint32 length (with the NUL) and its
bytes; a sequence is a uint32 count and its elements; fixed arrays have no count; nested
structs add no alignment of their own.  One :class:`~.cdr.Layout` (a message shape as one
:class:`struct.Struct`, :mod:`.cdr`) serves

- the **encoders** (:mod:`.encode`) the nodes and ``epw-simulate`` publish with (``clock``,
  ``plant_payloads`` ...): ~1 µs against 10-60 µs for rclpy's message objects, and zero padding
  where rclpy leaves it uninitialized, so lockstep runs give bit-identical bags; the content is
  the tests' ``step_msgs`` (``tests/test_nodes_wire.py``);
- the **contract decoders** (:mod:`.decode`, ``decode_*``): bytes in the encoders' layout
  are unpacked at once, any other valid CDR goes through rclpy and
  :mod:`epw_msgs_py.convert`; ContractError;
- the analysis' **readers** (:mod:`.read`, ``read_*``, the ``*Decoder`` classes): any frame,
  names, array lengths and byte order, a topic's layout learned from its first message;
  CdrError.

rclpy's ``serialize_message`` returns a buffer of the *estimated* size (it counts alignment for
empty sequences of 8-byte values): :func:`serialize` cuts the bytes after the message, which
strict readers (rosbags) reject; :func:`message_end` finds where a message ends (both in
:mod:`.length`).
"""

from __future__ import annotations

from epw_msgs_py.codec.cdr import (
    ENCAPSULATION,
    NS,
    CdrError,
    Layout,
    Pair,
    Point,
    Ref,
    stamp_ns,
    stamp_parts,
)
from epw_msgs_py.codec.decode import (
    decode_clock,
    decode_drive_command,
    decode_drive_state,
    decode_float64,
    decode_progress,
    decode_steering,
    decode_twist_stamped,
    decode_vector3_stamped,
    decode_wheel_reference,
    decode_wheel_states,
)
from epw_msgs_py.codec.encode import (
    COMMAND_PAYLOAD_TOPICS,
    PLANT_PAYLOAD_TOPICS,
    REFERENCE_PAYLOAD_TOPICS,
    VOLTAGE_PAYLOAD_TOPICS,
    clock,
    cmd_vel,
    command_payloads,
    diagnostic_array,
    drive_command,
    drive_state,
    drive_state_payload,
    float64,
    plant_payloads,
    plant_rest_payloads,
    plant_stats,
    progress,
    reference_payloads,
    steering,
    twist_stamped,
    vector3_stamped,
    voltage_payloads,
)
from epw_msgs_py.codec.length import (
    Ops,
    fixed_length,
    message_end,
    serialize,
)
from epw_msgs_py.codec.read import (
    JointStateDecoder,
    JointTrajectoryDecoder,
    read_float64,
    read_odometry,
    read_vector3_stamped,
)

__all__ = [
    "COMMAND_PAYLOAD_TOPICS",
    "CdrError",
    "ENCAPSULATION",
    "JointStateDecoder",
    "JointTrajectoryDecoder",
    "Layout",
    "NS",
    "Ops",
    "PLANT_PAYLOAD_TOPICS",
    "Pair",
    "Point",
    "REFERENCE_PAYLOAD_TOPICS",
    "Ref",
    "VOLTAGE_PAYLOAD_TOPICS",
    "clock",
    "cmd_vel",
    "command_payloads",
    "decode_clock",
    "decode_drive_command",
    "decode_drive_state",
    "decode_float64",
    "decode_progress",
    "decode_steering",
    "decode_twist_stamped",
    "decode_vector3_stamped",
    "decode_wheel_reference",
    "decode_wheel_states",
    "diagnostic_array",
    "drive_command",
    "drive_state",
    "drive_state_payload",
    "fixed_length",
    "float64",
    "message_end",
    "plant_payloads",
    "plant_rest_payloads",
    "plant_stats",
    "progress",
    "read_float64",
    "read_odometry",
    "read_vector3_stamped",
    "reference_payloads",
    "serialize",
    "steering",
    "stamp_ns",
    "stamp_parts",
    "twist_stamped",
    "vector3_stamped",
    "voltage_payloads",
]

#!/usr/bin/env python3
"""An outside controller for the epw-sil SIL: a cascaded PI per wheel, plain rclpy.

    scripts/run_sil.sh --controller-cmd "python examples/pi_controller.py" --commander pi_controller

For each sample t_k it waits for the four inputs stamped t_k (``/epw/wheel_states``, both
``/epw/<side>_motor/current``, ``/epw/wheel_reference``) and publishes both
``/epw/<side>_motor/cmd_voltage`` stamped t_k.  Per wheel: position P plus the reference speed
-> speed PI -> i_q reference (i_d reference 0) -> current PIs -> v_q, v_d.  Topics, types and
QoS are the contract's (``epw_msgs_py/contract.py``); README, "Bring your own controller".
"""

import hashlib
import os
import struct

import rclpy
from geometry_msgs.msg import Vector3Stamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
SIDES = ("right", "left")  # the joint order of wheel_states and wheel_reference
KP_POS = 25.0  # 1/s: speed reference per rad of position error
KP_W, KI_W = 12.0, 400.0  # A/(rad/s), A/rad: speed loop
KP_I, KI_I = 4.0, 1500.0  # V/A, V/(A s): current loops
I_MAX, V_MAX = 10.0, 140.0  # A, V: below the drive's limits (the inverter clamps at 150 V)


def tag(key: bytes, side: int, stamp_ns: int, v_d: float, v_q: float) -> float:
    """The plant's check on a command (epw_msgs_py.auth): keyed BLAKE2b, 6 bytes, of
    (side: 0 right / 1 left, stamp in ns, v_d, v_q) as an integer in a float; 0 without a key."""
    if not key:
        return 0.0
    data = struct.pack("<Bqdd", side, stamp_ns, v_d, v_q)
    return float(int.from_bytes(hashlib.blake2b(data, key=key, digest_size=6).digest(), "little"))


class PI:
    """u = kp e + ki ∫e dt, clamped to ±limit; the integral holds while clamped (anti-windup)."""

    def __init__(self, kp: float, ki: float) -> None:
        self.kp, self.ki, self.integral = kp, ki, 0.0

    def __call__(self, e: float, dt: float, limit: float) -> float:
        u = self.kp * e + self.integral + self.ki * e * dt
        if abs(u) < limit:
            self.integral += self.ki * e * dt
        return max(-limit, min(limit, u))


class WheelLoop:
    """The cascade of one wheel: (reference, measurement) -> (v_d, v_q) in V."""

    def __init__(self) -> None:
        self.speed, self.i_d, self.i_q = PI(KP_W, KI_W), PI(KP_I, KI_I), PI(KP_I, KI_I)

    def __call__(self, pos_ref: float, vel_ref: float, pos: float, vel: float, i_d: float,
                 i_q: float, dt: float) -> tuple[float, float]:
        iq_ref = self.speed(vel_ref + KP_POS * (pos_ref - pos) - vel, dt, I_MAX)
        return self.i_d(-i_d, dt, V_MAX), self.i_q(iq_ref - i_q, dt, V_MAX)


class PiController(Node):
    def __init__(self) -> None:
        super().__init__("pi_controller")
        self.key = bytes.fromhex(os.environ.get("EPW_COMMAND_KEY", ""))
        self.loops = [WheelLoop(), WheelLoop()]
        self.pending: dict[int, list] = {}  # stamp (ns) -> [wheel_states, i right, i left, ref]
        self.newest = -1  # newest wheel_states stamp seen (ns)
        inputs = [(JointState, "/epw/wheel_states"), (JointTrajectory, "/epw/wheel_reference")]
        inputs[1:1] = [(Vector3Stamped, f"/epw/{s}_motor/current") for s in SIDES]
        for i, (kind, topic) in enumerate(inputs):  # subscribe before publishing (handshake)
            self.create_subscription(kind, topic, lambda m, i=i: self.on_input(i, m), QOS)
        self.pubs = [self.create_publisher(Vector3Stamped, f"/epw/{s}_motor/cmd_voltage", QOS)
                     for s in SIDES]

    def on_input(self, i: int, msg) -> None:
        t = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        if i == 0:
            self.newest = max(self.newest, t)
        slot = self.pending.setdefault(t, [None] * 4)
        slot[i] = msg
        if None in slot:
            return
        for s in [s for s in self.pending if s <= t]:  # this sample and any left incomplete
            del self.pending[s]
        if t < self.newest:
            return  # behind a real-time plant: it would drop this command as late
        ws, ref = slot[0], slot[3]
        p0, dt = ref.points[0], ref.points[1].time_from_start  # point 1 is one period ahead
        dt = dt.sec + dt.nanosec * 1e-9
        for side, (loop, cur) in enumerate(zip(self.loops, slot[1:3])):
            v_d, v_q = loop(p0.positions[side], p0.velocities[side], ws.position[side],
                            ws.velocity[side], cur.vector.x, cur.vector.y, dt)
            cmd = Vector3Stamped()
            cmd.header.stamp, cmd.header.frame_id = ws.header.stamp, f"{SIDES[side]}_motor"
            cmd.vector.x, cmd.vector.y, cmd.vector.z = v_d, v_q, tag(self.key, side, t, v_d, v_q)
            self.pubs[side].publish(cmd)


def main() -> None:
    rclpy.init()
    try:
        rclpy.spin(PiController())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # the launcher's SIGINT at the end of the run
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""An outside controller for the epw-sil SIL: a cascaded PI per wheel, plain rclpy.

    scripts/run_sil.sh --controller-cmd "python examples/pi_controller.py" --commander pi_controller

The drive protocol ``epw_drive/3``: for each sample t_k it waits for the two inputs stamped
t_k, ``/epw/drive/state`` (wheel angles and speeds, both motors' i_d and i_q) and
``/epw/wheel_reference``, each verified under the run's key when it has one (``verified``: a
forged input is dropped), and publishes one ``/epw/drive/cmd_voltage`` stamped t_k (both
motors' v_d, v_q and tags).  Per wheel: position P plus the reference speed -> speed PI ->
i_q reference (i_d reference 0) -> current PIs -> v_q, v_d.  Topics, types and QoS are the
contract's (``epw_msgs_py/contract.py``); docs/protocol.md.
"""

import hashlib
import os
import struct

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
PROTOCOL = "epw_drive/3"  # header.frame_id of the state and the command
MOTORS = ("right_motor", "left_motor")  # the command's joint names
# /epw/drive/state: names right_wheel, left_wheel, right_motor_current, left_motor_current;
# position = (alpha_r, alpha_l, i_d_r, i_d_l), velocity = (w_r, w_l, i_q_r, i_q_l),
# effort = (torque_r, torque_l, the plant's tag, 0)
KP_POS = 25.0  # 1/s: speed reference per rad of position error
KP_W, KI_W = 12.0, 400.0  # A/(rad/s), A/rad: speed loop
KP_I, KI_I = 4.0, 1500.0  # V/A, V/(A s): current loops
I_MAX, V_MAX = 10.0, 140.0  # A, V: below the drive's limits (the inverter clamps at 150 V)


def mac(key: bytes, data: bytes) -> float:
    """The run's tag (epw_msgs_py.auth): keyed BLAKE2b, 6 bytes, as an integer in a float."""
    return float(int.from_bytes(hashlib.blake2b(data, key=key, digest_size=6).digest(), "little"))


def tag(key: bytes, side: int, stamp_ns: int, v_d: float, v_q: float) -> float:
    """The plant's check on a command: (side: 0 right / 1 left, stamp in ns, v_d, v_q);
    0 without a key."""
    return mac(key, struct.pack("<Bqdd", side, stamp_ns, v_d, v_q)) if key else 0.0


def verified(key: bytes, i: int, t: int, msg) -> bool:
    """Input ``i`` (0 the state, 1 the reference) stamped ``t`` carries its sender's tag (no
    key: every input passes)."""
    if not key:
        return True
    if i == 0:  # domain 2: the stamp, then the 10 values before the tag
        data = struct.pack("<Bq10d", 2, t, *msg.position, *msg.velocity, *msg.effort[:2])
        return msg.effort[2] == mac(key, data)
    p0, p1 = msg.points  # domain 3: the stamp, the period, the 12 values of both points
    dt = p1.time_from_start.sec * 10**9 + p1.time_from_start.nanosec
    data = struct.pack("<Bqq12d", 3, t, dt, *p0.positions, *p0.velocities, *p0.accelerations,
                       *p1.positions, *p1.velocities, *p1.accelerations)
    return len(p0.effort) == 1 and p0.effort[0] == mac(key, data)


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
        self.pending: dict[int, list] = {}  # stamp (ns) -> [state, reference]
        self.newest = -1  # newest state stamp seen (ns)
        self.forged = 0  # inputs dropped: their tags did not verify
        inputs = [(JointState, "/epw/drive/state"), (JointTrajectory, "/epw/wheel_reference")]
        for i, (kind, topic) in enumerate(inputs):  # subscribe before publishing (handshake)
            self.create_subscription(kind, topic, lambda m, i=i: self.on_input(i, m), QOS)
        self.pub = self.create_publisher(JointState, "/epw/drive/cmd_voltage", QOS)

    def on_input(self, i: int, msg) -> None:
        t = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        if not verified(self.key, i, t, msg):
            self.forged += 1
            self.get_logger().warning(f"input {i} stamped {t} ns: tag does not verify, "
                                      f"dropped ({self.forged} so far)", throttle_duration_sec=1.0)
            return
        if i == 0:
            if msg.header.frame_id != PROTOCOL:
                self.get_logger().error(f"state of protocol {msg.header.frame_id!r}, this "
                                        f"controller speaks {PROTOCOL!r}: ignored")
                return
            self.newest = max(self.newest, t)
        slot = self.pending.setdefault(t, [None] * 2)
        slot[i] = msg
        if None in slot:
            return
        for s in [s for s in self.pending if s <= t]:  # this sample and any left incomplete
            del self.pending[s]
        if t < self.newest:
            return  # behind a real-time plant: it would drop this command as late
        st, ref = slot
        p0, dt = ref.points[0], ref.points[1].time_from_start  # point 1 is one period ahead
        dt = dt.sec + dt.nanosec * 1e-9
        cmd = JointState()
        cmd.header.stamp, cmd.header.frame_id, cmd.name = st.header.stamp, PROTOCOL, list(MOTORS)
        pos, vel = st.position, st.velocity  # (wheels 0, 1; currents 2, 3)
        for side, loop in enumerate(self.loops):
            v_d, v_q = loop(p0.positions[side], p0.velocities[side], pos[side], vel[side],
                            pos[2 + side], vel[2 + side], dt)
            cmd.position.append(v_d)
            cmd.velocity.append(v_q)
            cmd.effort.append(tag(self.key, side, t, v_d, v_q))
        self.pub.publish(cmd)


def main() -> None:
    rclpy.init()
    try:
        # rclpy's events executor: a callback costs a few µs of dispatch, against about
        # 100 µs for the default executor: in real time at 1 kHz that is the margin.  Its
        # spin() busy-waits in rclpy 7.1 (a whole core): spin_once with a timeout does not
        executor = EventsExecutor()
        executor.add_node(PiController())
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # the launcher's SIGINT at the end of the run
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()

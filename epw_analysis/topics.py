"""The topics the analysis reads, the columns of one joined sample, and the plotted series.

A *sample* is every message of one header stamp, joined into one row of :data:`NCOL` columns
(wheel states, reference, voltages, currents, motor states, grade, steering state, odometry,
and the held steering input).
"""

from __future__ import annotations

from epw_msgs_py import contract as c

V3S = "geometry_msgs/msg/Vector3Stamped"
F64 = "std_msgs/msg/Float64"
JS = "sensor_msgs/msg/JointState"
JT = "trajectory_msgs/msg/JointTrajectory"
ODO = "nav_msgs/msg/Odometry"

# topic -> (accepted types, what the analysis takes from it)
PROJECT_TOPICS: dict[str, tuple[tuple[str, ...], str]] = {
    c.WHEEL_STATES: ((JS,), "wheel angles and rates (positions, velocities, errors)"),
    c.WHEEL_REFERENCE: ((JT,), "wheel reference (errors, Fig. 5)"),
    c.RIGHT_MOTOR_VOLTAGE: ((V3S,), "right applied Vd, Vq, |V| (energy, chattering)"),
    c.LEFT_MOTOR_VOLTAGE: ((V3S,), "left applied Vd, Vq, |V| (energy, chattering)"),
    c.RIGHT_MOTOR_CURRENT: ((V3S,), "right Id, Iq"),
    c.LEFT_MOTOR_CURRENT: ((V3S,), "left Id, Iq"),
    c.MOTOR_STATES: ((JS,), "Omega and Cem (mechanical output)"),
    c.GRADE: ((V3S, F64), "road grade (slope shading, gravity work)"),
    c.STEERING_STATE: ((V3S,), "shaped steering angle (steering shading)"),
    c.STEERING_ANGLE: ((JS, F64), "steering input (shading when there is no steering state)"),
    c.ODOM: ((ODO,), "path in the plane"),
}

# columns of one joined sample
(POS_R, POS_L, VEL_R, VEL_L, RP_R, RP_L, RV_R, RV_L, RA_R, RA_L,
 VD_R, VQ_R, VM_R, VD_L, VQ_L, VM_L, ID_R, IQ_R, ID_L, IQ_L,
 OM_R, OM_L, CEM_R, CEM_L, GRADE_C, DCMD, DELTA, DRATE, OX, OY, OYAW, STEER_IN) = range(32)
NCOL = 32

CORE_TOPICS = frozenset((
    c.WHEEL_STATES, c.WHEEL_REFERENCE, c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE,
    c.RIGHT_MOTOR_CURRENT, c.LEFT_MOTOR_CURRENT, c.MOTOR_STATES,
))
"""Topics (those present) that must all carry a stamp for it to be a sample."""
OPTIONAL_COLUMNS = {c.GRADE: (GRADE_C, GRADE_C + 1), c.STEERING_STATE: (DCMD, DRATE + 1),
                    c.ODOM: (OX, OYAW + 1)}
"""Stamped topics that fill a sample when they carry its stamp (else their last values)."""

# plotted series (mm for errors, % grade, degrees steering; the rest in SI), in the column
# order of the blocks that samples.SamplePass.flush_block feeds to the envelope
SERIES = (
    "S_r", "S_l", "Sref_r", "Sref_l", "v_r", "v_l", "vref_r", "vref_l", "aref_r", "aref_l",
    "e_r", "e_l", "ev_r", "ev_l", "cem_r", "cem_l", "iq_r", "iq_l", "id_r", "id_l",
    "vd_r", "vd_l", "vq_r", "vq_l", "vm_r", "vm_l", "dSref", "grade", "delta",
)
SERIES_INDEX = {name: i for i, name in enumerate(SERIES)}

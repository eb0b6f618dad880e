"""The drive's sensors and delay in the SIL: a short lockstep run with all of them on gives
the offline run's messages bit for bit (one implementation in the plant, used by both)."""

from __future__ import annotations

from test_sil_e2e import assert_bag_is_offline, run_sil

from epw_msgs_py import contract as c
from epw_sim.scenario import load_scenario

SCENARIO = """\
duration: 0.4
grade: {points: [[0.1, 0.0], [0.3, 0.1]]}
sensors: {encoder_lines: 2500, current_noise: 0.01, current_offset_a: 0.02,
          current_offset_c: -0.01, delay_samples: 1, seed: 42}
controller: {delay_compensation: 1, accel_filter_tau: 0.002, model: {R_s: 2.7}}
plant: {params: {M: 230.0}}
"""


def test_sensors_on_the_bag_is_the_offline_run_bit_for_bit(tmp_path):
    scenario = tmp_path / "sensors.yaml"
    scenario.write_text(SCENARIO)
    bag, _ = run_sil(tmp_path, scenario)
    scn = load_scenario(scenario)
    got = assert_bag_is_offline(bag, scn)
    # the sensors were on: the measured currents are not the noiseless d-q currents
    i_q = [m.vector.y for m in got[c.RIGHT_MOTOR_CURRENT]]
    assert len(set(i_q[1:20])) == 19
    # and the controller's input carries the measured currents, the same as the views
    state_i_q = [m.velocity[2] for m in got[c.DRIVE_STATE]]
    assert state_i_q == i_q

"""ifsmc in the SIL: a short lockstep run (integral active against a flux error, on the
typical drive's sensors, wheel observer and compensated delay) gives the offline run's
messages bit for bit."""

from __future__ import annotations

from test_sil_e2e import assert_bag_is_offline, run_sil

from epw_sim.scenario import load_scenario

SCENARIO = """\
duration: 0.5
grade: {points: [[0.1, 0.0], [0.3, 0.1]]}
sensors: {encoder_lines: 2500, current_noise: 0.05, delay_samples: 1, seed: 7}
controller: {kind: ifsmc, delay_compensation: 1, delay_correction: 0.1, observer_bandwidth: 100.0,
             ifsmc_u_max: 12.0, integral_gain: 100.0, ifsmc_id_gain: 10.0}
plant: {params: {phi_f: 0.054}}
"""


def test_ifsmc_on_the_bag_is_the_offline_run_bit_for_bit(tmp_path):
    scenario = tmp_path / "ifsmc.yaml"
    scenario.write_text(SCENARIO)
    bag, _ = run_sil(tmp_path, scenario)
    scn = load_scenario(scenario)
    assert scn.controller.kind == "ifsmc"
    assert_bag_is_offline(bag, scn)

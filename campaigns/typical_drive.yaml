# (d) The envelope of campaigns/envelope.yaml (same seed, same draws) on a typical drive:
# 2,500-line encoder (x4), current sensors with 0.05 A of noise per phase, one sample of
# computation delay, compensated (controller.delay_compensation 1), speeds and accelerations
# from the wheel observer (observer_bandwidth 100 rad/s) instead of the differentiated speed.
# ifsmc with the
# gains the discrete analysis finds stable over the envelope with that delay (docs/ifsmc.md):
# ifsmc_u_max 12 V, integral_gain 100 V/(m/s^2)/s, d-current feedback ifsmc_id_gain 10 V/A.
# The runs go through the scalar loop (the batch does not model sensors).
name: typical_drive
description: >
  FSMC, SMC and IFSMC on the paper scenario with a typical drive (encoder 2,500 lines x4,
  0.05 A current noise, one sample of delay compensated, wheel observer), each over the
  draws of the envelope campaign: every physical Table 1 parameter of the plant scaled by
  an independent U(0.8, 1.2) factor and the grade ramp's end (5.5 s) drawn from U(0, 0.15).
seed: 2026
runs: 200
fixed:
  sensors: {encoder_lines: 2500, current_noise: 0.05, delay_samples: 1}
  controller: {delay_compensation: 1, observer_bandwidth: 100.0,
               ifsmc_u_max: 12.0, integral_gain: 100.0, ifsmc_id_gain: 10.0}
vary:
  plant.params.M: {scale: {uniform: [0.8, 1.2]}}
  plant.params.J: {scale: {uniform: [0.8, 1.2]}}
  plant.params.J_w: {scale: {uniform: [0.8, 1.2]}}
  plant.params.J_a: {scale: {uniform: [0.8, 1.2]}}
  plant.params.f_w: {scale: {uniform: [0.8, 1.2]}}
  plant.params.f_v: {scale: {uniform: [0.8, 1.2]}}
  plant.params.R_s: {scale: {uniform: [0.8, 1.2]}}
  plant.params.L_d: {scale: {uniform: [0.8, 1.2]}}
  plant.params.L_q: {scale: {uniform: [0.8, 1.2]}}
  plant.params.phi_f: {scale: {uniform: [0.8, 1.2]}}
  grade.peak: {uniform: [0.0, 0.15]}
  controller.kind: {grid: [fsmc, smc, ifsmc]}
bounds:
  max_abs_e_m: {max: 0.002}
batch_size: 10

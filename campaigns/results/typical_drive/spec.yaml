name: typical_drive
description: 'FSMC, SMC and IFSMC on the paper scenario with a typical drive (encoder
  2,500 lines x4, 0.05 A current noise, one sample of delay compensated, wheel observer),
  each over the draws of the envelope campaign: every physical Table 1 parameter of
  the plant scaled by an independent U(0.8, 1.2) factor and the grade ramp''s end
  (5.5 s) drawn from U(0, 0.15).

  '
seed: 2026
runs: 200
batch_size: 10
fixed:
  sensors:
    encoder_lines: 2500
    current_noise: 0.05
    delay_samples: 1
  controller:
    delay_compensation: 1
    observer_bandwidth: 100.0
    ifsmc_u_max: 12.0
    integral_gain: 100.0
    ifsmc_id_gain: 10.0
vary:
  plant.params.M:
    scale:
      uniform:
      - 0.8
      - 1.2
  plant.params.J:
    scale:
      uniform:
      - 0.8
      - 1.2
  plant.params.J_w:
    scale:
      uniform:
      - 0.8
      - 1.2
  plant.params.J_a:
    scale:
      uniform:
      - 0.8
      - 1.2
  plant.params.f_w:
    scale:
      uniform:
      - 0.8
      - 1.2
  plant.params.f_v:
    scale:
      uniform:
      - 0.8
      - 1.2
  plant.params.R_s:
    scale:
      uniform:
      - 0.8
      - 1.2
  plant.params.L_d:
    scale:
      uniform:
      - 0.8
      - 1.2
  plant.params.L_q:
    scale:
      uniform:
      - 0.8
      - 1.2
  plant.params.phi_f:
    scale:
      uniform:
      - 0.8
      - 1.2
  grade.peak:
    uniform:
    - 0.0
    - 0.15
  controller.kind:
    grid:
    - fsmc
    - smc
    - ifsmc
bounds:
  max_abs_e_m:
    max: 0.002
report:
  error: max_abs_e_m
  voltage: peak_abs_v
  chattering: tv_vq

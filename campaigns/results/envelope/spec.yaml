name: envelope
description: 'FSMC, SMC and IFSMC on the paper scenario, each over the same draws;
  every physical Table 1 parameter of the plant scaled by an independent U(0.8, 1.2)
  factor (the controller''s model stays nominal) and the grade ramp''s end (5.5 s)
  drawn from U(0, 0.15).

  '
seed: 2026
runs: 200
batch_size: 100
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
    max: 0.0005
  peak_abs_v:
    max: 140.0
report:
  error: max_abs_e_m
  voltage: peak_abs_v
  chattering: tv_vq

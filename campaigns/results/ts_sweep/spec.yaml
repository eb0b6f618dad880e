name: ts_sweep
description: 'FSMC, SMC and IFSMC on the paper scenario (11.5 s, 10 % grade, right
  turn) with the sample period Ts swept from 1 to 10 ms in 0.5 ms steps; plant and
  controller at Table 1.

  '
seed: 0
runs: 1
batch_size: 4
vary:
  ts:
    grid:
    - 0.001
    - 0.0015
    - 0.002
    - 0.0025
    - 0.003
    - 0.0035
    - 0.004
    - 0.0045
    - 0.005
    - 0.0055
    - 0.006
    - 0.0065
    - 0.007
    - 0.0075
    - 0.008
    - 0.0085
    - 0.009
    - 0.0095
    - 0.01
  controller.kind:
    grid:
    - fsmc
    - smc
    - ifsmc
bounds:
  max_abs_e_m:
    max: 0.001
  peak_abs_v:
    max: 149.9
report:
  error: max_abs_e_m
  voltage: peak_abs_v
  chattering: tv_vq

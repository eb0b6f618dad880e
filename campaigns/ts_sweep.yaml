# (a) The largest sample time at which each controller stays stable with the project's gains
# (k = 20 1/s, fuzzy universes +-2 m/s^2 / +-6 V, ifsmc +-24 V and K_i 300): the paper
# scenario at Ts = 1 ... 10 ms (predicted by python -m epw_controller.ts_limit).
# A run is `unstable` when the drive refuses a command (|v_dq| > 300 V) or the state fails
# its self-check; `out_of_bounds` when it tracks worse than 1 mm or reaches the 150 V limit.
name: ts_sweep
description: >
  FSMC, SMC and IFSMC on the paper scenario (11.5 s, 10 % grade, right turn) with the sample period
  Ts swept from 1 to 10 ms in 0.5 ms steps; plant and controller at Table 1.
vary:
  ts: {grid: {start: 0.001, stop: 0.010, num: 19}}
  controller.kind: {grid: [fsmc, smc, ifsmc]}
bounds:
  max_abs_e_m: {max: 0.001}
  peak_abs_v: {max: 149.9}
batch_size: 4

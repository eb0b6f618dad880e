# (b) The tracking and voltage envelope of the three controllers (fsmc, smc, ifsmc) over
# +-20 % plant parameters (the plant's truth; the controller keeps its nominal Table 1) and
# grades of 0 to 15 %: each draw run with each controller.
name: envelope
description: >
  FSMC, SMC and IFSMC on the paper scenario, each over the same draws; every physical Table 1 parameter of the plant scaled by an
  independent U(0.8, 1.2) factor (the controller's model stays nominal) and the grade
  ramp's end (5.5 s) drawn from U(0, 0.15).
seed: 2026
runs: 200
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
  max_abs_e_m: {max: 0.0005}
  peak_abs_v: {max: 140.0}
batch_size: 100             # runs per batch (more lanes: faster; the table does not change)

# (b') and (c') with the flux linkage known: as fsmc_vs_smc.yaml but phi_f left at its nominal
# value (envelope.yaml finds it the one parameter that matters: a 5 % error in phi_f is a
# ~5 V error of the back-EMF feed-forward at 2.3 m/s, beyond what U_c can give).
name: known_flux
description: >
  FSMC, SMC and IFSMC on the paper scenario, each over the same draws; every physical Table 1
  parameter of the plant but phi_f scaled by an independent U(0.8, 1.2) factor (the
  controller's model stays nominal) and the grade ramp's end (5.5 s) drawn from U(0, 0.15).
seed: 2026
runs: 60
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
  grade.peak: {uniform: [0.0, 0.15]}
  controller.kind: {grid: [fsmc, smc, ifsmc]}
bounds:
  max_abs_e_m: {max: 0.0005}
  peak_abs_v: {max: 140.0}
batch_size: 100             # runs per batch (more lanes: faster; the table does not change)

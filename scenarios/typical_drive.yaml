# The typical drive of campaigns/typical_drive.yaml on the nominal plant: 2,500-line encoders
# (x4), 0.05 A of noise per phase current, one sample of delay compensated, speeds and
# accelerations from the wheel observer, ifsmc's gains for that drive (docs/ifsmc.md). The
# kind is the paper's (fsmc) unless --controller says.
#   scripts/simulate.py --no-bag --scenario scenarios/typical_drive.yaml --controller ifsmc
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

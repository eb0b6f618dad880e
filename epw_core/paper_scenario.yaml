# The paper's section-4 scenario (Mecifi et al. 2021), as corrected in docs/model.md.
# Units: SI unless the key says otherwise (steering_deg points are in degrees).
ts: 0.001                 # s, controller sample period = plant hold interval
duration: 11.5            # s, simulated time
trajectory:
  distance: 17.8          # m
  duration: 11.5          # s
  cruise_speed: 2.3       # m/s
steering:
  points_deg: [[6.0, 0.0], [7.5, -0.1]]   # REP-103: negative = right turn (left wheel outer)
  rate_max: 0.5           # rad/s, steering rate limit
  delta_max: 0.6          # rad
  omega_n: 20.0           # rad/s, smoother bandwidth
grade:
  points: [[4.5, 0.0], [5.5, 0.10]]        # tan(psi): 0 % to 10 % grade
plant:
  inertia_scale: 1.0      # scales Je (a and b) in the plant only
  v_bus_limit: 150.0      # V, inverter |v_dq| limit (212 V DC link, SVPWM); null = off
  substeps: 2             # RK4 sub-steps per ts
  params: {}              # Table 1 overrides, e.g. {R_s: 2.7}
  params_file: null       # YAML file of Table 1 overrides (applied before params)
sensors:                  # what the drive measures and how late it acts (epw_plant/sensors.py); all off
  encoder_lines: 0        # lines per motor revolution, quadrature x4 (2500 -> 10000 counts); 0 = exact
  current_noise: 0.0      # A, Gaussian sigma of each phase current sensor
  current_offset_a: 0.0   # A, offset of the phase-a sensor (both motors)
  current_offset_b: 0.0   # A
  current_offset_c: 0.0   # A
  delay_samples: 0        # computation delay: the command from sample k is applied at k + d
  seed: 0                 # of the sensor noise
controller:
  kind: fsmc              # fsmc | smc | ifsmc (fsmc + integral of sigma, docs/ifsmc.md)
  k_right: 20.0           # 1/s
  k_left: 20.0            # 1/s
  smc_gain: 3.0           # V
  fuzzy_sigma_max: 2.0    # m/s^2
  fuzzy_u_max: 6.0        # V
  accel_filter_tau: 0.0   # s
  delay_compensation: 0   # samples: predict the currents over the drive's delay (sensors.delay_samples)
  integral_gain: 300.0    # V/(m/s^2)/s, ifsmc's K_i
  integral_limit: 40.0    # V, ifsmc's bound on the integral voltage |u_I|
  v_inverter: 150.0       # V, the inverter's |v_dq| limit ifsmc's anti-windup holds at
  ifsmc_u_max: 24.0       # V, ifsmc's fuzzy output universe (fsmc: fuzzy_u_max)
  delay_correction: 0.0   # 0-1: the predictor adds this share of its last one-sample error (per sample ahead)
  observer_bandwidth: 0.0 # rad/s: wheel speed/acceleration observer (epw_controller/observer.py); 0 = differentiate
  ifsmc_id_gain: 0.0      # V/A, ifsmc's d-axis current feedback v_d -= K_d i_d (0 = eq. 31 alone)
  ifsmc_decoupling: 1.0   # ifsmc's share of eq. (31)'s d-axis decoupling v_d = -P Omega L_q i_q (0-1)
  model: {}               # the controller's nominal Table 1: overrides of the paper's (plant.params is the truth)

# yaml-language-server: $schema=../../schemas/scenario.schema.json
# Seed paper, fig. 4: ltv internal model, constant input weight, initial tracking error 20 m.
# The paper reports: the tracking error converges to zero.
# auvsim shows (size x4, seed of this file): converged (settling 115.4 s, oscillation 0.00 rad): the claim holds.
# Parameters are the paper's (section 5): h = 0.2 s, |beta| <= 0.5 rad, P_c = 150,
# R_c = 10 (constant weight), a = 0.2, b = 5 (state-dependent weight, eq. 30).
# The paper does not give the horizon N_p. We use N = 30 steps = 6 s: several
# times the slowest heave/pitch time constant of the default vehicle (1/1.15 s)
# and the non-minimum-phase dip (about 0.5 s), and about the time the vehicle
# needs at 1.5 m/s to change its altitude rate, while one condensed QP stays
# 30 variables (a few tens of microseconds with PIQP's dense solver).
# The vehicle is auvsim's default scaled to length_scale 4 (6.4 m, 1950 kg): its fastest
# heave/pitch time constant is 0.94 s, 4.7 control steps, against 0.24 s (1.2 steps) at
# size 1. docs/reproduction.md has the claims x size table.
name: fig4-ltv-const-20m-large
description: LTV internal model, constant input weight, 20 m above the reference
duration_s: 250
dt_s: 0.2
seed: 4
vehicle: {file: default, length_scale: 4}   # a 6.4 m vehicle: the default scaled by geometric similitude
cruise_speed_mps: 1.5
initial: {offset_m: 20, pitch_rad: 0.0, surge_mps: 1.5}   # offset: positive = above the reference
reference: {altitude_m: 50}
seafloor: {model: filtered_noise, tau_s: 20, sigma_radps: 5.0e-4}
sensors: {altitude: {std_m: 0.05}}
estimator: {kind: ekf}
controller:
  model: ltv
  horizon_steps: 30
  beta_max_rad: 0.5
  weights: {mode: constant, Pc: 150, Rc: 10, a: 0.2, b: 5}

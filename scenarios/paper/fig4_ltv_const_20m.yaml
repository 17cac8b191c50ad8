# yaml-language-server: $schema=../../schemas/scenario.schema.json
# Seed paper, fig. 4: ltv internal model, constant input weight, initial tracking error 20 m.
# The paper reports: the tracking error converges to zero.
# Parameters are the paper's (section 5): h = 0.2 s, |beta| <= 0.5 rad, P_c = 150,
# R_c = 10 (constant weight), a = 0.2, b = 5 (state-dependent weight, eq. 30).
# The paper does not give the horizon N_p. We use N = 30 steps = 6 s: several
# times the slowest heave/pitch time constant of the default vehicle (1/1.15 s)
# and the non-minimum-phase dip (about 0.5 s), and about the time the vehicle
# needs at 1.5 m/s to change its altitude rate, while one condensed QP stays
# 30 variables (a few tens of microseconds with PIQP's dense solver).
# The vehicle is auvsim's default (REMUS 100 class), not the paper's: see
# docs/reproduction.md for what differs and why.
name: fig4-ltv-const-20m
description: LTV internal model, constant input weight, 20 m above the reference
duration_s: 250
dt_s: 0.2
seed: 4
vehicle: default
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

# yaml-language-server: $schema=../../schemas/scenario.schema.json
# The seed paper's fig. 7 case on the NPS DSRV (5.0 m, U0 = 4.11 m/s; docs/vehicles.md):
# ltv internal model, state_dependent input weight, initial tracking error 100 m. The paper reports (for its own vehicle): converges, no oscillation.
# docs/reproduction.md ("The paper's study on the NPS DSRV") says what holds here.
# Weights: the paper's (P_c = 150, R_c = 10, a = 0.2, b = 5), unchanged: the claims compare the
# formulations at those weights, and the DSRV's kappa [m], theta [rad] and stern-plane command
# [rad] are the quantities the paper weighs. Horizon N = 30 steps = 6 s: 2.5 times the DSRV's
# slowest heave/pitch time constant (1 / 0.415 s = 2.4 s; the others 0.58 s and the plane's 1 s),
# so a plan sees the pitch settle; one condensed QP stays 30 variables. Input bound: the DSRV's
# 20 deg stern plane (the model's default controller.beta_max_rad), not the paper's 0.5 rad.
# Floor, altimeter, EKF, step and seed are the paper scenario's (scenarios/paper/).
name: dsrv-fig7-ltv-sdw-100m
description: LTV internal model, state-dependent input weight, 100 m above the reference
duration_s: 250
dt_s: 0.2
seed: 7
vehicle: {model: dsrv}
initial: {offset_m: 100, pitch_rad: 0.0}   # offset: positive = above the reference
reference: {altitude_m: 50}
seafloor: {model: filtered_noise, tau_s: 20, sigma_radps: 5.0e-4}
sensors: {altitude: {std_m: 0.05}}
estimator: {kind: ekf}
controller:
  model: ltv
  horizon_steps: 30
  weights: {mode: state_dependent, Pc: 150, Rc: 10, a: 0.2, b: 5}

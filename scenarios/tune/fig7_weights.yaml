# yaml-language-server: $schema=../../schemas/scenario.schema.json
# auvsim tune's example (issue 36): the paper's fig. 7 scenario (LTV, state-dependent input weight,
# 100 m above the reference) with a tune: block. `auvsim tune tune/fig7_weights -o s.db` searches
# R_c, a and b of eq. (30) for the largest region of attraction over the offset, the shortest
# settling and the least input oscillation at the scenario's 100 m, with optuna's NSGA-II; the
# first trial is the scenario's own weights (the paper's), so the report marks them on the front.
# The block is auvsim tune's: `auvsim run paper/fig7` runs the scenario itself.
name: fig7-weights
description: the paper's fig. 7 with a tune block - the weights of eq. (30) against the region of attraction
duration_s: 250
dt_s: 0.2
seed: 7
vehicle: default
cruise_speed_mps: 1.5
initial: {offset_m: 100, pitch_rad: 0.0, surge_mps: 1.5}   # offset: positive = above the reference
reference: {altitude_m: 50}
seafloor: {model: filtered_noise, tau_s: 20, sigma_radps: 5.0e-4}
sensors: {altitude: {std_m: 0.05}}
estimator: {kind: ekf}
controller:
  model: ltv
  horizon_steps: 30
  beta_max_rad: 0.5
  weights: {mode: state_dependent, Pc: 150, Rc: 10, a: 0.2, b: 5}

tune:
  params:                                 # dotted scenario keys: [LOW, HIGH] or [LOW, HIGH, log]
    controller.weights.Rc: [1, 100, log]
    controller.weights.a: [0.02, 2, log]
    controller.weights.b: [0.5, 50, log]
  objectives: [region, settling, oscillation]
  offsets: -40:400:20                     # each trial's sweep (fig. 7's region reaches 280 m); its edges to...
  resolution: 2                           # ... 2 m
  trials: 40
  seed: 0
  sampler: nsga2

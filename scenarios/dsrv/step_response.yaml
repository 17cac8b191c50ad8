# yaml-language-server: $schema=../../schemas/scenario.schema.json
# The NPS DSRV's published open-loop step response (Fossen's DSRV.py, stepInput).
# The stern-plane command is 20 deg until 30 s, 10 deg until 50 s, then 0, from rest at U0 =
# 4.11 m/s over a flat floor, no estimator (open loop uses no state).
# tests/test_dsrv.py compares it with solve_ivp on the published equations; docs/vehicles.md
# draws it (docs/figures/dsrv_step.py).
name: dsrv-step
duration_s: 80
dt_s: 0.2
vehicle: {model: dsrv}
initial: {offset_m: 0}
seafloor: {model: flat}
estimator: {kind: truth}
controller:
  model: open_loop
  steps: [[0, 0.3490658504], [30, 0.1745329252], [50, 0.0]]

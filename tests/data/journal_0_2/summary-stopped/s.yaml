name: small
duration_s: 20
dt_s: 0.2
seed: 1
initial: {offset_m: 5.0}
reference: {altitude_m: 50.0}
seafloor: {model: flat}
metrics: {hold_s: 4, settle_band_m: 1.0}
controller: {model: lti, horizon_steps: 10, weights: {mode: constant}}

name: glider-dive
description: the glider of examples/glider 10 m above its reference, LTV MPC with the EKF
duration_s: 60
seed: 1
vehicle: {model: glider}
initial: {offset_m: 10}
reference: {altitude_m: 20}
controller: {model: ltv, weights: {mode: state_dependent}}

# The NPS deep submergence rescue vehicle (DSRV) of Healey (1992), as published in Fossen's
# Python Vehicle Simulator (vehicles/DSRV.py). docs/vehicles.md gives the sources, the frames
# and how every key maps to the published model; nothing here is tuned.
# The hydrodynamic coefficients are the published non-dimensional values, applied to the
# dimensional w [m/s] and q [rad/s] exactly as the source applies them.
name: dsrv
length_m: 5.0                  # L
cruise_speed_mps: 4.11         # U0, constant surge (8 knots); the scenario's default cruise_speed_mps
stern_plane_time_constant_s: 1.0   # T of delta_dot = (delta_c - delta) / T
stern_plane_max_rad: 0.3490658503988659   # 20 deg: the actual stern plane saturates there
mass:                          # non-dimensional mass and added mass
  m: 0.036391
  Iy: 0.001925
  Zwdot: -0.031545
  Zqdot: -0.000130
  Mwdot: -0.000146
  Mqdot: -0.001573
derivatives:                   # non-dimensional hydrodynamic derivatives
  Zw: -0.043938
  Zq: -0.017455
  Zdelta: 0.027695
  Mw: 0.011175
  Mq: -0.01131
  Mdelta: -0.012797
  Mtheta_U2: -0.156276         # M_theta = Mtheta_U2 / U^2 with U = sqrt(U0^2 + w^2)

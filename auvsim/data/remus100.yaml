# Default vehicle of auvsim: a REMUS 100 class AUV (length about 1.6 m) mapped into
# the structure of eqs. (1)-(17) of the seed paper. SI units throughout.
# Sources (docs/vehicles.md maps every number to its source; frames in docs/model.md):
#   T. Prestero, Verification of a six-degree of freedom simulation model for the
#     REMUS AUV, MS thesis MIT/WHOI 2001 (masses, added masses, fin, lift, M_qq)
#   B. Allen et al., REMUS: a small, low cost AUV, OCEANS 1997/2000 (axial drag)
#   T. I. Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, 2021,
#     PythonVehicleSimulator remus100.py (rho, propeller)
# Conventions: body x forward, z down; q and theta positive nose up; beta positive
# = trailing edge down; d_aw and D_ap are signed x positions (negative = aft).
name: remus100
rho_kgpm3: 1026.0
mass_kg: 30.48
# rows: m - X_udot; m - Z_wdot, -Z_qdot; -M_wdot, I_y - M_qdot
inertia_MI: [[31.41, 0.0, 0.0], [0.0, 65.98, 1.93], [0.0, 1.93, 8.33]]
# multiplied by u in eq. (1), units kg/m (row 1-2) and kg (row 3)
damping_Dh: [[-6.0, 0.0, 0.0], [0.0, -43.4262, -12.6514], [0.0, 30.1, -20.0332]]
rudder:
  span_bw_m: 0.1714        # both stern planes as one wing, 2 x 8.57 cm
  chord_cw_m: 0.0776       # S_fin / b_fin = 6.65e-3 / 0.0857
  C_zow_per_rad: 3.12      # Prestero fin lift slope
  C_xow: 0.015             # profile drag, NACA 0012 at Re ~ 1e5 (assumption)
  d_aw_m: -0.6535          # pressure centre (d_aw + 0.2 c_w) at x = -0.638 m
  quadratic_lift: odd      # eq. (7) 2.1 (eps+beta)|eps+beta|; 'literal' = (eps+beta)^2
propeller:
  diameter_Dp_m: 0.14
  Ct: [0.41094, -0.35460, 0.0, 0.0]   # K_T(J) with wake fraction 0.056, thrust deduction 0.1
  C_n: 0.2                 # normal-force coefficient (assumption)
  D_ap_m: -0.72            # propeller x position

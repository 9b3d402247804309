# The NRL two-fin pectoral-fin test vehicle (13" x 7" x 1.3", 2.2 lb).
# The one source of every number of this vehicle. Tags as in ../shared/reference/paper-model.md:
# [SEED] stated in the paper, [INFER] derived, [ASSUME] engineering assumption / calibrated.
# Calibration changes against the paper-model §4.2/§5.2 reference set, and why (also in CHANGELOG.md):
#   - munk_scale 0.10 (reference 0 or 0.1-0.3): holds 20 deg climb at near-max lift membership (§8 row 7, §12.4).
#   - X_u -0.01, X_uu -0.48 (reference -0.03, -0.51): surge drag re-split so that thrust = drag stays at
#     0.350 m/s and u(5 s) >= 0.31 (§8 rows 1, 3, 4; §12.1).
#   - Y_v, Z_w -0.03 (reference range -0.01 to -0.05): mid-range, insensitive (§12.1).
#   - lift ripple carried by every non-idle kinematics set, so a fin's ripple scales with its activity (§12.1).
#   - lift ripple cos-phased, L = L_bar + A_L cos(2 pi tau) (reference: sin). The fin phase restarts at every cycle
#     latch; a sin-phased ripple then gives each cycle a net start-up impulse (an angle step A T/(I w) per cycle),
#     which drove a sustained roll oscillation in the yaw turn and the four-fin hover. The cos phase has none
#     (§12.5 names this fix); the cycle-mean forces and the ripple amplitude are unchanged.
name: two_fin
description: NRL two-fin test vehicle, flat elliptical hull, fixed vertical and horizontal stern tails.

hull:
  length_m: 0.330            # [SEED] 13 in
  beam_m: 0.178              # [SEED] 7 in
  height_m: 0.033            # [SEED] 1.3 in
  mass_kg: 0.998             # [SEED] 2.2 lb
  inertia_kg_m2: [0.00164, 0.00549, 0.00702]   # [INFER] solid triaxial ellipsoid a,b,c = 0.165, 0.089, 0.0165 m
  r_b_m: [0.0, 0.0, -0.002]  # [ASSUME] CB 2 mm above the CG: BG*W = 0.0196 N m/rad
  net_buoyancy_n: 0.0        # [SEED] trimmed neutral (Styrofoam); [ASSUME] exactly neutral

added_mass:                  # [INFER] Lamb's triaxial-ellipsoid coefficients
  X_udot: -0.060
  Y_vdot: -0.159
  Z_wdot: -4.28
  K_pdot: -0.0037
  M_qdot: -0.0177
  N_rdot: -0.00036

damping:
  X_u: -0.01                 # [ASSUME, calibrated §12.1] lowest of -0.01..-0.05
  Y_v: -0.03                 # [ASSUME] low-speed viscous floor
  Z_w: -0.03                 # [ASSUME]
  K_p: -0.001                # [ASSUME]
  M_q: -0.002                # [ASSUME]
  N_r: -0.005                # [ASSUME, calibrated to the yaw results §6.2]
  X_uu: -0.48                # [ASSUME, calibrated §12.1] thrust = drag at 0.35 m/s (C_D ~ 0.21 on pi*b*c)
  Y_vv: -1.7                 # [ASSUME] 1/2 rho C_D pi a c, C_D = 0.4
  Z_ww: -27.7                # [ASSUME] 1/2 rho 1.2 pi a b (broadside plate)
  K_pp: -0.0033              # [ASSUME] (4/15) rho C_D a b^4, C_D = 1.2
  M_qq: -0.021               # [ASSUME] (4/15) rho C_D b a^4, C_D = 1.2
  N_rr: -0.0016              # [ASSUME] (4/15) rho C_lat c a^4, C_lat = 0.5

munk_scale: 0.10             # [ASSUME, calibrated §12.4] pairs with tails.horizontal.area_m2 = 2e-3

tails:
  vertical:
    area_m2: 1.0e-3          # [ASSUME]
    position_m: [-0.19, 0.0, 0.0]
  horizontal:
    area_m2: 2.0e-3          # [ASSUME] calibrated together with munk_scale
    position_m: [-0.19, 0.0, 0.0]
  lift_slope_per_rad: 2.0    # [ASSUME] low aspect ratio
  crossflow_drag_coefficient: 1.2   # [ASSUME]

fin_model:
  flap_frequency_hz: 2.5     # [SEED] 0.4 s cycle
  bias_limit_deg: 30.0       # [ASSUME]
  composition: lift_priority # [ASSUME, §12.3] attitude (lift) first, thrust gets what is left
  kinematics_sets:           # [ASSUME, calibrated §4.2] per fin, cycle means at U = 0
    max_thrust:
      mean_thrust_n: 0.075
      mean_lift_n: 0.0
      thrust_zero_speed_mps: 0.6   # U_z, ~ fin tip speed [SEED ~0.5 m/s]
      lift_ripple_n: 0.15          # A_L = 2 * T_max
      lift_ripple_phase_rad: 1.5707963267948966   # cos-phased, see the header
    up_lift:
      mean_thrust_n: 0.015
      mean_lift_n: 0.074           # 20 deg pitch needs ~0.9 membership with BG = 2 mm
      thrust_zero_speed_mps: 0.6
      lift_ripple_n: 0.15
      lift_ripple_phase_rad: 1.5707963267948966
    down_lift:
      mean_thrust_n: 0.015
      mean_lift_n: -0.074
      thrust_zero_speed_mps: 0.6
      lift_ripple_n: 0.15
      lift_ripple_phase_rad: 1.5707963267948966
    reverse:
      mean_thrust_n: -0.075
      mean_lift_n: 0.0
      thrust_zero_speed_mps: 0.6
      lift_ripple_n: 0.15
      lift_ripple_phase_rad: 1.5707963267948966
    idle:
      mean_thrust_n: 0.0
      mean_lift_n: 0.0
      thrust_ripple_fraction: 0.0
  fins:                      # [ASSUME] slightly forward of the CG, root just outside the 0.089 m half-beam
    - name: left
      position_m: [0.05, -0.10, 0.0]
    - name: right
      position_m: [0.05, 0.10, 0.0]

water:
  density_kg_m3: 1000.0      # fresh-water tank
  gravity_m_s2: 9.81

integration:
  dt_s: 0.01                 # [ASSUME] converged (§12): 40 RK4 substeps per fin cycle

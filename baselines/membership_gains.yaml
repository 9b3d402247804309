# Gains and limits of the paper's membership controller (paper-model §6, retuned in the 6-DOF model as §12.3).
# Loop outputs are memberships (-); errors are SI (m/s, rad, m); kd multiplies the error rate from a measured rate.
# The one source of these numbers; validated by baselines.config.MembershipGains.
cruise:                      # two-fin laws (§12.3): straight, yaw, climb, robustness
  speed:   {kp: 5.0, ki: 2.0, kd: 0.0, low: 0.0, high: 1.0}     # μ_T0, conditional anti-windup
  heading: {kp: 2.5, ki: 0.4, kd: 0.5, low: -0.45, high: 0.45}  # Δμ, yaw over speed; kd 0.5 (§12.3: 1.5), see yaw_rate_filter_s
  pitch:   {kp: 5.0, ki: 1.5, kd: 2.0, low: -1.0, high: 1.0}    # μ_L0, plus gravity feed-forward
  roll:    {kp: 0.5, ki: 0.0, kd: 0.4, low: -0.3, high: 0.3}    # Δμ_L; §12.3 has 3/1 on instantaneous rates, unstable on cycle means
  depth:   {kp: 1.0, ki: 0.0, kd: 0.0, low: -0.349, high: 0.349} # θ_d (rad, ±20°) from d − d_d; kd 0: a task holding no depth reports error 0 but a real rate
  reverse_scale: 0.25        # c_rev: a negative thrust membership runs the reverse set at c_rev·|μ|
  gravity_feedforward: true  # ff = BG·B·sin θ_d / (Σ L̄·x_i): without it the 18° point takes 6.2 s (§12.3)
hover:                       # four-fin station keeping (§12.3), retuned for the INS in the loop: lateral drift is
                             # unobservable (no sway sensor) and builds from yaw/surge jitter, so the yaw loop is
                             # softer and the surge loop better damped than the true-state prototype's
  heave:   {kp: 4.0, ki: 1.0, kd: 8.0, low: -1.0, high: 1.0}    # common lift from the depth error, kd on ḋ
  pitch:   {kp: 1.5, ki: 0.5, kd: 0.8, low: -1.0, high: 1.0}    # fore/aft lift; §12.3 5/2/1.5 limit-cycles on cycle-mean rates (4.8× the two-fin authority)
  roll:    {kp: 0.3, ki: 0.1, kd: 0.2, low: -0.3, high: 0.3}    # port/starboard lift; §12.3 1.0/0.8/0.5 limit-cycles on cycle-mean rates
  surge:   {kp: 4.0, ki: 0.2, kd: 14.0, low: -0.5, high: 0.5}   # common thrust from the body-x position error (§12.3: kd 6); see below
  yaw:     {kp: 0.8, ki: 0.1, kd: 0.3, low: -0.3, high: 0.3}    # port/starboard thrust; §12.3 1.25/0.6/0.2 jitters on compass noise
# Surge 4/0.2/14 (was 2/0.2/10): the softer loop let the vehicle creep aft (the fin-model speed the dead reckoning
# integrates reads about 2 mm/s high in hover), so the along-track drift had a sign; in 40 held-out seeds (20-59) the
# 30 s max drift fell from median 0.054 / max 0.095 m to 0.049 / 0.092 m, and seeds 0-19 went from 1 miss to none.
# The rates the controller sees are fin-cycle means (the EKF and gyro run on cycle-averaged data), half a cycle
# old, and the command is held for the next cycle. With the §12.3 roll gains (3/1, tuned on instantaneous true
# rates) that lag makes the lightly damped roll mode (period 3.3 s) a ±7° limit cycle in the yaw turn. Extrapolating
# the rates to the cycle end and leading the attitude by half a cycle removes most of the lag.
delay_compensation: true
# The yaw rate comes from the compass derivative (about 2 °/s of noise per cycle). With the §12.3 heading kd of 1.5
# it becomes ±0.06 of thrust-differential jitter, and at full speed that costs mean thrust (yaw priority takes the
# jitter out of the other fin), so u(5 s) fell to 0.299 m/s with the EKF in the loop. kd 0.5 keeps the yaw turn
# (t90 4.8 s, t180 10.8 s) and gives u(5 s) = 0.315. A first-order filter on r̂ (paper-model §3.4 allows one) was
# tried at 0.4-1.6 s: it slowed the turn (t180 up to 13 s) without recovering the speed, so it is off.
yaw_rate_filter_s: 0.0
# The gyro's zero-count calibration error is a rate bias (the paper's drift source); damping on it holds a constant
# lift offset, which lift priority takes out of thrust. A slow observer (mean of gyro rate − EKF attitude rate)
# removes it from the rates the loops damp with.
rate_bias_time_s: 2.0

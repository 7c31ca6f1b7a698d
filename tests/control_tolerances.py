"""Tolerances of the drive-control tests (tests/test_drive.py, tests/test_control.py), each
with the reason for its size.  Measured values are from the runs these tests make."""

# Shaper impulses against the independent closed forms of studies.exact.control: the same
# few exp / sqrt evaluations, so round-off only.
SHAPER_RTOL = 1e-13

# Residual vibration of a ZV/ZVD shaper at its own design mode: a sum of terms of size 1
# that cancel exactly, round-off only.
SHAPER_ZERO_ATOL = 1e-14

# The damped EI shaper solved from its seven conditions against Singhose's published curve
# fit (valid for damping <= 0.3, tolerance <= 0.15): the fit itself is quoted to about
# 1e-3 in the amplitudes and the times (per unit period); measured 4e-4 at z = 0.1, V = 0.05.
EI_FIT_ATOL = 2e-3

# EI conditions at the solution: Newton (fsolve) to xtol 1e-13, residuals measured < 1e-12.
EI_CONDITION_ATOL = 1e-9

# Problem 6, residual vibration measured (fitted damped sinusoid of the mode after the
# move) against the closed-form curve: the vehicle's travel (1 to 2 cm of a 40 m span)
# shifts the mode by up to 3e-4 in frequency, and HHT's phase error is (w dt)^2 / 12 = 3e-6
# at dt = 1 ms; measured |difference| <= 1.4e-4 for ratios 0.7 .. 1.3 (ZV and ZVD), and
# <= 8.2e-5 at dt = 2 ms over a 2.5 s window for ratios 0.85 .. 1.15 (the test's runs).
SHAPING_ATOL = 5e-4

# Problem 7, growth rates of the simulated critical mode against the real parts of the
# sampled loop's eigenvalues (the issue asks for 2 %): measured 0.09 % (8-DOF) and 0.09 %
# (continuum, 4 elements per span); what is left is HHT's error on the plant, O((w dt)^2).
GROWTH_RTOL = 0.02

# The critical gains of the sampled (Ts = 1 ms) and the continuous controller differ by the
# hold's half-sample delay at 3.5 Hz: measured 0.55 %; they must agree to within 2 %.
SAMPLED_CONTINUOUS_RTOL = 0.02

# Problem 8, the rigid PI loop's step against the closed form: the sampled controller (a
# forward-Euler integral, the zero-order hold) departs from the continuous loop by
# O(wn Ts) = 2e-3, and the 20-step ramp that stands for the step by O((wn t_r)^2) = 2e-3;
# measured overshoot 2.4e-3 (relative), peak time 2.7e-4, settling time 1.0e-4, and the
# response within 1.6e-3 of the step of the closed form convolved with that ramp.
STEP_RTOL = 1e-2
STEP_RESPONSE_ATOL = 3e-3

# Problem 9: with clamping the overshoot after the torque-limited ramp against the closed
# form (overshoot factor x deficit): measured within 0.3 % above it (the sampled loop's
# O(wn Ts) again); the test allows 1 %.
WINDUP_BOUND_RTOL = 1e-2
# Without anti-windup the integrator unwinds the whole deficit: |int e dt| against the area
# of the deficit, measured 4e-5 and 3e-4 at 8 s (what is left still decays at t_end).
WINDUP_UNWIND_RTOL = 1e-2

# Energy audit of a sampled PI run (8-DOF, dt = 1 ms, 2 s): held torque and acceleration
# jump make it O(dt^2), like the continuous feed-forward; measured relative residual 1.4e-7
# over the 6 s run.  Order: the ratio of residuals at dt and dt / 2 is 4 for second order
# (measured 4.0); O(dt) (the hold without the acceleration jump) would give 2.
AUDIT_CONTROL_RTOL = 1e-5
AUDIT_ORDER_MIN = 3.0

# Coarse limit with a controller: the continuum model with 2 elements per span and the
# paper's lumping against the 8-DOF model under the same PI drive; the models differ at
# O(eps) (span lengths from material vs from the vehicle position, docs/theory.md 3.4):
# measured 4.3e-5 m/s with the feed-forward alone and 1.0e-4 m/s under PI feedback on the
# vehicle speed (the controller feeds that difference back) over 3 s; the same bound as
# the feed-forward runs of tests/cable_tolerances.py (COARSE_SPEED_ATOL).
COARSE_CONTROL_ATOL = 2e-4  # m/s

# Sensor noise: the sample standard deviation of N draws is within 5 standard errors
# sigma / sqrt(2 N) of sigma.
NOISE_SIGMAS = 5.0

# Sampled eigenvalues -> continuous ones as Ts -> 0: the hold is a delay of Ts / 2, so the
# difference is O(Ts); halving Ts must halve it (ratio in [1.7, 2.3]).
SAMPLED_ORDER = (1.7, 2.3)

# Zero eigenvalues of the linearised loop (1/s): a simple zero comes out at round-off of the
# largest eigenvalue's size (2e4 * 1e-16 ~ 1e-12, measured 3e-13); the open loop's double
# zero is a Jordan block (position and speed of the rigid rotation), which round-off e
# splits by sqrt(e) (measured +-4.5e-6 i).
SIMPLE_ZERO_ATOL = 1e-9
DOUBLE_ZERO_ATOL = 1e-4

# The planar model under the same PI drive, gravity and drag off, against the axial one:
# the same equations in other variables (tests/planar_tolerances.py HISTORY_RTOL, 1e-9);
# the controller feeds the round-off back but the loop is stable.
PLANAR_RTOL = 1e-9

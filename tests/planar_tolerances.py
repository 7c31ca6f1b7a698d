"""Tolerances of the planar-cable tests, each with the reason for its size.

Machine epsilon is 2.2e-16.
"""

# Jacobians by central differences with step 1e-7 (in m, rad, m/s) of forces of O(1e3 N)
# from stiffnesses up to EA/h ~ 1e6 N/m: truncation O(step^2 f''') ~ 1e-12 relative and
# cancellation ulp(f) / step ~ 1e-13 / 1e-7 ~ 1e-6 N against entries up to 1e6: 1e-9
# relative to the largest entry is above both (measured <= 1.1e-11 for K, 5e-9 for C,
# where the drag's |V| V is not smooth at V = 0).
FD_JACOBIAN_RTOL = 2e-8

# The power identity dE/dt = sum of powers checked by central differences of E along the
# trajectory (steps 1e-6 and 5e-7 s, Richardson-combined): the stiff element modes
# (omega ~ 3e3 rad/s) leave O((omega dt)^4) ~ 1e-10 relative; cancellation ulp(E) / dt
# with E ~ 1e4 J gives ~ 2e-12 / 5e-7 = 4e-6 W against powers ~ 3e3 W, ~1e-9 relative.
POWER_IDENTITY_RTOL = 1e-7

# Planar model against the axial model with gravity and drag off and w = 0: the same
# products in a different order (the chord length via hypot, the strain via a
# cancellation-free formula), so a few ulps of each entry.
AXIAL_EQUIVALENCE_RTOL = 1e-13

# Mass and momentum across a remesh: the same end coordinates re-divided (np.linspace) and
# a uniform correction: round-off of sums of O(10..100) terms.
REMESH_MASS_RTOL = 1e-12
REMESH_MOMENTUM_RTOL = 1e-10

# Fitted orders of the static errors and of the taut-string frequencies in h: two-node
# elements with lumped loads converge as O(h^2); measured 1.9992 .. 2.0005 over 16..256.
STATIC_ORDER_TOL = 0.1

# The lumped chain's error in H (docs/verification.md, planar section 1): the links' chords
# integrate the catenary's horizontal extent by the midpoint rule, and Ernst's compliance
# turns that length error into |dH/H| = lambda^2 / (24 + 2 lambda^2) (h/L)^2 to leading
# order. Measured at 256 elements against it, sag and both end tensions: 0.997-1.003 at
# 3500 N (lambda^2 = 0.23), 0.998-1.001 at 1500 N (2.24), 0.986-1.012 inclined (1.83);
# 0.97-1.026 at 200 N inclined (17.7, not in the test). Margin 1.05: twice the largest
# deviation tested, and tight enough to catch an error constant off by 5 %.
CATENARY_CONSTANT_MARGIN = 1.05

# Issue 10's target at 256 elements. By the bound above it holds where lambda^2 <= 1.81,
# on this 40 m span from T0 = 1650 N up: measured 1.4e-7 at 3500 N, 9.8e-7 at 1660 N,
# 1.006e-6 at 1640 N, 1.2e-6 at 1500 N (lambda^2 = 2.24).
CATENARY_RTOL_256 = 1e-6

# Horizontal reaction at the held end against the H the exact catenary was built for:
# the O(h^2) error of H, measured <= 1.4e-5 at 128 elements over 1000..5000 N.
HELD_TENSION_RTOL = 1e-4

# Condensed static stiffness against a central difference (dx = 1e-5 m) of the model's
# own static reactions: the static solves converge to ~1e-12 of the force, 1e-9 N / 2e-5
# m = 5e-5 N/m against slopes of 2e4 N/m; measured <= 2e-9 relative.
SLOPE_FD_RTOL = 1e-6

# Force-extension slope at 128 elements against the exact catenary's: O(h^2), measured
# 8.7e-6 at 1000 N, 4e-7 at 5000 N.
SLOPE_RTOL_128 = 2e-5

# Ernst's formula against the exact slope: the next term of the small-sag expansion is
# c (d/L)^2 with c measured -5.4 (5000 N) .. -7.0 (1000 N, where (d/L) = 0.011 and the
# term after it shows); the bound c = 10 keeps a margin, the fitted order (2.2 over the
# range) must be 2 +- 0.3.
ERNST_SAG_COEFFICIENT = 10.0
ERNST_ORDER_TOL = 0.3

# Lowest taut-string frequency at 64 elements: lumped mass (n pi / N)^2 / 24 = 1.0e-4,
# consistent twice that with the opposite sign.
TAUT_STRING_RTOL_64 = 3e-4

# Issue 10's target for Irvine's modes (measured <= 4.9e-4 at 128 elements over
# lambda^2 = 0.5 .. 400 for the first two symmetric modes: the lumped mass's O(h^2)
# dispersion, (3 pi / 128)^2 / 24 = 2.3e-4 for the second, dominates).
IRVINE_RTOL = 1e-3

# Upper-run sag in the loop's static state against w L^2 / (8 T0): the static tension
# exceeds T0 by ~1.5 N (the sag's stretch, shared with the carriages) and the catenary
# differs from the parabola at O((d/L)^2); measured -0.36 % at 1500 N, -0.03 % at 3500 N.
RIG_SAG_RTOL = 1e-2

# The upper span's first transverse mode in the sagged loop against the taut c/(2L):
# coupled to the loop's axial modes through the sag, measured -0.23 %.
RIG_SAGGED_MODE_RTOL = 5e-3

# Transverse momentum across a remesh without the uniform correction: the interior is
# transferred to O(h^4), but the material velocity at a tangent point, (dh/dt) times the
# end element's chord slope, is O(h) off the slope wherever w'' != 0 there, so the
# span's momentum changes by O(h^2) of itself (measured order 2.9, 2.6, 2.4 over 16..128).
CUBIC_MOMENTUM_ORDER_MIN = 2.0

# Issue 10's bound for the transport damping at 64 elements (measured 4.2e-7 with the
# cubic transfer; 1.2e-3 linear; -1.6e-6 with the uniform momentum correction).
TRANSPORT_DAMPING_64 = 1e-5

# First-mode frequency of the moving string at 64 elements and 100 steps per period:
# the trapezoidal rule's (omega dt)^2 / 12 = 3.3e-4 plus the mesh's O(h^2) dispersion
# (1.1e-4); measured -4.7e-4.
TRANSPORT_FREQUENCY_RTOL = 7e-4

# Deflection of the free vehicle under its net weight against F L1 L2 / (T L): the string
# formula is linear (small slopes, 0.027 rad: second-order terms ~7e-4) and uses one
# tension for both spans (they differ by 0.2 N in 3500 N).
POINT_LOAD_RTOL = 2e-3

# Planar (g = 0, no drag) against axial histories in the same compiled loop: the models'
# forces agree to a few ulps (see above), so Newton takes the same iterations and the
# histories drift apart only by round-off over the steps; measured 2.6e-12 relative
# over 1 s at 16 elements per span.
HISTORY_RTOL = 1e-10

# Energy audit of a planar towing-loop run (HHT alpha = -0.05, dt = 1e-3 s) against the
# work done: O(dt^2) as for the axial model (measured 5.4e-7 of the work over 1 s).
LOOP_AUDIT_FRACTION = 1e-4

# ---------------------------------------------------- verifications 4 and 6 in the loop

# Issue 10's bound for the moving string's first three frequencies at 128 elements (the
# time-step error taken out).  Met with the average mass matrix (measured <= 2.3e-5 over
# v/c = 0, 0.3, 0.66); the lumped mass cannot meet it: its leading error is
# -(kh)^2/24 (1 + 6 v^2 + v^4)/(1 - v^2) (docs/verification.md, planar problem 4), 2.3e-4
# for the third mode at rest and 1.5e-3 at v/c = 0.66.
WICKERT_MOTE_RTOL_128 = 1e-4

# The lumped mass's measured error against that leading term: the remeshed end elements
# (0.5 .. 1.5 h) add a few per cent (measured +0.5 % at rest, up to +4.8 % at v/c = 0.66
# and 128 elements, up to +8 % at 32 elements with V dt / h = 0.1).
LUMPED_MOVING_PREDICTION_RTOL = 0.1

# Fitted order of the moving string's frequency errors in h (lumped mass): measured
# 1.96 .. 2.06 over 32..128 and v/c <= 0.95.
MOVING_ORDER_TOL = 0.1

# The complex mode shape: the phase of psi_n(0.7 L) / psi_n(0.3 L) from the station
# histories.  Measured at 64 elements (lumped, 3 periods): <= 0.73 % of the exact phase
# for modes 1 and 3 at v/c = 0.3 and 0.66, fitted order 2.3 .. 3.9 over 32, 64; the
# modulus of the ratio (exactly 1 at these symmetric stations) within 0.96 % (mode 3 at
# v/c = 0.66; 4e-5 for mode 1 at 0.3).
MODE_PHASE_FRACTION_64 = 1.5e-2
MODE_PHASE_ORDER_MIN = 1.5
MODE_MODULUS_TOL_64 = 2e-2

# The average mass near the critical speed at 32 elements: its error is O(h^2) with a
# constant that grows like 1 / (1 - v^2/c^2) (measured 5.9e-4, 7.1e-4, 1.1e-3 at v/c = 0.8,
# 0.9, 0.95); the line omega_1 / (pi c / L) against 1 - v^2/c^2 through those has slope 1
# and intercept 0 to within 2e-3 (measured 0.9996 and -6.5e-5).
CRITICAL_AVERAGE_RTOL_32 = 2e-3
CRITICAL_LINE_TOL = 2e-3

# Parametric resonance (32 elements, 30 forcing periods, 200 steps each, eps = 0.1): the
# growth rate against the Floquet exponent of Mathieu's equation with the mesh's own
# omega_1 (the semi-discrete first mode obeys it: a uniform tension scales the stiffness,
# not the modes): measured 3.2e-4 at the tongue's centre, 9.5e-4 at 1/8 eps inside (the
# tension modulation is eps (1 + 6.4e-4) at the anchor: axial inertia; the trapezoidal
# rule's (omega dt)^2 / 12 = 2e-5).
PARAMETRIC_GROWTH_RTOL = 3e-3
# outside the tongue the fitted one-period map has |mu| = 1 (measured |mu| - 1 <= 2e-8) and
# the first-mode history follows Mathieu's (measured 3.8e-3 of its amplitude over 30
# periods: the phase drift of the 2e-5 time-step error and the axial coupling)
PARAMETRIC_BOUNDED_MU = 1e-6
PARAMETRIC_HISTORY_TOL = 1e-2
# tension modulation at either end against eps T0: the axial response is quasi-static to
# (Omega / omega_axial)^2 ~ 5e-4 (measured +6.4e-4 at the anchor, +1.2e-4 at the mass)
PARAMETRIC_MODULATION_RTOL = 2e-3

# A run with a harmonic body force closes its energy audit as any run: the residual's
# largest value over 20 forcing periods (dt = T / 200, alpha = 0, 16 elements) against the
# force's largest cumulative work, measured 6.4e-6 (the audit's trapezoidal rule, O(dt^2),
# on the stiff cable's axial motion).
FORCED_AUDIT_FRACTION = 1e-4

# The exact translating string of varying length (studies.exact.planar.
# VaryingLengthTransverse, docs/theory.md 5.13). Its wave-equation residual by central
# differences of steps d (m) and d / c (s): truncation O(d^2) of derivatives of the 1e-4 m
# bump, measured 1.7e-8 of |c^2 w_xx| at d = 1e-3 m, 4e-9..6.5e-8 over d = 1e-3, 2e-3;
# dropping the V' w_x term raises it to O(V' |w_x| / |c^2 w_xx|) ~ 1e-3 (measured below).
VARYING_RESIDUAL_RTOL = 1e-6
# The standing wave at V = 0 and the boundary values: sums of a few O(1) terms, round-off
# (measured <= 7e-14 of the amplitude after 60 wave transits, the argument c t's round-off).
VARYING_ROUNDOFF = 1e-12

# The planar spans of varying length against it (16..128 elements at Courant 1/2, lumped
# mass, HHT alpha = 0): the fitted order of the largest nodal error in h is 1.95 .. 2.05 at
# V/c = 0.02, 0.05, 0.1 (the lumped mass's and the trapezoidal rule's dispersion, both
# O(h^2) at a fixed Courant number; the cubic transfer's error, O(h^4) per remesh at
# O(1/h) remeshes, is below them). 0.15 around 2 covers that scatter.
VARYING_ORDER_TOL = 0.15
# the largest error at 128 elements, relative to the bump's amplitude: measured 2.3e-3 ..
# 5.4e-3 (the slowest case, V/c = 0.02, runs longest: 5 transits)
VARYING_ERROR_128 = 7e-3
# the same run against the string of fixed length misses by 0.55 .. 0.78 at 128: the
# moving end is what the comparison resolves
VARYING_FIXED_LENGTH_MIN = 0.4
# the linear transfer (mesh.transverse_transfer = "linear") at 128: 2.2 and 2.3 times the
# cubic transfer's error (V/c = 0.05; order 1.66 and 1.54 over 16..128)
VARYING_LINEAR_RATIO_MIN = 1.6
# |N - T0| over the run against EA w_x^2 / 2 at the bump's steepest slope (1.1e-3 N, the
# stretch of the transverse motion): measured up to 1.45 times it (the axial waves the
# stretch excites)
VARYING_TENSION_FACTOR = 2.0

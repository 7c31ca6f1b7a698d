"""Every numerical tolerance of the test suite, each with the reason for its size.

Machine epsilon is 2.2e-16; "round-off" tolerances leave a margin of a few hundred to a
few thousand ulps for the sums and solves involved.
"""

# Assembled matrices of the 8-DOF model against the hand-written Eq. (5): both are sums of
# a handful of products of O(1e5..1e7) numbers, so they agree to a few ulps.
MATRIX_RTOL = 1e-12

# Hessian of the hand-written paper energy by central second differences: U is exactly
# quadratic, so the differences are exact up to cancellation of O(k h^2) terms.
FD_HESSIAN_RTOL = 1e-9

# Static equilibrium (f_int - f_ext and the consistent start acceleration) at q = v = 0:
# a sum of T0 + T0 - 2 T0, exact in binary up to round-off of the products k * 0.
EQUILIBRIUM_RTOL = 1e-12

# Rigid loop rotation: elongations B q are differences of O(s) numbers, and K q sums
# O(k s) terms with k ~ 1e5..1e7 N/m: round-off relative to k |q|.
RIGID_ROTATION_RTOL = 1e-12

# Feed-forward peak torque: FeedForwardTorque.peak samples 20001 points over the profile
# (step 3e-4 s); near the smooth maximum the sampling error is ~ (w dt)^2 / 8 ~ 3e-8.
PEAK_TORQUE_RTOL = 1e-6

# The BRIEF quotes the peak torques to 4 significant figures (505.6, 1014, 1526, 2041):
# half a unit of the last quoted digit.
BRIEF_TORQUE_ATOL = 0.5  # N m

# Energy audit of the 8-DOF model over 1 s at dt = 1e-3: the loop integrates the powers
# with the trapezoidal rule while HHT (alpha = -0.05) has its own O(dt^2) quadrature and a
# small algorithmic dissipation, so the residual is O(dt^2) of the work (measured ~5e-7).
AUDIT_RTOL = 1e-4

# Eigenvalues of the HHT amplification matrix assembled by stepping the integrator against
# the closed form: one exact Newton solve per basis state, round-off only.
AMPLIFICATION_RTOL = 1e-8

# Spectral radius of an amplification matrix fitted by least squares to one simulated
# trajectory: near-coalescent roots (at alpha = -1/3, w dt = 1e4 three roots lie within
# 5e-3 of each other) amplify the round-off of the fit; measured <= 6.4e-9.
RADIUS_FIT_RTOL = 1e-7

# Damping ratio of the trapezoidal rule (alpha = 0) is exactly zero: absolute round-off of
# -log|lambda| / arg(lambda) with |lambda| = 1 to ~1e-15.
ZERO_DAMPING_ATOL = 1e-12

# Spectral radius at omega dt = 1e4 against the limit (1 + alpha)/(1 - alpha). For
# alpha > -1/3 the principal roots approach the limit as O((omega dt)^-2) (measured
# <= 1.4e-7 relative); at alpha = -1/3 all three roots coalesce at -1/2 and split as
# O((omega dt)^(-2/3)) = 2e-3 (measured 3.4e-3 relative).
RHO_INF_RTOL = 1e-6
RHO_INF_RTOL_TRIPLE_ROOT = 1e-2

# Trapezoidal rule (alpha = 0) on a linear undamped system conserves
# 0.5 v'Mv + 0.5 q'Kq exactly; over 1000 steps only round-off accumulates.
ENERGY_CONSERVATION_RTOL = 1e-12

# Newton tolerance for the order-of-convergence runs: the default 1e-8 relative residual
# would leave an acceleration error comparable to the finest time-step error (~2e-8 m).
NEWTON_TOL_ORDER = 1e-12

# Reference solution for the order study: Radau IIA, rtol 1e-11; Radau and DOP853 agree to
# 2e-12 on the state, four decades below the smallest HHT error measured (2e-8).
REF_RTOL = 1e-11
REF_ATOL = 1e-13

# Observed temporal order: HHT is second order; the fitted slope over dt = 4e-3 .. 5e-4 is
# asymptotic (measured 1.995 .. 2.011), so +/- 0.1 is a real test.
ORDER_TOL = 0.1

# Sparse direct solves of small well-conditioned test matrices (condition < 1e3).
LINEAR_SOLVE_RTOL = 1e-12

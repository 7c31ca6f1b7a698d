"""Tolerances of the continuum-cable tests, each with the reason for its size.

Kept apart from ``tolerances.py`` (the 8-DOF model, HHT and linear-solver tests) so that
the two sets can be reviewed on their own. Machine epsilon is 2.2e-16.
"""

# Element matrices and forces against the hand-derived ones: each entry is one or two
# products of O(1e3..1e7) numbers, so they agree to a few ulps.
KERNEL_RTOL = 1e-12

# Material strain rate against a central difference of eps(t) = delta(t) / h(t) with step
# 1e-6 s: eps is smooth (rational) in t, the truncation error is O(step^2 eps''') ~ 1e-12
# relative and cancellation leaves ~ ulp / step ~ 1e-10 relative of eps.
STRAIN_RATE_FD_RTOL = 1e-7

# Lowest frequency of the tip-mass bar / fixed-fixed string frequencies: two-node
# elements converge as O(h^2). The fitted slope over N = 4..64 is asymptotic (measured
# -1.996 .. -2.000 for the tip mass, -1.95 .. -2.00 for the string), so +/- 0.2 still
# fails for a first-order (or a wrong) mass or stiffness matrix.
FREQUENCY_ORDER = 2.0
FREQUENCY_ORDER_TOL = 0.2

# Tip displacement after release from pretension against the modal series, relative to
# the peak displacement: phase error of the O(h^2) frequency error over ~2.4 periods plus
# the trapezoidal rule's period error (omega dt)^2 / 12 ~ 2e-5 at dt = 1e-4 s. Measured
# at N = 16: 1.2e-3 (lumped), 2.6e-4 (consistent); the bound leaves a factor of ~2.5.
TIP_RELEASE_FINEST_RTOL = {"lumped": 3e-3, "consistent": 1e-3}
# Observed order of that error over N = 4, 8, 16 (measured 1.8 .. 1.9; the dt error
# starts to show at the finest mesh, so the slope sits a little below 2).
TIP_RELEASE_ORDER_MIN = 1.5

# Modes of the fixed-free bar with tip mass in the reference series: the terms fall as
# n^-4, 400 modes leave a truncation error ~ 1e-9 of the static tip displacement.
TIP_RELEASE_MODES = 400

# Total cable mass mu * sum(h): every remesh re-divides a span between the same two end
# coordinates (np.linspace), so the sum changes only by round-off of O(10..100) additions.
CABLE_MASS_RTOL = 1e-12

# Energy audit of the towing loop: residual (E - E0 - sum of work) over the input work.
# The audit integrates the powers with the trapezoidal rule, HHT(alpha = -0.05) has its
# own quadrature and dissipation, so the residual is O(dt^2) of the work (measured 5e-7
# at 8 elements per span over 1 s, 1.6e-7 at 64 over 1.5 s and 6 s; up to 2e-4 before the
# remesh transferred the acceleration); 0.5 % is the acceptance level of BRIEF section 3.
AUDIT_FRACTION = 5e-3

# Span momentum across a remesh: the uniform velocity correction makes it exact; what is
# left is round-off of sums of O(10..100) terms of size mu h v.
MOMENTUM_RTOL = 1e-10

# Positions after a remesh: end nodes are not touched at all (exact), interior nodes are
# linear interpolations of the old field (round-off of one interpolation).
POSITION_ATOL = 1e-12  # m

# Coarse limit (2 elements per span, paper mass lumping) against the 8-DOF model: the same
# few products EA / (l/2), mu l, so a few ulps.
COARSE_MATRIX_RTOL = 1e-12

# Vehicle speed history of the coarse FE model against the 8-DOF model (6 s validation
# run). The two differ at O(strain) by construction: the FE model's element reference
# lengths follow the wheel rotation (material flows over the wheels) and its interior
# node is a material point transported at remeshes, while the 8-DOF model uses spatial
# span lengths with a fixed interior node. Measured max difference 8.7e-5 m/s.
COARSE_SPEED_ATOL = 2e-4  # m/s
# ... which must be far below the physical signal it is compared with: the cruise speed
# ripple (max - min over 2..4 s, ~0.063 m/s). 2e-4 / 0.063 = 1/300.
COARSE_SPEED_RIPPLE_FRACTION = 0.01

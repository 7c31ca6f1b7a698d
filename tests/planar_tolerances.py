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

"""Exact (closed-form or series) solutions that the tests and the verification study
compare the code with.

One module per family: :mod:`studies.exact.axial` (axial waves and bars),
:mod:`studies.exact.hht` (the integrator's amplification matrix) and
:mod:`studies.exact.planar` (sagging and axially moving strings).  Nothing here
imports the models or the solvers: an exact solution must not share code with what
it checks.
"""

"""Verification of the continuum model against exact solutions (docs/verification.md).

    python -m studies.verification            # the full study, about 25 s on 2 cores
    python -m studies.verification --quick    # smaller meshes and fewer runs, about 7 s

Nine problems, one module each (6-9 in one), measured against the exact solutions of
:mod:`studies.exact` (which share no code with the model):

1. :mod:`~studies.verification.wave`, **wave transit**: a velocity step at a pulley sends a
   tension step ``rho A c dV`` along a span (d'Alembert).  Measured: step height, arrival
   time at mid-span (against d'Alembert and against the Airy-front delay predicted from the
   scheme's dispersion), L1 error of the tension profile; meshes at a fixed Courant number
   and Courant numbers at a fixed mesh.
2. :mod:`~studies.verification.vehicle`, **vehicle between two held spans**: lowest
   frequency of a point mass between two fixed-free cable spans,
   ``M w^2 = EA k (cot k L1 + cot k L2)``, at positions along the tank; second-order
   convergence in N; the massless formula as the limit.
3. :mod:`~studies.verification.tip_mass`, **tip-mass bar released from pretension**: tip
   displacement history against the modal series of the fixed-free bar with a tip mass;
   spatial error vs N.
4. :mod:`~studies.verification.temporal_order`, **temporal order of HHT-alpha**
   (alpha = 0, -0.1): tip-mass bar against the exact-in-time solution of the same
   semi-discrete system, and the towing loop (nonlinear: drag, moving tangent points,
   remeshing) by Richardson.
5. :mod:`~studies.verification.damping`, **algorithmic damping**: spectral radius of every
   mode of the fixed-fixed string, fitted from the simulated modal trajectories, against
   the closed-form HHT amplification matrix and its limit ``(1 + alpha) / (1 - alpha)``.

6.-9. :mod:`~studies.verification.control`, **drive control**: input-shaper residual
   vibration against the closed-form sensitivity curve (ZV, ZVD), the critical gain of
   non-collocated feedback and the growth rates around it against the linearised sampled
   loop, the rigid loop's PI step against the second-order closed form, and the overshoot
   after a torque-limited ramp with and without anti-windup.

:mod:`~studies.verification.study` drives them: :class:`VerificationConfig`, :func:`run`
(writes ``data/results/verification.h5``: a group per problem, a subgroup per run, the
table in ``table``), :func:`table`, :func:`read_table`, :func:`markdown_table`,
:func:`plot` (``verification_*.png`` beside the file, drawn from it) and :func:`main`.

The planar cable (issue 10) adds seven problems, P1-P7, and the rig's numbers:
:mod:`~studies.verification.planar_statics` (P1 static sag against the elastic catenary,
P2 Ernst's modulus, P3 taut-string modes, P5 Irvine's modes, the rig),
:mod:`~studies.verification.planar_moving` (P4 the axially moving string of Wickert and
Mote and the approach to its critical speed, P7 the transport damping: free vibrations in
the compiled time loop), :mod:`~studies.verification.planar_parametric` (P6 parametric
resonance under a modulated end tension, against Mathieu/Floquet), driven by
:mod:`~studies.verification.planar_study`.

Everything is re-exported here, so ``from studies import verification as ver; ver.X``
works for all of it.  Importing runs nothing and loads neither matplotlib, h5py nor the
solvers; they are imported by the functions that need them.
"""

from __future__ import annotations

from studies.exact.axial import (
    TipMassBar,
    airy_front,
    airy_half_delay,
    front_dispersion,
    front_width,
    vehicle_frequency_exact,
    vehicle_frequency_massless,
)
from studies.exact.axial import airy_tail as _airy_tail  # noqa: F401
from studies.exact.hht import amplification_matrix as hht_amplification
from studies.exact.hht import phase_coefficient as _phase_coefficient  # noqa: F401
from studies.exact.hht import spectral_radius
from studies.verification.common import NEWTON_TOL, NEWTON_TOL_STIFF, fitted_order
from studies.verification.control import (
    ControlResults,
    CriticalResult,
    ShapingResult,
    StepResult,
    WindupResult,
    critical_gain_check,
    rigid_pi_step,
    shaping_sensitivity,
    windup,
)
from studies.verification.damping import DampingResult, string_damping
from studies.verification.planar_moving import MovingRun, belt_config, moving_string
from studies.verification.planar_parametric import (
    ParametricRun,
    parametric_config,
    parametric_run,
)
from studies.verification.planar_study import (
    PlanarResults,
    PlanarVerification,
    lumped_moving_dispersion,
)
from studies.verification.study import (
    Row,
    VerificationConfig,
    VerificationResult,
    main,
    markdown_table,
    plot,
    read_table,
    run,
    table,
)
from studies.verification.temporal_order import (
    OrderResult,
    loop_temporal_order,
    tip_temporal_order,
)
from studies.verification.tip_mass import (
    TipResult,
    semi_discrete_tip,
    tip_mass_bar,
    tip_release,
    tip_release_config,
)
from studies.verification.vehicle import (
    MassLimit,
    VehicleResult,
    _props,  # noqa: F401
    vehicle_config,
    vehicle_frequencies,
    vehicle_mass_limit,
)
from studies.verification.wave import WaveRun, wave_config, wave_step_height, wave_transit

# _airy_tail, _phase_coefficient and _props keep the names they had when this package was
# one module; new code takes the first two from studies.exact.
__all__ = [
    # the study
    "VerificationConfig",
    "VerificationResult",
    "Row",
    "run",
    "table",
    "read_table",
    "markdown_table",
    "plot",
    "main",
    "fitted_order",
    "NEWTON_TOL",
    "NEWTON_TOL_STIFF",
    # 1. wave transit
    "wave_config",
    "wave_step_height",
    "WaveRun",
    "wave_transit",
    "front_dispersion",
    "airy_half_delay",
    "airy_front",
    "front_width",
    # 2. vehicle between spans
    "vehicle_config",
    "VehicleResult",
    "vehicle_frequencies",
    "MassLimit",
    "vehicle_mass_limit",
    "vehicle_frequency_exact",
    "vehicle_frequency_massless",
    # 3. tip-mass bar
    "TipMassBar",
    "tip_mass_bar",
    "tip_release_config",
    "semi_discrete_tip",
    "TipResult",
    "tip_release",
    # 4. temporal order
    "OrderResult",
    "tip_temporal_order",
    "loop_temporal_order",
    # 5. algorithmic damping
    "DampingResult",
    "string_damping",
    "hht_amplification",
    "spectral_radius",
    # 6-9. drive control
    "ControlResults",
    "ShapingResult",
    "shaping_sensitivity",
    "CriticalResult",
    "critical_gain_check",
    "StepResult",
    "rigid_pi_step",
    "WindupResult",
    "windup",
    # the planar cable (issue 10)
    "PlanarVerification",
    "PlanarResults",
    "belt_config",
    "MovingRun",
    "moving_string",
    "lumped_moving_dispersion",
    "parametric_config",
    "ParametricRun",
    "parametric_run",
]

"""Identification of model parameters from flight data (output-error least squares).

The measured signals of a flight (a :class:`~laksa_ocp.flight_data.FlightData` or its CSV)
are fitted by the model flown with the recorded controls, over the free parameters and
the initial state::

    import laksa_ocp as lk
    prob = lk.load_problem("kite_surf/steering")
    res = prob.identify("flight.csv", free=["aero.Clbeta", "aero.Cnbeta"],
                        signals=["euler_angles[0]", "euler_angles[2]", "tension_B+"],
                        noise={"euler_angles": "0.5 deg", "tension_B+": "2%"})
    print(res.summary())
    res.save("identified/")   # identification.json, identified.toml, residuals.png

Method. The problem is transcribed by Radau collocation on the sample grid
(:mod:`.transcription`: simultaneous, so the unstable and stiff KiteSurf dynamics need
neither open-loop integration nor small steps) and solved by IPOPT on a growing horizon
(a first window of data, then doubled, each new part started from a CVODES replay with
the current estimate). The first window is solved with the exact Hessian of the
Lagrangian (Gauss-Newton from the same start if that takes more than 40 iterations), the
later ones with its Gauss-Newton part (``hessian="exact-first"``).
Measured on the KiteSurf steering flight: the Gauss-Newton Hessian failed from a
30 %-off start with an equilibrium initial state (no convergence in 300 iterations on a
1 s window) where the exact Hessian converged in 11 iterations (far from the solution
the multipliers of the dynamics are not small and the constraints' curvature matters);
from the previous window's fit, Gauss-Newton gives the same estimates (to six digits on
the 20 s, six-coefficient bench) for 22 % less CPU than the exact Hessian, whose
constraint part dominates the cost. On LAKSA's KiteAcrobat example the exact Hessian
took 231 iterations on the first 2 s window, Gauss-Newton 8 from the same start. A weak
prior on the parameters (100 % of the start value) keeps the solver off directions the
data leave flat.

Uncertainty (:mod:`.identifiability`): standard deviations from the Fisher information
of the data (the discrete forward sensitivities of the collocation), the correlation
matrix, and the singular values of the initial-state-reduced, relatively scaled
sensitivity, whose weak directions are named as combinations of parameters.
"""

from .estimator import identify, initial_state_guess
from .identifiability import Direction, Uncertainty, uncertainty
from .measurements import DEFAULT_NOISE, Measurements, measurements, recorded_controls, signal_ref
from .options import IdentificationOptions
from .result import IdentificationResult, SignalFit, Stage, write_parameter_toml

__all__ = [
    "DEFAULT_NOISE",
    "Direction",
    "IdentificationOptions",
    "IdentificationResult",
    "Measurements",
    "SignalFit",
    "Stage",
    "Uncertainty",
    "identify",
    "initial_state_guess",
    "measurements",
    "recorded_controls",
    "signal_ref",
    "uncertainty",
    "write_parameter_toml",
]

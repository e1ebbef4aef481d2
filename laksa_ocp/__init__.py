"""laksa-ocp: dynamics, trim, stability and optimal control of tethered flying vehicles.

Typical use::

    import laksa_ocp as lk
    prob = lk.load_problem("kite_surf/pull_up")
    eq = prob.equilibrium()
    traj = prob.simulate()
    branch = prob.branch("environment.wind_speed", 3.0, 15.0)
"""

from .branch_results import Bifurcation, Branch
from .continuation import BranchOptions, continue_equilibria
from .exceptions import (
    ConvergenceError,
    LaksaError,
    ModelError,
    ParameterError,
    ProblemError,
    SimulationError,
)
from .inputs.parameters import load_parameters
from .laws import ConstantControls, OpenLoop, RatePID, Sinusoid, TanhRamp
from .model import Model, Variable
from .parameters import ParameterSet, ParameterSpec
from .periodic import (
    Floquet,
    PeriodicOptions,
    PeriodicOrbit,
    find_periodic_orbit,
    floquet_multipliers,
    monodromy,
)
from .problems import Problem, load_problem
from .registry import MODELS, build_model
from .results import Equilibrium, Trajectory
from .simulate import SimulationOptions, simulate
from .system import System
from .trim import TrimOptions, equilibrium, trim

__version__ = "0.1.0"

__all__ = [
    "Bifurcation",
    "Branch",
    "BranchOptions",
    "ConstantControls",
    "ConvergenceError",
    "Equilibrium",
    "Floquet",
    "LaksaError",
    "MODELS",
    "Model",
    "ModelError",
    "OpenLoop",
    "ParameterError",
    "ParameterSet",
    "ParameterSpec",
    "PeriodicOptions",
    "PeriodicOrbit",
    "Problem",
    "ProblemError",
    "RatePID",
    "SimulationError",
    "SimulationOptions",
    "Sinusoid",
    "System",
    "TanhRamp",
    "Trajectory",
    "TrimOptions",
    "Variable",
    "build_model",
    "continue_equilibria",
    "equilibrium",
    "find_periodic_orbit",
    "floquet_multipliers",
    "load_parameters",
    "load_problem",
    "monodromy",
    "simulate",
    "trim",
]

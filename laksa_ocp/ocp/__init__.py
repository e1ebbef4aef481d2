"""Optimal control by direct collocation and IPOPT, written once for any model."""

from .collocation import Guess, Transcription, guess_from_samples
from .optimal_law import OptimalControlLaw, decision_limits
from .reference import OptimalOrbit
from .refine import refine
from .solve import OcpSolution, SavedSolution, load_solution, resimulate, solve
from .spec import Bound, Collocation, Homotopy, Horizon, OcpSpec, Refinement, SolverOptions, Term, Waypoint
from .terms import TERMS, register_term
from .tvlqr import LqrOptions, PeriodicGains, periodic_lqr

__all__ = [
    "Bound",
    "Collocation",
    "Guess",
    "Homotopy",
    "Horizon",
    "LqrOptions",
    "OcpSolution",
    "OcpSpec",
    "OptimalControlLaw",
    "decision_limits",
    "OptimalOrbit",
    "PeriodicGains",
    "Refinement",
    "SavedSolution",
    "SolverOptions",
    "TERMS",
    "Term",
    "Transcription",
    "Waypoint",
    "guess_from_samples",
    "register_term",
    "load_solution",
    "periodic_lqr",
    "refine",
    "resimulate",
    "solve",
]

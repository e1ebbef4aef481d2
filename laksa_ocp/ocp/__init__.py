"""Optimal control by direct collocation and IPOPT, written once for any model."""

from .collocation import Guess, Transcription, guess_from_samples
from .solve import OcpSolution, SavedSolution, load_solution, resimulate, solve
from .spec import Bound, Collocation, Homotopy, Horizon, OcpSpec, SolverOptions, Term, Waypoint
from .terms import TERMS, register_term

__all__ = [
    "Bound",
    "Collocation",
    "Guess",
    "Homotopy",
    "Horizon",
    "OcpSolution",
    "OcpSpec",
    "SavedSolution",
    "SolverOptions",
    "TERMS",
    "Term",
    "Transcription",
    "Waypoint",
    "guess_from_samples",
    "register_term",
    "load_solution",
    "resimulate",
    "solve",
]

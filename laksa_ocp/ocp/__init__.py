"""Optimal control by direct collocation and IPOPT, written once for any model."""

from .collocation import Guess, Transcription, guess_from_samples
from .solve import OcpSolution, resimulate, solve
from .spec import Bound, Collocation, Horizon, OcpSpec, SolverOptions, Term
from .terms import TERMS, register_term

__all__ = [
    "Bound",
    "Collocation",
    "Guess",
    "Horizon",
    "OcpSolution",
    "OcpSpec",
    "SolverOptions",
    "TERMS",
    "Term",
    "Transcription",
    "guess_from_samples",
    "register_term",
    "resimulate",
    "solve",
]

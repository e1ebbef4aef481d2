"""Typed interfaces between the parts of the optimal-control layer.

:class:`CollocationNlp` is what the pieces of a transcription (layout, dynamics and path
constraints, objective, derivatives, homotopy, grids) read from it;
:class:`~laksa_ocp.ocp.collocation.Transcription` provides it. :class:`OcpProblem` is what
the problem-level glue (cold starts, solving a problem's ``[ocp]``) needs of a problem.
"""

from __future__ import annotations

from typing import Protocol

import casadi as ca
import numpy as np

from ..laws.base import ControlLaw
from ..model import Model
from ..results import Equilibrium, Trajectory
from ..system import System
from .chains import ControlChains
from .scheme import CollocationScheme
from .spec import Bound, OcpSpec
from .terms import TermImpl


class CollocationNlp(Protocol):
    """A collocation NLP: its problem, grid, sizes, layout and symbolic pieces."""

    model: Model
    p: np.ndarray
    spec: OcpSpec
    scheme: CollocationScheme
    chains: ControlChains
    point_kernels: dict[str, ca.Function]
    time_scale: float
    state_names: list[str]
    decision_names: list[str]
    ny: int
    nz: int
    nx: int
    nv: int
    N: int
    d: int
    fractions: np.ndarray
    terms: list[TermImpl]
    output_bounds: list[Bound]
    bound_labels: list[str]
    n_bounded: int
    n_terms: int
    point: ca.Function
    interval: ca.Function
    interval_end: ca.Function
    interval_quadrature: ca.Function
    control_of: np.ndarray
    n_w: int
    n_P: int
    T_index: int | None
    X_index: np.ndarray
    V_index: np.ndarray
    XN_index: np.ndarray
    blocks: list
    linear_g: ca.MX
    nlp: dict[str, ca.MX]
    lbg: np.ndarray
    ubg: np.ndarray
    lbw: np.ndarray
    ubw: np.ndarray
    _row_scale: ca.DM
    _term_weights: list[float]

    def si(self, quantity_name: str) -> float: ...

    def state_quantity(self, name: str) -> str: ...

    def boundary_index(self, fraction: float) -> int: ...

    def unpack_symbolic(self, w: ca.MX) -> dict[str, ca.MX]: ...

    @property
    def winding_offsets(self) -> np.ndarray: ...


class OcpSection(Protocol):
    """A problem's ``[ocp]`` section, as far as a saved orbit needs it."""

    spec: OcpSpec


class SavedProblem(Protocol):
    """What rebuilding a saved optimal orbit needs of the problem it solves."""

    name: str
    model: Model
    ocp: OcpSection | None

    @property
    def p(self) -> np.ndarray: ...


class OcpProblem(Protocol):
    """What solving a problem's ``[ocp]`` section needs of the problem."""

    name: str
    file: str | None
    model: Model
    law: ControlLaw

    @property
    def p(self) -> np.ndarray: ...

    @property
    def system(self) -> System: ...

    def equilibrium(self) -> Equilibrium: ...

    def equilibrium_controls(self) -> np.ndarray: ...

    def simulate(self, *, end: float | None = None, step: float | None = None) -> Trajectory: ...

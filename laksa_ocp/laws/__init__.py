"""Control laws: open-loop signals and state feedback, closed around any model.

* :mod:`~laksa_ocp.laws.base` - the :class:`ControlLaw` contract and its context;
* :mod:`~laksa_ocp.laws.signals` - signals of time (constant, tanh ramp, sinusoid);
* :mod:`~laksa_ocp.laws.open_loop` - :class:`ConstantControls`, :class:`OpenLoop`;
* :mod:`~laksa_ocp.laws.rate_pid` - :class:`RatePID` (LAKSA KiteSurf control type 3);
* :mod:`~laksa_ocp.laws.laksa_kite_flex` - LAKSA's KiteFlex control types and their
  equilibrium procedures.

Problem files name a law by its registered name (:mod:`laksa_ocp.registry`).
"""

from .base import ControlLaw, LawContext, LawExpressions
from .open_loop import ConstantControls, OpenLoop
from .rate_pid import RatePID
from .signals import Constant, Signal, Sinusoid, TanhRamp

__all__ = [
    "Constant",
    "ConstantControls",
    "ControlLaw",
    "LawContext",
    "LawExpressions",
    "OpenLoop",
    "RatePID",
    "Signal",
    "Sinusoid",
    "TanhRamp",
]

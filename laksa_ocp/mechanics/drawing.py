"""Drawing geometry: the outline of a wing fixed in body axes, placed in Earth axes.

For pictures only (reports, animations); nothing here enters the dynamics. The outline is
a planform of span ``b`` and root chord ``c`` (tips at 0.8 of it), arched as LAKSA's
drawing sizes describe it: the tips ``tip_height`` below the centre of mass along ``z_B``,
the top of the arch ``height`` above the tips. With both sizes zero the wing is flat.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..model import Variable

#: spanwise stations of the outline (leading edge tip to tip, then the trailing edge back)
STATIONS = 9
#: number of points of :func:`wing_outline`
OUTLINE_POINTS = 2 * STATIONS
#: chordwise position of the leading edge ahead of G, as a fraction of the local chord
LEADING_EDGE_FRACTION = 0.4


def wing_outline_body(span, chord, height=0.0, tip_height=0.0) -> list[ca.SX]:
    """Points of the outline in body axes (``x_B`` forward, ``y_B`` right, ``z_B`` down).

    Returns :data:`OUTLINE_POINTS` 3-vectors: the leading edge from the left tip
    (``-y_B``) to the right tip, then the trailing edge from the right tip back.
    """
    s = np.linspace(-1.0, 1.0, STATIONS)
    leading, trailing = [], []
    for si in s:
        local = chord * (1.0 - 0.2 * si**2)
        y = 0.5 * span * si
        z = tip_height - height * (1.0 - si**2)
        leading.append(ca.vertcat(LEADING_EDGE_FRACTION * local, y, z))
        trailing.append(ca.vertcat(-(1.0 - LEADING_EDGE_FRACTION) * local, y, z))
    return leading + trailing[::-1]


def wing_outline(r_G, R_BE, span, chord, height=0.0, tip_height=0.0) -> ca.SX:
    """The outline in Earth axes, stacked point by point (``3 * OUTLINE_POINTS`` entries).

    Parameters
    ----------
    r_G
        Position of the centre of mass, Earth axes.
    R_BE
        Rotation body <- Earth (``v_B = R_BE v_E``).
    span, chord, height, tip_height
        Sizes in the same unit as ``r_G`` (see the module docstring).
    """
    return ca.vertcat(*[r_G + R_BE.T @ pt for pt in wing_outline_body(span, chord, height, tip_height)])


def wing_outline_output(
    r_G, R_BE, span, chord, height=0.0, tip_height=0.0, *, name: str = "wing_outline", what: str = "the wing"
) -> tuple[Variable, ca.SX]:
    """The named output ``name`` (length, ``3 * OUTLINE_POINTS`` entries) of
    :func:`wing_outline`, for a model's list of outputs."""
    var = Variable(name, "length", f"outline of {what} for drawing, Earth axes", 3 * OUTLINE_POINTS)
    return var, wing_outline(r_G, R_BE, span, chord, height, tip_height)

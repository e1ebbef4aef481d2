"""Polynomial aerodynamic model: coefficient tables given as data.

Each of the six body-axis coefficients ``C`` in (CX, CY, CZ, Cl, Cm, Cn) is a sum of
groups, each group a polynomial in the angle of attack ``a`` times one input::

    C = P_C,constant(a) + P_C,beta(a) beta + P_C,p(a) p^ + P_C,q(a) q^ + P_C,r(a) r^
        + P_C,aileron(a) delta_a + P_C,elevator(a) delta_e + P_C,rudder(a) delta_r
        + P_C,beta_squared(a) beta**2,

    P(a) = k_0 + k_1 a + ... + k_n a**n      (n = the build's ``degree``).

The axes are the kite body axes of KiteFlex (x forward, y starboard, z down: the usual
FRD aircraft axes), so ``CX`` is forward, ``CZ`` down, ``Cl, Cm, Cn`` roll, pitch and yaw.
Force and moment about the reference point (the centre of mass), dimensionless with
``m g`` and ``m g L``::

    f = mu V**2 (CX, CY, CZ),   m = mu V**2 (b Cl, c Cm, b Cn),   mu = rho S L/(2 m).

Two structural choices come with the data (see :data:`ANGLE_DEFINITIONS`,
:data:`RATE_NORMALISATIONS`): the flow angles are either the ratios ``a = w/u``,
``beta = v/u`` or LAKSA's angles ``a = atan(w/u)``, ``beta = asin(v/V)``, with
``(u, v, w)`` the air-relative velocity in body axes; the body rates are normalised either
with the airspeed (``p^ = b p/(2V)``, ``q^ = c q/(2V)``, ``r^ = b r/(2V)``) or with a
constant reference speed as LAKSA's ``Full = 0`` mode (``q~ = c q/V_ref``, no factor 2).

Data format (a table ``[aero_polynomial]`` of a parameter file, read by
:mod:`laksa_ocp.inputs.aero_polynomial`)::

    [aero_polynomial]
    frame = "frd"                 # required, the only frame accepted
    angles = "ratio"              # "ratio" | "laksa"
    rates = "airspeed"            # "airspeed" | "reference_speed"
    alpha_range = { value = [-6.0, 9.0], unit = "deg", source = "..." }
    beta_range = { value = [-20.0, 20.0], unit = "deg", source = "..." }
    source = "free text"          # optional; also "note"

    [aero_polynomial.CX]
    constant = { value = [-0.0293], source = "..." }      # k_0 (+ k_1 a + ...)
    alpha = { value = [0.4784, 2.5549] }                  # (k_0 + k_1 a) a
    q = { value = [-0.6029, 4.4124] }                     # (k_0 + k_1 a) q^
    elevator = [-0.0106, 0.1115]                          # a bare list is accepted too

``alpha`` is a convenience input: its polynomial is multiplied by ``a`` and folded into
the ``constant`` group (so it needs one degree more). Inputs not given are zero. The
coefficients become symbolic model parameters named ``aero_polynomial.<C>_<group>_<k>``
(e.g. ``aero_polynomial.Cm_elevator_0`` is C_m,delta_e), so sweeps need no rebuild.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca

from ..parameters import ParameterSpec
from .aero import COEFFICIENTS, AeroResult, flow_angles

TABLE = "aero_polynomial"
#: coefficient groups in summation order (LAKSA's eight groups first, then beta**2)
GROUPS = ("constant", "beta", "p", "q", "r", "aileron", "elevator", "rudder", "beta_squared")
#: inputs accepted in a data file: the groups plus ``alpha`` (folded into ``constant``)
DATA_INPUTS = ("constant", "alpha") + GROUPS[1:]
ANGLE_DEFINITIONS = ("ratio", "laksa")
RATE_NORMALISATIONS = ("airspeed", "reference_speed")
FRAMES = ("frd",)
#: keys of the ``[aero_polynomial]`` table that are not coefficient tables
META_KEYS = ("frame", "angles", "rates", "alpha_range", "beta_range", "source", "note")
#: largest allowed magnitude of a coefficient (a guard against unit slips, e.g. per degree)
MAX_COEFFICIENT = 1e4
RANGE_PARAMETERS = ("alpha_min", "alpha_max", "beta_min", "beta_max")


def slot_name(coefficient: str, group: str, power: int) -> str:
    """Parameter name of the ``a**power`` coefficient of ``group`` in ``coefficient``."""
    return f"{TABLE}.{coefficient}_{group}_{power}"


def parameter_specs(degree: int) -> tuple[ParameterSpec, ...]:
    """Schema of the polynomial table: every slot up to ``degree``, then the validity range.

    Parameters
    ----------
    degree
        Highest power of the angle of attack in every group.
    """
    if not isinstance(degree, int) or not 0 <= degree <= 6:
        raise ValueError(f"aero polynomial degree must be an integer in [0, 6], got {degree!r}")
    specs = [
        ParameterSpec(
            slot_name(c, g, k),
            "-",
            f"{c}: coefficient of alpha^{k} in the {g} group",
            -MAX_COEFFICIENT,
            MAX_COEFFICIENT,
        )
        for c in COEFFICIENTS
        for g in GROUPS
        for k in range(degree + 1)
    ]
    half_pi = math.pi / 2
    specs += [
        ParameterSpec(f"{TABLE}.alpha_min", "rad", "lower end of the data's alpha range", -half_pi, half_pi),
        ParameterSpec(f"{TABLE}.alpha_max", "rad", "upper end of the data's alpha range", -half_pi, half_pi),
        ParameterSpec(f"{TABLE}.beta_min", "rad", "lower end of the data's beta range", -half_pi, half_pi),
        ParameterSpec(f"{TABLE}.beta_max", "rad", "upper end of the data's beta range", -half_pi, half_pi),
    ]
    return tuple(specs)


@dataclass(frozen=True)
class PolynomialTable:
    """Coefficient table ``rows[C][group] = (k_0, ..., k_n)`` (ascending powers of alpha)."""

    rows: Mapping[str, Mapping[str, tuple]]

    @classmethod
    def from_parameters(cls, p: Mapping[str, Any], degree: int) -> PolynomialTable:
        """The table of the symbolic (or numeric) parameters ``p`` (by dotted name)."""
        return cls(
            {
                c: {g: tuple(p[slot_name(c, g, k)] for k in range(degree + 1)) for g in GROUPS}
                for c in COEFFICIENTS
            }
        )

    def coefficient(self, name: str, alpha: Any, inputs: Mapping[str, Any]) -> Any:
        """Evaluate coefficient ``name`` at ``alpha`` for the group ``inputs``.

        Horner's scheme, groups summed in :data:`GROUPS` order. With LAKSA's constant
        derivatives this is the same sequence of operations as
        :meth:`laksa_ocp.mechanics.aero.AeroTable.coefficient` plus exact zeros.
        """
        total = 0
        for group in GROUPS:
            ks = self.rows[name][group]
            poly = ks[-1]
            for k in reversed(ks[:-1]):
                poly = poly * alpha + k
            total = total + (poly if group == "constant" else poly * inputs[group])
        return total


def ratio_flow_angles(v_air: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``alpha = w/u``, ``beta = v/u`` and ``V**2`` from the body-axes airspeed ``(u, v, w)``.

    Like LAKSA's angles, an exactly zero airspeed gives zero angles; ``u = 0`` with
    nonzero airspeed (flow from the side) is outside any such model's validity.
    """
    V2 = ca.dot(v_air, v_air)
    has_flow = V2 > 0
    u_safe = ca.if_else(has_flow, v_air[0], 1.0)
    alpha = ca.if_else(has_flow, v_air[2] / u_safe, 0.0)
    beta = ca.if_else(has_flow, v_air[1] / u_safe, 0.0)
    return alpha, beta, V2


@dataclass(frozen=True)
class PolynomialAeroResult(AeroResult):
    """:class:`~laksa_ocp.mechanics.aero.AeroResult` plus the six coefficients."""

    coefficients: ca.SX = None


def polynomial_aerodynamics(
    table: PolynomialTable,
    v_air: ca.SX,
    omega: ca.SX,
    *,
    mu: ca.SX,
    span: ca.SX,
    chord: ca.SX,
    reference_speed: ca.SX | None = None,
    deflections: Mapping[str, ca.SX] | None = None,
    angles: str = "ratio",
    rates: str = "airspeed",
    atan2_alpha: bool = False,
) -> PolynomialAeroResult:
    """Force and moment about G of the polynomial model (dimensionless).

    Parameters
    ----------
    table
        Coefficient table.
    v_air
        Air-relative velocity of G in body (FRD) axes, ``(u, v, w)``.
    omega
        Body angular velocity ``(p, q, r)`` in body axes.
    mu
        ``rho S L / (2 m)`` (may depend on the altitude).
    span, chord
        ``b/L`` and ``c/L``.
    reference_speed
        ``V_ref / sqrt(g L)``; needed only with ``rates = "reference_speed"``.
    deflections
        ``aileron``, ``elevator``, ``rudder`` in rad (missing ones are zero).
    angles
        ``"ratio"`` (``w/u``, ``v/u``) or ``"laksa"`` (``atan``, ``asin``).
    rates
        ``"airspeed"`` or ``"reference_speed"`` (see the module docstring).
    atan2_alpha
        With ``angles = "laksa"``: ``atan2`` instead of ``atan``.
    """
    if angles == "ratio":
        alpha, beta, V2 = ratio_flow_angles(v_air)
    elif angles == "laksa":
        alpha, beta, V2 = flow_angles(v_air, atan2_alpha=atan2_alpha)
    else:
        raise ValueError(f"angles must be one of {ANGLE_DEFINITIONS}, got {angles!r}")
    if rates == "airspeed":
        V = ca.sqrt(ca.if_else(V2 > 0, V2, 1.0))
        pt, qt, rt = span * omega[0] / (2 * V), chord * omega[1] / (2 * V), span * omega[2] / (2 * V)
    elif rates == "reference_speed":
        if reference_speed is None:
            raise ValueError("rates = 'reference_speed' needs a reference_speed")
        pt = span * omega[0] / (2 * reference_speed)
        qt = chord * omega[1] / reference_speed
        rt = span * omega[2] / (2 * reference_speed)
    else:
        raise ValueError(f"rates must be one of {RATE_NORMALISATIONS}, got {rates!r}")
    d = {"aileron": 0, "elevator": 0, "rudder": 0}
    d.update(deflections or {})
    inputs = {"beta": beta, "p": pt, "q": qt, "r": rt, "beta_squared": beta * beta, **d}
    C = {name: table.coefficient(name, alpha, inputs) for name in COEFFICIENTS}
    q_dyn = mu * V2
    force = q_dyn * ca.vertcat(C["CX"], C["CY"], C["CZ"])
    moment = q_dyn * ca.vertcat(span * C["Cl"], chord * C["Cm"], span * C["Cn"])
    return PolynomialAeroResult(
        force=force,
        moment=moment,
        alpha=alpha,
        beta=beta,
        airspeed_squared=V2,
        coefficients=ca.vertcat(*[C[n] for n in COEFFICIENTS]),
    )


def laksa_equivalent_values(
    derivatives: Mapping[str, float], degree: int = 2, *, cy_rudder_in_elevator_slot: bool = True
) -> dict[str, float]:
    """Polynomial slot values equal to LAKSA's constant stability-derivative model.

    Parameters
    ----------
    derivatives
        LAKSA's derivatives by short name: ``Cx0, Cxalpha, Cybeta, Cz0, Czalpha, Clbeta,
        Clp, Cm0, Cmalpha, Cmq, Cnbeta, Cnr`` and the control derivatives ``Cmdelta_e,
        Cydelta_r, Cldelta_r, Cndelta_r, Cldelta_a``.
    degree
        Degree of the target build.
    cy_rudder_in_elevator_slot
        Put ``Cydelta_r`` in the elevator group as LAKSA does (its quirk).

    Returns
    -------
    dict
        Every slot of a ``degree`` build, with LAKSA's values and zeros elsewhere (the
        ranges are left out: add them as needed).
    """
    s = slot_name
    cy_group = "elevator" if cy_rudder_in_elevator_slot else "rudder"
    pairs = {
        s("CX", "constant", 0): "Cx0",
        s("CX", "constant", 1): "Cxalpha",
        s("CY", "beta", 0): "Cybeta",
        s("CY", cy_group, 0): "Cydelta_r",
        s("CZ", "constant", 0): "Cz0",
        s("CZ", "constant", 1): "Czalpha",
        s("Cl", "beta", 0): "Clbeta",
        s("Cl", "p", 0): "Clp",
        s("Cl", "aileron", 0): "Cldelta_a",
        s("Cl", "rudder", 0): "Cldelta_r",
        s("Cm", "constant", 0): "Cm0",
        s("Cm", "constant", 1): "Cmalpha",
        s("Cm", "q", 0): "Cmq",
        s("Cm", "elevator", 0): "Cmdelta_e",
        s("Cn", "beta", 0): "Cnbeta",
        s("Cn", "r", 0): "Cnr",
        s("Cn", "rudder", 0): "Cndelta_r",
    }
    out = {sp.name: 0.0 for sp in parameter_specs(degree) if sp.name.split(".")[1] not in RANGE_PARAMETERS}
    for slot, short in pairs.items():
        out[slot] = float(derivatives[short])
    return out

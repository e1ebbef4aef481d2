"""LAKSA's stability-derivative aerodynamic model.

Each coefficient ``C`` in (CX, CY, CZ, Cl, Cm, Cn), body axes, is

    C = C0(a) + Cbeta(a) beta + Cp(a) p~ + Cq(a) q~ + Cr(a) r~
        + Cda(a) delta_a + Cde(a) delta_e + Cdr(a) delta_r,

each group ``C.(a) = a2 a**2 + a1 a + a0`` a quadratic in the angle of attack ``a``.
Forces and moments about the centre of mass, dimensionless with ``m g`` and
``m g L``, are

    f = mu V**2 (CX, CY, CZ),   m = mu V**2 (b Cl, c Cm, b Cn).

The body rates are normalised either with a constant reference speed ``vt``
(``full=False``, LAKSA's default: ``p~ = b p/(2 vt)``, ``q~ = c q/vt``,
``r~ = b r/(2 vt)``) or with the airspeed ``V`` (``full=True``:
``p~ = b p/(2V)``, ``q~ = c q/(2V)``, ``r~ = b r/(2V)``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca

COEFFICIENTS = ("CX", "CY", "CZ", "Cl", "Cm", "Cn")
GROUPS = ("bias", "beta", "p", "q", "r", "delta_a", "delta_e", "delta_r")


@dataclass(frozen=True)
class AeroTable:
    """Quadratic-in-alpha coefficient table, ``rows[C][group] = (a2, a1, a0)``."""

    rows: Mapping[str, Mapping[str, tuple]]

    def coefficient(self, name: str, alpha: ca.SX, inputs: Mapping[str, ca.SX]) -> ca.SX:
        """Evaluate coefficient ``name`` for ``alpha`` and group inputs."""
        total = 0
        for group in GROUPS:
            a2, a1, a0 = self.rows.get(name, {}).get(group, (0, 0, 0))
            poly = (a2 * alpha + a1) * alpha + a0
            total = total + (poly if group == "bias" else poly * inputs[group])
        return total


def table_from_derivatives(entries: Mapping[tuple[str, str, int], ca.SX]) -> AeroTable:
    """Build a table from ``{(coefficient, group, power): value}``.

    ``power`` is the power of alpha (0, 1 or 2), e.g. ``("CX", "bias", 1)`` is
    ``CX_alpha``.
    """
    rows: dict[str, dict[str, list]] = {c: {g: [0, 0, 0] for g in GROUPS} for c in COEFFICIENTS}
    for (coef, group, power), value in entries.items():
        if coef not in COEFFICIENTS or group not in GROUPS or power not in (0, 1, 2):
            raise KeyError(f"invalid aero table entry {(coef, group, power)}")
        rows[coef][group][2 - power] = rows[coef][group][2 - power] + value
    return AeroTable({c: {g: tuple(v) for g, v in r.items()} for c, r in rows.items()})


#: LAKSA's stability and control derivatives by short name, and their table slots
LAKSA_SLOTS: dict[str, tuple[str, str, int]] = {
    "Cx0": ("CX", "bias", 0),
    "Cxalpha": ("CX", "bias", 1),
    "Cybeta": ("CY", "beta", 0),
    "Cydelta_r": ("CY", "delta_r", 0),
    "Cz0": ("CZ", "bias", 0),
    "Czalpha": ("CZ", "bias", 1),
    "Clbeta": ("Cl", "beta", 0),
    "Clp": ("Cl", "p", 0),
    "Cldelta_a": ("Cl", "delta_a", 0),
    "Cldelta_r": ("Cl", "delta_r", 0),
    "Cm0": ("Cm", "bias", 0),
    "Cmalpha": ("Cm", "bias", 1),
    "Cmq": ("Cm", "q", 0),
    "Cmdelta_e": ("Cm", "delta_e", 0),
    "Cnbeta": ("Cn", "beta", 0),
    "Cnr": ("Cn", "r", 0),
    "Cndelta_r": ("Cn", "delta_r", 0),
}


def laksa_table(derivatives: Mapping[str, ca.SX], *, cy_rudder_in_elevator_slot: bool = True) -> AeroTable:
    """LAKSA's constant-derivative table from its derivatives by short name (those of
    :data:`LAKSA_SLOTS`; missing control derivatives are zero).

    ``cy_rudder_in_elevator_slot``: LAKSA puts ``Cydelta_r`` in the ``delta_e`` slot of
    the CY row (its quirk); ``False`` puts it in the ``delta_r`` slot.
    """
    entries = {}
    for short, value in derivatives.items():
        coef, group, power = LAKSA_SLOTS[short]
        if short == "Cydelta_r" and cy_rudder_in_elevator_slot:
            group = "delta_e"
        entries[(coef, group, power)] = value
    return table_from_derivatives(entries)


@dataclass(frozen=True)
class AeroResult:
    """Aerodynamic force and moment (body axes) and the flow angles."""

    force: ca.SX
    moment: ca.SX
    alpha: ca.SX
    beta: ca.SX
    airspeed_squared: ca.SX


def flow_angles(v_air: ca.SX, *, atan2_alpha: bool = False) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Angle of attack, sideslip and squared airspeed from the body-axes airspeed.

    LAKSA uses the one-argument ``atan(vz/vx)`` (``atan2_alpha=False``); an exactly zero
    airspeed gives zero angles.
    """
    V2 = ca.dot(v_air, v_air)
    has_flow = V2 > 0
    safe_V2 = ca.if_else(has_flow, V2, 1.0)
    V = ca.sqrt(safe_V2)
    vx_safe = ca.if_else(has_flow, v_air[0], 1.0)
    if atan2_alpha:
        alpha = ca.atan2(v_air[2], vx_safe)
    else:
        alpha = ca.atan(v_air[2] / vx_safe)
    alpha = ca.if_else(has_flow, alpha, 0.0)
    beta = ca.if_else(has_flow, ca.asin(v_air[1] / V), 0.0)
    return alpha, beta, V2


def aerodynamics(
    table: AeroTable,
    v_air: ca.SX,
    omega: ca.SX,
    *,
    mu: ca.SX,
    span: ca.SX,
    chord: ca.SX,
    reference_speed: ca.SX,
    deflections: Mapping[str, ca.SX] | None = None,
    full: bool = False,
    atan2_alpha: bool = False,
) -> AeroResult:
    """Force and moment about G of the stability-derivative model (dimensionless).

    Parameters
    ----------
    table
        Coefficient table.
    v_air
        Air-relative velocity of G in body axes (``v_G - R_BE v_wind``).
    omega
        Body angular velocity in body axes.
    mu
        ``rho S L / (2 m)``.
    span, chord
        ``b/L`` and ``c/L``.
    reference_speed
        ``V_T / sqrt(g L)`` (used when ``full`` is false).
    deflections
        ``delta_a``, ``delta_e``, ``delta_r`` (missing ones are zero).
    full
        Normalise the rates with the airspeed (LAKSA ``Full = 1``).
    atan2_alpha
        Use ``atan2`` for alpha instead of LAKSA's ``atan``.
    """
    alpha, beta, V2 = flow_angles(v_air, atan2_alpha=atan2_alpha)
    if full:
        V = ca.sqrt(ca.if_else(V2 > 0, V2, 1.0))
        pt = span * omega[0] / (2 * V)
        qt = chord * omega[1] / (2 * V)
        rt = span * omega[2] / (2 * V)
    else:
        pt = span * omega[0] / (2 * reference_speed)
        qt = chord * omega[1] / reference_speed
        rt = span * omega[2] / (2 * reference_speed)
    d = {"delta_a": 0, "delta_e": 0, "delta_r": 0}
    d.update(deflections or {})
    inputs = {"beta": beta, "p": pt, "q": qt, "r": rt, **d}
    C = {name: table.coefficient(name, alpha, inputs) for name in COEFFICIENTS}
    q_dyn = mu * V2
    force = q_dyn * ca.vertcat(C["CX"], C["CY"], C["CZ"])
    moment = q_dyn * ca.vertcat(span * C["Cl"], chord * C["Cm"], span * C["Cn"])
    return AeroResult(force=force, moment=moment, alpha=alpha, beta=beta, airspeed_squared=V2)

"""KiteFlex states from a prescribed flight path (for optimal-control cold starts).

Given the kite's positions at equally spaced times over one period, the tether is taken
straight (every rod along the anchor-to-kite direction, the length held at the nominal
``L0``) and the kite is oriented as a flying wing on that path: nose into the relative
air (``x_K`` along the air-relative velocity, pitched up by a chosen angle of attack),
belly towards the anchor (``z_K`` the anchor direction orthogonal to ``x_K``). The
generalised coordinates follow by inverting the kinematics, their rates by spectral
differentiation of the periodic series. The result is kinematically consistent but not
a solution of the dynamics; the OCP's homotopy makes it one.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..mechanics.periodic_paths import periodic_derivative
from ..mechanics.rotations import euler_321
from ..model import Model
from .kite_flex import tether_frame


def _unwrap_winding(values: np.ndarray) -> tuple[np.ndarray, int]:
    """Unwrapped angle series and its number of whole turns over the period."""
    un = np.unwrap(values)
    # change over the period: the samples' change plus the closing step back to sample 0
    total = (un[-1] - un[0]) + np.angle(np.exp(1j * (un[0] - un[-1])))
    turns = int(round(total / (2 * np.pi)))
    return un, turns


def states_on_path(
    model: Model,
    p: np.ndarray,
    positions: np.ndarray,
    period: float,
    angle_of_attack: float | np.ndarray = 0.0,
    *,
    rotor_speed: float = 0.0,
    roll: np.ndarray | None = None,
    controls: np.ndarray | None = None,
) -> tuple[np.ndarray, dict[str, int]]:
    """KiteFlex states along a periodic path.

    Parameters
    ----------
    model, p
        A KiteFlex build and its parameters.
    positions
        Dimensionless kite positions (Earth axes, anchor at the origin), shape ``(M, 3)``,
        at times ``k period / M``; the path is closed (sample ``M`` would be sample 0).
    period
        Dimensionless period.
    angle_of_attack
        Pitch of the nose above the air-relative velocity (rad): one value, or one per
        sample.
    rotor_speed
        Dimensionless spin rate (``lambda_i_dot``, in units of ``1/sqrt(L0/g)``) given to
        every rotor at every sample; 0 (default): rotors at rest. A build without rotors
        accepts only 0.
    roll
        Bank of the wing about the air-relative velocity at each sample (rad, shape
        ``(M,)``; default none): the lift turned from the anchor direction, as a point
        mass's roll angle turns it.
    controls
        The model's (dimensionless) control vector at each sample, shape
        ``(M, n_controls)`` (default zeros): a reeling tether's length and speed enter the
        kite velocity the attitude is aligned with.

    Returns
    -------
    Y
        States, shape ``(M, n_states)``.
    windings
        Whole turns of each angle that winds over the period (``{"psi": 1}`` for a loop
        with the tether-frame attitude).
    """
    if model.name != "kite_flex":
        raise ValueError(f"states_on_path is for KiteFlex models, got '{model.name}'")
    if rotor_speed and not model.options["rotors"]:
        raise ValueError("rotor_speed given for a KiteFlex build without rotors")
    N = model.options["n_rods"]
    nq = 2 * N + 3
    M = positions.shape[0]
    r = np.asarray(positions, float)
    e = -r / np.linalg.norm(r, axis=1, keepdims=True)  # rod direction (towards the anchor)
    gamma = np.arcsin(np.clip(e[:, 2], -1, 1))
    varphi = np.unwrap(np.arctan2(e[:, 1], e[:, 0]))
    gamma_d = periodic_derivative(gamma, period)
    varphi_d = periodic_derivative(varphi, period)

    def assemble(att: np.ndarray, att_d: np.ndarray) -> np.ndarray:
        Y = np.zeros((M, model.n_states))
        Y[:, :N] = gamma[:, None]
        Y[:, N : 2 * N] = varphi[:, None]
        Y[:, 2 * N : nq] = att
        Y[:, nq : nq + N] = gamma_d[:, None]
        Y[:, nq + N : nq + 2 * N] = varphi_d[:, None]
        Y[:, nq + 2 * N : 2 * nq] = att_d
        return Y

    # provisional states (attitude zero) give the kite velocity and the wind at it
    Y0 = assemble(np.zeros((M, 3)), np.zeros((M, 3)))
    U = np.zeros((M, model.n_controls)) if controls is None else np.asarray(controls, float)
    aoa = np.broadcast_to(np.asarray(angle_of_attack, float), (M,))
    bank = np.zeros(M) if roll is None else np.asarray(roll, float)
    names = model.output_names
    out_fn = model.output_function
    iv, iw = names.index("velocity_kite"), names.index("wind_kite")
    frames = model.options.get("attitude", "earth")
    dt = period / M
    att = np.zeros((M, 3))
    for k in range(M):
        outs = out_fn(k * dt, Y0[k], U[k], p)
        v, w = np.asarray(outs[iv]).ravel(), np.asarray(outs[iw]).ravel()
        x = v - w
        x /= np.linalg.norm(x)
        down = e[k] - np.dot(e[k], x) * x
        z = down / np.linalg.norm(down)
        if bank[k]:  # lift (-z) turned about the air-relative velocity x by the bank
            z = np.cos(bank[k]) * z - np.sin(bank[k]) * np.cross(x, z)
        ca_, sa = np.cos(aoa[k]), np.sin(aoa[k])
        x, z = ca_ * x - sa * z, sa * x + ca_ * z  # nose up by the angle of attack
        R_KE = np.vstack([x, np.cross(z, x), z])
        R_rel = R_KE if frames == "earth" else R_KE @ np.asarray(ca.DM(tether_frame(gamma[k], varphi[k]))).T
        psi, theta, phi = np.asarray(ca.DM(euler_321(ca.DM(R_rel)))).ravel()
        att[k] = (theta, psi, phi)
    windings = {}
    att_d = np.zeros_like(att)
    for j, name in enumerate(("theta", "psi", "phi")):
        un, turns = _unwrap_winding(att[:, j])
        att[:, j] = un
        if turns:
            windings[name] = turns
        att_d[:, j] = periodic_derivative(un, period, 2 * np.pi * turns)
    Y = assemble(att, att_d)
    Y[:, 2 * nq :] = rotor_speed  # rotor spin rates, relative to the kite
    return Y, windings


def states_from_point_mass(
    model: Model, p: np.ndarray, signals: dict[str, np.ndarray], period: float, start
) -> tuple[np.ndarray, dict[str, int]]:
    """KiteFlex states along a point-mass optimum of the same wing and tether (a
    reduced-model cold start, :mod:`laksa_ocp.ocp.reduced_start`).

    ``signals``: the point mass's SI series at ``k period / M`` (``position``,
    ``reel_out``, ``reel_out_rate``, ``lift_coefficient``, ``roll_angle``). The rods
    point at the kite, reeled as the point mass's tether; the wing flies at the angle
    of attack of its lift coefficient (``start.lift_curve``: ``C_L = a + b alpha``),
    banked by its roll angle.
    """
    length = model.reference_scales(p)[0]
    U = np.zeros((len(signals["position"]), model.n_controls))
    for name in ("reel_out", "reel_out_rate"):
        q = model.controls[model.control_index(name)].quantity
        U[:, model.control_index(name)] = signals[name] / model.si_factor(q, p)
    a, b = start.lift_curve
    alpha = (np.asarray(signals["lift_coefficient"], float) - a) / b
    return states_on_path(
        model, p, signals["position"] / length, period, alpha, roll=signals["roll_angle"], controls=U
    )

"""KiteElastic: kites and drones linked by elastic, lumped-mass tethers (LAKSA's KiteElastic).

Each vehicle is a rigid body (Newton-Euler in body axes, Euler angles roll-pitch-yaw) with
LAKSA's stability-derivative aerodynamics; each tether is a chain of point masses joined by
tension-only Kelvin-Voigt spring-dampers, with isotropic quadratic drag and gravity on the
masses. The topology (number of kites, which points each tether links, number of masses)
comes from a configuration file (:mod:`laksa_ocp.dynamics.kite_elastic_config`).

State (LAKSA's order and scaling, length ``L0``, time ``sqrt(L0/g)``, force ``m_1 g``)::

    y = [kite 1 (12) | ... | kite N (12) | mass positions (3 M) | mass velocities (3 M)]
    kite block = [x y z (Earth), u v w (body), phi theta psi, p q r (body)]

masses ordered tether by tether, from the lower end up. Controls: per kite the aileron,
rudder and elevator deflections; per tether the ratio ``lambda`` of its natural length
to ``L00`` and its rate (LAKSA's ``seda = (n + 1) L0 / (lambda L00)``).

Reference: G. Sanchez-Arriaga, I. Serrano-Iglesias, J. Leuthold, M. Diehl, "Modeling and
natural mode analysis of tethered multi-aircraft systems", J. Guid. Control Dyn. 44(6)
(2021), doi:10.2514/1.G005075.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import casadi as ca

from ..docstrings import fill
from ..exceptions import ModelError
from ..mechanics import aero as aero_mod
from ..mechanics.drawing import wing_outline_output
from ..mechanics.rotations import rot_x, rot_y, rot_z
from ..mechanics.tether import SLACK_RULES, spring_damper_tension
from ..mechanics.wind import WIND_TYPES
from ..model import Model, Variable
from ..model_builder import ModelBuilder, build_options, gravity_scales
from ..options import check, option
from .kite_elastic_config import Configuration, TetherLink, Topology, initial_guess
from .rigid_kite import environment_groups, inertia_tensor, kite_aerodynamics, wind_field

CITATION = (
    "G. Sanchez-Arriaga, I. Serrano-Iglesias, J. Leuthold, M. Diehl, Modeling and natural mode "
    "analysis of tethered multi-aircraft systems, J. Guid. Control Dyn. 44(6) (2021), "
    "doi:10.2514/1.G005075"
)

KITE_STATES = ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")
_KITE_QUANTITIES = ("length",) * 3 + ("velocity",) * 3 + ("angle",) * 3 + ("angular_velocity",) * 3
_KITE_TEXT = (
    "x_E of G",
    "y_E of G",
    "z_E of G (down)",
    "velocity of G along x_B",
    "velocity of G along y_B",
    "velocity of G along z_B",
    "roll angle",
    "pitch angle",
    "yaw angle",
    "roll rate (body)",
    "pitch rate (body)",
    "yaw rate (body)",
)


@dataclass(frozen=True)
class KiteElasticOptions:
    """Build options of :func:`kite_elastic`.

    Attributes
    ----------
    configuration
        Bundled configuration name (``models/kite_elastic/<name>.toml``) or path of a
        configuration file; it fixes the structure (and the default trim guess).
    wind
        ``"uniform"`` (LAKSA ``Env.Type = 0``) or ``"shear_gust"`` (``Env.Type = 1``).
    slack_rule
        Segment tension rule (:mod:`laksa_ocp.mechanics.tether`); ``"laksa"``: the whole
        spring-damper force vanishes when the segment is not stretched, a stretched
        segment may push.
    atan2_alpha
        Use ``atan2`` for the angle of attack instead of LAKSA's ``atan``.
    laksa_cy_slot
        LAKSA multiplies ``Cydelta_r`` by the elevator deflection; ``False`` by the rudder's.
    laksa_length_rate_sign
        LAKSA's control law feeds the damper the opposite of the true rate of
        ``seda = (n + 1) L0 / L``; ``True`` reproduces that (the model then uses
        ``+seda0 lambda_dot / lambda**2``), ``False`` (default) the exact derivative.
        Irrelevant for constant tether lengths (all LAKSA reference cases).
    drag_regularization
        ``eps`` in ``|v_A| = sqrt(v_A . v_A + eps**2)`` of the mass drag (finite AD
        derivative at zero airspeed; changes values by ``< eps**2/|v_A|``).
    min_altitude
        Floor of the altitude in the ``shear_gust`` wind law (``None``: LAKSA, no floor).
    """

    configuration: str = "train_10"
    wind: str = option("uniform", choices=WIND_TYPES)
    slack_rule: str = option("laksa", choices=SLACK_RULES)
    atan2_alpha: bool = False
    laksa_cy_slot: bool = True
    laksa_length_rate_sign: bool = False
    drag_regularization: float = option(1e-12, minimum=0.0)
    min_altitude: float | None = None

    def __post_init__(self) -> None:
        check(self)


def mass_weights(n: int) -> list[float]:
    """Share of a tether's mass and drag carried by each of its ``n`` lumped masses."""
    if n <= 0:
        return []
    if n == 1:
        return [1.0]
    if n == 2:
        return [0.5, 0.5]
    end, inner = 1.5 / (n + 1), 1.0 / (n + 1)
    return [end] + [inner] * (n - 2) + [end]


def state_names(topology: Topology) -> list[str]:
    """LAKSA-ordered state names: ``kite3_theta``, ``tether5_mass2_x``, ``tether5_mass2_vx``."""
    names = [f"kite{k}_{s}" for k in range(1, topology.n_kites + 1) for s in KITE_STATES]
    masses = [
        f"tether{j}_mass{m}" for j, t in enumerate(topology.tethers, start=1) for m in range(1, t.masses + 1)
    ]
    names += [f"{m}_{a}" for m in masses for a in "xyz"]
    names += [f"{m}_v{a}" for m in masses for a in "xyz"]
    return names


def dimensionless_groups(p: dict[str, ca.SX], topology: Topology) -> dict[str, object]:
    """LAKSA's dimensionless parameters (``Fun_PND_KE``) from the SI ones."""
    g = p["environment.gravity"]
    L0 = p["reference.length"]
    m1 = p["kite_1.mass"]
    rho = p["environment.air_density"]
    v_ref = ca.sqrt(g * L0)
    d: dict[str, object] = {
        **environment_groups(p, L0),
        "alpha_w": p["environment.shear_exponent"],
        "eps_w": p["environment.gust_amplitude"],
    }
    kites = []
    for k in range(1, topology.n_kites + 1):
        q = lambda key, k=k: p[f"kite_{k}.{key}"]  # noqa: E731
        s = m1 * L0**2
        kites.append(
            {
                "mu": rho * q("area") * L0 / (2 * m1),
                "sigma": q("mass") / m1,
                "c": q("chord") / L0,
                "b": q("span") / L0,
                "ixx": q("Ix") / s,
                "iyy": q("Iy") / s,
                "izz": q("Iz") / s,
                "ixz": q("Ixz") / s,
                "vt": q("reference_speed") / v_ref,
            }
        )
    tethers = []
    for j, t in enumerate(topology.tethers, start=1):
        q = lambda key, j=j: p[f"tether_{j}.{key}"]  # noqa: E731
        area = math.pi * q("diameter") ** 2 / 4
        L00 = q("natural_length")
        w = mass_weights(t.masses)
        Sigma0 = q("density") * area * L00 / m1
        Xi0 = 0.5 * rho * (L00 * q("diameter")) * L0 * q("drag_coefficient") / m1
        tethers.append(
            {
                "nu": q("young_modulus") * area / (m1 * g),
                "ft": q("damping_time") * ca.sqrt(g / L0),
                "seda0": (t.masses + 1) * L0 / L00,
                "sigma": [wi * Sigma0 for wi in w],
                "xi": [wi * Xi0 for wi in w],
                "down": ca.vertcat(q("down_x"), q("down_y"), q("down_z")) / L0,
                "up": ca.vertcat(q("up_x"), q("up_y"), q("up_z")) / L0,
            }
        )
    d["kites"] = kites
    d["tethers"] = tethers
    return d


def _aero_table(p: dict[str, ca.SX], k: int, options: KiteElasticOptions) -> aero_mod.AeroTable:
    return aero_mod.laksa_table(
        {n: p[f"kite_{k}.{n}"] for n in aero_mod.LAKSA_SLOTS},
        cy_rudder_in_elevator_slot=options.laksa_cy_slot,
    )


def _controls(topology: Topology) -> tuple[Variable, ...]:
    out = []
    for k in range(1, topology.n_kites + 1):
        out += [
            Variable(f"kite{k}_delta_a", "angle", f"aileron deflection of kite {k}"),
            Variable(f"kite{k}_delta_r", "angle", f"rudder deflection of kite {k}"),
            Variable(f"kite{k}_delta_e", "angle", f"elevator deflection of kite {k}"),
        ]
    for j in range(1, topology.n_tethers + 1):
        out += [
            Variable(f"tether{j}_length_ratio", "dimensionless", f"natural length of tether {j} / L00"),
            Variable(
                f"tether{j}_length_ratio_rate",
                "rate",
                f"d/dt of the length ratio of tether {j}",
                derivative_of=f"tether{j}_length_ratio",
            ),
        ]
    return tuple(out)


def _inverse_inertia_times(k: dict, vec: ca.SX) -> ca.SX:
    """``iota^-1 vec`` for the LAKSA tensor ``[[ixx, 0, ixz], [0, iyy, 0], [ixz, 0, izz]]``."""
    det = k["ixx"] * k["izz"] - k["ixz"] ** 2
    return ca.vertcat(
        (k["izz"] * vec[0] - k["ixz"] * vec[2]) / det,
        vec[1] / k["iyy"],
        (k["ixx"] * vec[2] - k["ixz"] * vec[0]) / det,
    )


def _inertia_times(k: dict, vec: ca.SX) -> ca.SX:
    return ca.vertcat(
        k["ixx"] * vec[0] + k["ixz"] * vec[2],
        k["iyy"] * vec[1],
        k["ixz"] * vec[0] + k["izz"] * vec[2],
    )


def _kites(y: ca.SX, NK: int) -> list[dict]:
    """Position, velocity, attitude and rates of every kite, with zero load sums."""
    K = []
    for k in range(NK):
        b = 12 * k
        r, v, ang, w = y[b : b + 3], y[b + 3 : b + 6], y[b + 6 : b + 9], y[b + 9 : b + 12]
        phi, theta, psi = ang[0], ang[1], ang[2]
        R = rot_x(phi) @ rot_y(theta) @ rot_z(psi)  # Earth -> body
        K.append({"r": r, "v": v, "phi": phi, "theta": theta, "w": w, "R": R})
        for load in ("F", "M", "TU", "TD"):
            K[k][load] = ca.SX.zeros(3)
    return K


def _tethers(u: ca.SX, d: dict, topo: Topology, K: list, rM: list, vM: list, fM: list, options) -> tuple:
    """Tension-only Kelvin-Voigt segments of every tether: adds their forces to the
    kites (``F``, ``M``, ``TU``, ``TD``) and to the masses ``fM``; returns the tensions
    and strains per tether and the elastic energy."""
    NK = topo.n_kites
    offsets = topo.mass_offsets()
    tether_out = []
    elastic_energy = 0
    for j, link in enumerate(topo.tethers):
        td = d["tethers"][j]
        lam = u[3 * NK + 2 * j]
        lam_dot = u[3 * NK + 2 * j + 1]
        seda = td["seda0"] / lam
        sign = 1.0 if options.laksa_length_rate_sign else -1.0
        seda_dot = sign * td["seda0"] * lam_dot / lam**2

        def kite_node(kite: int, g: ca.SX) -> tuple:
            kk = K[kite - 1]
            RT = kk["R"].T
            return kk["r"] + RT @ g, RT @ (kk["v"] + ca.cross(kk["w"], g))

        nodes = []  # (kind, index, offset, r, v)
        if link.down == 0:
            nodes.append(("ground", 0, None, ca.SX.zeros(3), ca.SX.zeros(3)))
        else:
            nodes.append(("kite", link.down, td["down"], *kite_node(link.down, td["down"])))
        for m in range(link.masses):
            i = offsets[j] + m
            nodes.append(("mass", i, None, rM[i], vM[i]))
        nodes.append(("kite", link.up, td["up"], *kite_node(link.up, td["up"])))
        tensions, strains = [], []
        for s in range(len(nodes) - 1):
            lo, hi = nodes[s], nodes[s + 1]
            delta = hi[3] - lo[3]
            dist = ca.norm_2(delta)
            eps = seda * dist - 1
            eps_dot = seda * ca.dot(delta, hi[4] - lo[4]) / dist + seda_dot * dist
            T = spring_damper_tension(eps, eps_dot, td["nu"], td["ft"], rule=options.slack_rule)
            F = T * delta / dist  # on the lower node; minus on the upper node
            tensions.append(T)
            strains.append(eps)
            elastic_energy = elastic_energy + ca.if_else(eps > 0, td["nu"] * eps**2 / (2 * seda), 0)
            for node, force, end in ((lo, F, "TD"), (hi, -F, "TU")):
                kind, idx, g = node[0], node[1], node[2]
                if kind == "mass":
                    fM[idx] = fM[idx] + force
                elif kind == "kite":
                    kk = K[idx - 1]
                    FB = kk["R"] @ force
                    kk["F"] = kk["F"] + FB
                    kk["M"] = kk["M"] + ca.cross(g, FB)
                    kk[end] = kk[end] + FB
        tether_out.append((ca.vertcat(*tensions), ca.vertcat(*strains), ca.vertcat(*[nd[3] for nd in nodes])))
    return tether_out, elastic_energy


def _kite_equations(p: dict, d: dict, K: list, u: ca.SX, wind_at, options) -> tuple[list, list]:
    """Aerodynamics and Newton-Euler of every kite: ``(explicit, implicit)`` rows."""
    ez = ca.vertcat(0, 0, 1)
    dK, fK = [], []
    for k, kk in enumerate(K):
        kd = d["kites"][k]
        R, v, w = kk["R"], kk["v"], kk["w"]
        v_air = v - R @ wind_at(kk["r"])
        ctrl = {"delta_a": u[3 * k], "delta_r": u[3 * k + 1], "delta_e": u[3 * k + 2]}
        aero = kite_aerodynamics(
            _aero_table(p, k + 1, options),
            v_air,
            w,
            kd,
            deflections=ctrl,
            full=False,
            atan2_alpha=options.atan2_alpha,
        )
        kk["aero"] = aero
        phi, theta = kk["phi"], kk["theta"]
        sp, cp = ca.sin(phi), ca.cos(phi)
        qs = w[1] * sp + w[2] * cp
        euler_dot = ca.vertcat(w[0] + qs * ca.tan(theta), w[1] * cp - w[2] * sp, qs / ca.cos(theta))
        force = aero.force + kk["F"]
        moment = aero.moment + kk["M"]
        gyro = moment - ca.cross(w, _inertia_times(kd, w))
        v_dot = R @ ez + force / kd["sigma"] - ca.cross(w, v)
        w_dot = _inverse_inertia_times(kd, gyro)
        r_dot = R.T @ v
        dK.append(ca.vertcat(r_dot, v_dot, euler_dot, w_dot))
        fK.append(ca.vertcat(r_dot, kd["sigma"] * (R @ ez - ca.cross(w, v)) + force, euler_dot, gyro))
    return dK, fK


def _mass_matrix(d: dict, NK: int, NM: int, sig_m: list) -> ca.SX:
    """``E`` of the implicit form: identity, kite masses and inertias, tether masses."""
    E_blocks = []
    for k in range(NK):
        kd = d["kites"][k]
        iota = inertia_tensor(kd["ixx"], kd["iyy"], kd["izz"], kd["ixz"])
        E_blocks += [ca.SX.eye(3), kd["sigma"] * ca.SX.eye(3), ca.SX.eye(3), iota]
    E_blocks += [ca.SX.eye(3 * NM)] if NM else []
    E_blocks += [ca.diag(ca.vertcat(*[ca.vertcat(s, s, s) for s in sig_m]))] if NM else []
    return ca.diagcat(*E_blocks)


def _kite_outputs(k: int, kk: dict, y: ca.SX, p: dict, d: dict) -> list[tuple]:
    a = kk["aero"]
    n, i = f"kite{k + 1}", k + 1
    TU = kk["TU"]
    return [
        (f"{n}_position", "length", f"G of kite {i}, Earth axes", kk["r"]),
        wing_outline_output(
            kk["r"],
            kk["R"],
            d["kites"][k]["b"],
            d["kites"][k]["c"],
            p[f"kite_{i}.height"] / p["reference.length"],
            p[f"kite_{i}.tip_height"] / p["reference.length"],
            name=f"{n}_wing_outline",
            what=f"kite {i}",
        ),
        (f"{n}_velocity", "velocity", f"velocity of G of kite {i}, Earth axes", kk["R"].T @ kk["v"]),
        (f"{n}_euler_angles", "angle", f"roll, pitch, yaw of kite {i}", y[12 * k + 6 : 12 * k + 9]),
        (f"{n}_alpha", "angle", f"angle of attack of kite {i}", a.alpha),
        (f"{n}_beta", "angle", f"sideslip angle of kite {i}", a.beta),
        (f"{n}_airspeed", "velocity", f"airspeed of kite {i}", ca.sqrt(a.airspeed_squared)),
        (f"{n}_aero_force", "force", f"aerodynamic force on kite {i}, body axes", a.force),
        (f"{n}_aero_moment", "moment", f"aerodynamic moment about G of kite {i}, body axes", a.moment),
        (f"{n}_tether_force", "force", f"sum of tether forces on kite {i}, body axes", kk["F"]),
        (
            f"{n}_tether_moment",
            "moment",
            f"moment about G of the tether forces on kite {i}, body axes",
            kk["M"],
        ),
        (
            f"{n}_force_from_below",
            "force",
            f"force of the tethers whose upper end is on kite {i} (LAKSA T_U), body axes",
            TU,
        ),
        (
            f"{n}_force_from_above",
            "force",
            f"force of the tethers whose lower end is on kite {i} (LAKSA T_D), body axes",
            kk["TD"],
        ),
        (f"{n}_tension", "force", f"LAKSA's tension indicator |T_U|/2 of kite {i}", ca.norm_2(TU) / 2),
    ]


@fill
def kite_elastic(
    options: KiteElasticOptions | None = None, *, configuration_object: Configuration | None = None, **kwargs
) -> Model:
    """Build the KiteElastic model of a configuration.

    Parameters
    ----------
    %(build_options)s
    configuration_object
        The structure and parameter values, e.g. read by
        :func:`laksa_ocp.inputs.kite_elastic.read_configuration` or made in code by
        :func:`~laksa_ocp.dynamics.kite_elastic_config.laksa_train`.
        (:func:`laksa_ocp.build_model` reads ``options.configuration`` for you.)

    Returns
    -------
    Model
        States in LAKSA's order (see the module docstring), controls per kite
        ``kite<k>_delta_{a,r,e}`` and per tether ``tether<j>_length_ratio`` (+ rate),
        parameters ``reference.*``, ``environment.*``, ``kite_<k>.*``, ``tether_<j>.*``.
    """
    options = build_options(KiteElasticOptions, options, kwargs)
    if configuration_object is None:
        raise ModelError(
            "kite_elastic needs its configuration: pass configuration_object (a Configuration), "
            "or build it by name with laksa_ocp.build_model('kite_elastic', configuration=...)"
        )
    cfg = configuration_object
    topo = cfg.topology
    NK, NT, NM = topo.n_kites, topo.n_tethers, topo.n_masses
    b = ModelBuilder(
        "kite_elastic",
        states=_state_variables(topo),
        controls=_controls(topo),
        parameters=cfg.specs,
        citation=CITATION,
    )
    y, u, p = b.y, b.u, b.p
    d = dimensionless_groups(p, topo)
    ez = ca.vertcat(0, 0, 1)

    wind_at = wind_field(options.wind, b.t, p, d, options.min_altitude)

    # --- kinematics, tether forces, kite equations -------------------------------------
    K = _kites(y, NK)
    rM = [y[12 * NK + 3 * m : 12 * NK + 3 * m + 3] for m in range(NM)]
    vM = [y[12 * NK + 3 * NM + 3 * m : 12 * NK + 3 * NM + 3 * m + 3] for m in range(NM)]
    fM = [ca.SX.zeros(3) for _ in range(NM)]
    tether_out, elastic_energy = _tethers(u, d, topo, K, rM, vM, fM, options)
    dK, fK = _kite_equations(p, d, K, u, wind_at, options)

    # --- lumped masses: gravity, drag, segment forces -----------------------------------
    sig_m, xi_m = [], []
    for td in d["tethers"]:
        sig_m += td["sigma"]
        xi_m += td["xi"]
    eps_reg = options.drag_regularization
    aM, fMass = [], []
    for m in range(NM):
        va = vM[m] - wind_at(rM[m])
        speed = ca.sqrt(ca.dot(va, va) + eps_reg**2)
        f = sig_m[m] * ez - xi_m[m] * speed * va + fM[m]
        aM.append(f / sig_m[m])
        fMass.append(f)

    # --- energies and outputs --------------------------------------------------------------
    kinetic = 0
    potential = elastic_energy
    for kk, kd in zip(K, d["kites"], strict=True):
        kinetic = (
            kinetic
            + 0.5 * kd["sigma"] * ca.dot(kk["v"], kk["v"])
            + 0.5 * ca.dot(kk["w"], _inertia_times(kd, kk["w"]))
        )
        potential = potential - kd["sigma"] * kk["r"][2]
    for m in range(NM):
        kinetic = kinetic + 0.5 * sig_m[m] * ca.dot(vM[m], vM[m])
        potential = potential - sig_m[m] * rM[m][2]

    heights = [-kk["r"][2] for kk in K] + [-r[2] for r in rM]
    b.output(
        "altitude",
        "length",
        "lowest altitude of any kite centre of mass or tether mass",
        ca.mmin(ca.vertcat(*heights)),
    )
    for k, kk in enumerate(K):
        b.outputs(_kite_outputs(k, kk, y, p, d))
    for j, (tens, strains, points) in enumerate(tether_out, start=1):
        b.output(f"tether{j}_nodes", "length", f"nodes of tether {j}, lower end first, Earth axes", points)
        b.output(f"tether{j}_tensions", "force", f"segment tensions of tether {j}, lower end first", tens)
        b.output(
            f"tether{j}_strains", "dimensionless", f"segment strains of tether {j}, lower end first", strains
        )
    ground_tension, ground_power, power = 0, 0, 0
    for j, (link, (tens, _, _)) in enumerate(zip(topo.tethers, tether_out, strict=True)):
        # every tether is reeled at its lower end (a ground winch or one on the kite below)
        reel_speed = u[3 * NK + 2 * j + 1] * (link.masses + 1) / d["tethers"][j]["seda0"]
        power = power + tens[0] * reel_speed
        if link.down == 0:
            ground_tension = ground_tension + tens[0]
            ground_power = ground_power + tens[0] * reel_speed
    b.output("ground_tension", "force", "sum of the ground tethers' tensions at the ground", ground_tension)
    b.output(
        "ground_winch_power",
        "power",
        "mechanical power of the ground winches: ground tension x reel-out speed, summed",
        ground_power,
    )
    b.output(
        "winch_power",
        "power",
        "mechanical power of every winch (each tether reeled at its lower end), summed",
        power,
    )
    b.output("kinetic_energy", "energy", "kinetic energy of kites and tether masses", kinetic)
    b.output("potential_energy", "energy", "gravitational plus elastic potential energy", potential)

    opts = asdict(options)
    opts["configuration"] = cfg.file or "<in code>"
    opts["n_kites"] = NK
    opts["tethers"] = tuple((tl.down, tl.up, tl.masses) for tl in topo.tethers)
    return b.build(
        ode=ca.vertcat(*dK, *vM, *aM),
        implicit=(_mass_matrix(d, NK, NM, sig_m), ca.vertcat(*fK, *vM, *fMass)),
        energy=(kinetic, potential),
        scales=gravity_scales(p["reference.length"], p["environment.gravity"], p["kite_1.mass"]),
        nominal_controls={f"tether{j}_length_ratio": 1.0 for j in range(1, NT + 1)},
        trim_guess=initial_guess(topo, dict(cfg.values)),
        trim_presolve=laksa_equilibrium_unknowns(topo),
        options=opts,
    )


def laksa_equilibrium_unknowns(topo: Topology) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """LAKSA's equilibrium unknowns and equations (``Equilibrium_KE``).

    Unknowns ``x, z, theta`` of every kite and all mass positions, the other states kept
    at their guess (zero lateral states and velocities); equations ``du/dtau = dw/dtau =
    dq/dtau = 0`` for every kite and zero mass accelerations. Exact for mirror-symmetric
    configurations and controls; otherwise a first stage before the full Newton.
    """
    names = state_names(topo)
    free, eqs = [], []
    for k in range(1, topo.n_kites + 1):
        free += [f"kite{k}_x", f"kite{k}_z", f"kite{k}_theta"]
        eqs += [f"kite{k}_u", f"kite{k}_w", f"kite{k}_q"]
    nm = topo.n_masses
    base = 12 * topo.n_kites
    free += names[base : base + 3 * nm]
    eqs += names[base + 3 * nm :]
    return tuple(free), tuple(eqs)


def _state_variables(topo: Topology) -> list[Variable]:
    names = state_names(topo)
    out = []
    for k in range(topo.n_kites):
        for i in range(len(KITE_STATES)):
            out.append(Variable(names[12 * k + i], _KITE_QUANTITIES[i], f"kite {k + 1}: {_KITE_TEXT[i]}"))
    nm = topo.n_masses
    base = 12 * topo.n_kites
    for i in range(3 * nm):
        n = names[base + i]
        out.append(Variable(n, "length", f"{n.rsplit('_', 1)[0]}: {'xyz'[i % 3]}_E position"))
    for i in range(3 * nm):
        n = names[base + 3 * nm + i]
        out.append(Variable(n, "velocity", f"{n.rsplit('_', 1)[0]}: {'xyz'[i % 3]}_E velocity"))
    return out


def topology_of(model: Model) -> Topology:
    """The topology a KiteElastic model was built with."""
    links = tuple(TetherLink(*t) for t in model.options["tethers"])
    return Topology(n_kites=int(model.options["n_kites"]), tethers=links)

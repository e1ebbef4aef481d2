"""Natural modes of a KiteElastic equilibrium: eigenvalues, mode shapes, and which kites and
tethers each mode moves.

For a mirror-symmetric configuration (every tether has a mirror tether with the same ends,
masses and material, its attachment points reflected ``y -> -y``) at a symmetric
equilibrium, the Jacobian decouples exactly into a longitudinal and a lateral block under
the orthogonal change of variables: per kite ``{x, z, u, w, theta, q}`` /
``{y, v, phi, psi, p, r}``; per mirror pair of masses ``(x+ + x-, y+ - y-, z+ + z-)/sqrt 2``
/ ``(x+ - x-, y+ + y-, z+ - z-)/sqrt 2`` (positions and velocities alike); a mass on a
tether that is its own mirror contributes ``{x, z}`` / ``{y}``. Each block is then
diagonalised separately (half the size, 8 times less work), and every mode is labelled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..model import Model
from .kite_elastic import topology_of
from .kite_elastic_config import Topology

_LON = ("x", "z", "u", "w", "theta", "q")
_LAT = ("y", "v", "phi", "psi", "p", "r")


def body_labels(topology: Topology) -> list[str]:
    """The body each state belongs to: ``"kite3"`` or ``"tether5"`` (its masses)."""
    labels = [f"kite{k}" for k in range(1, topology.n_kites + 1) for _ in range(12)]
    owners = [f"tether{j}" for j, t in enumerate(topology.tethers, start=1) for _ in range(t.masses)]
    labels += [o for o in owners for _ in range(3)] * 2
    return labels


def mirror_tethers(model: Model, p: np.ndarray, tol: float = 1e-12) -> list[int] | None:
    """Mirror partner (0-based) of every tether, or ``None`` if the system is not
    mirror-symmetric about the ``x-z`` plane."""
    topo = topology_of(model)
    val = dict(zip(model.parameter_names, np.asarray(p, float), strict=True))
    keys = [s.name.split(".", 1)[1] for s in model.parameters if s.name.startswith("tether_1.")]

    def signature(j: int, mirrored: bool) -> tuple:
        t = topo.tethers[j]
        vals = []
        for key in keys:
            v = val[f"tether_{j + 1}.{key}"]
            vals.append(-v if mirrored and key in ("down_y", "up_y") else v)
        return (t.down, t.up, t.masses), np.array(vals)

    partner: list[int] = []
    for j in range(topo.n_tethers):
        link, mine = signature(j, True)
        found = None
        for i in range(topo.n_tethers):
            other_link, other = signature(i, False)
            if other_link == link and np.all(np.abs(other - mine) <= tol * (1 + np.abs(mine))):
                found = i
                break
        if found is None:
            return None
        partner.append(found)
    return partner


def symmetry_transform(model: Model, partner: list[int]) -> tuple[sp.csr_matrix, int]:
    """Orthogonal ``P`` with ``P y = [longitudinal; lateral]`` and the longitudinal size."""
    topo = topology_of(model)
    names = model.state_names
    idx = {n: i for i, n in enumerate(names)}
    lon: list[dict[int, float]] = []
    lat: list[dict[int, float]] = []
    for k in range(1, topo.n_kites + 1):
        lon += [{idx[f"kite{k}_{s}"]: 1.0} for s in _LON]
        lat += [{idx[f"kite{k}_{s}"]: 1.0} for s in _LAT]
    r = 1 / np.sqrt(2)
    for j, t in enumerate(topo.tethers):
        i = partner[j]
        if i < j:
            continue
        for m in range(1, t.masses + 1):
            for kind in ("", "v"):
                a = [idx[f"tether{j + 1}_mass{m}_{kind}{c}"] for c in "xyz"]
                if i == j:
                    lon += [{a[0]: 1.0}, {a[2]: 1.0}]
                    lat += [{a[1]: 1.0}]
                    continue
                b = [idx[f"tether{i + 1}_mass{m}_{kind}{c}"] for c in "xyz"]
                lon += [{a[0]: r, b[0]: r}, {a[1]: r, b[1]: -r}, {a[2]: r, b[2]: r}]
                lat += [{a[0]: r, b[0]: -r}, {a[1]: r, b[1]: r}, {a[2]: r, b[2]: -r}]
    rows, cols, data = [], [], []
    for row, entry in enumerate(lon + lat):
        for c, v in entry.items():
            rows.append(row)
            cols.append(c)
            data.append(v)
    n = len(names)
    return sp.csr_matrix((data, (rows, cols)), shape=(n, n)), len(lon)


@dataclass
class NaturalModes:
    """Eigen-decomposition of a KiteElastic linearisation.

    Attributes
    ----------
    eigenvalues
        Dimensionless eigenvalues, sorted by real part (descending), then imaginary part.
    vectors
        Eigenvectors (columns, unit 2-norm) in LAKSA's state order.
    symmetry
        ``"longitudinal"``, ``"lateral"`` or ``"mixed"`` (no split) per mode.
    bodies
        Body names (``kite1..``, ``tether1..``), the rows of ``participation``.
    participation
        Share of each body in each mode's ``|v|**2`` (columns sum to 1).
    time_scale
        Seconds per unit of tau.
    split_error
        Largest coupling entry between the blocks relative to ``max |A|`` (``nan`` if not
        split).
    """

    eigenvalues: np.ndarray
    vectors: np.ndarray
    symmetry: list[str]
    bodies: list[str]
    participation: np.ndarray
    time_scale: float
    split_error: float = float("nan")

    def dominant_bodies(self, k: int, threshold: float = 0.05) -> list[tuple[str, float]]:
        """Bodies moved by mode ``k`` (share above ``threshold``), largest first."""
        w = self.participation[:, k]
        order = np.argsort(-w)
        return [(self.bodies[i], float(w[i])) for i in order if w[i] >= threshold]

    def table(self, n: int | None = None) -> str:
        """Plain-text table of the first ``n`` modes (all by default)."""
        head = f"{'#':>4} {'eigenvalue (dimensionless)':>30} {'f [Hz]':>9} {'symmetry':>12}  bodies moved"
        rows = [head, "-" * len(head)]
        for k in range(len(self.eigenvalues) if n is None else min(n, len(self.eigenvalues))):
            lam = self.eigenvalues[k]
            f = abs(lam.imag) / self.time_scale / (2 * np.pi)
            bodies = ", ".join(f"{b} {w:.2f}" for b, w in self.dominant_bodies(k)[:4])
            rows.append(
                f"{k + 1:>4} {lam.real:>14.7g} {lam.imag:>+14.7g}j {f:>9.4g} {self.symmetry[k]:>12}  {bodies}"
            )
        return "\n".join(rows)


def _sorted(lam: np.ndarray, V: np.ndarray, labels: list[str]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    order = np.lexsort((-lam.imag, -lam.real))
    return lam[order], V[:, order], [labels[i] for i in order]


def natural_modes(
    model: Model,
    A: np.ndarray,
    p: np.ndarray,
    *,
    split: bool = True,
    split_tol: float = 1e-9,
) -> NaturalModes:
    """Eigenvalues, mode shapes and body participation of the Jacobian ``A``.

    Parameters
    ----------
    model
        A KiteElastic model.
    A
        ``d(dy/dtau)/dy`` at an equilibrium (dense or sparse).
    p
        Parameter vector (SI), used to detect mirror symmetry.
    split
        Decouple longitudinal and lateral blocks when the system is mirror-symmetric and
        the coupling is below ``split_tol * max|A|``; otherwise one full eigenproblem.
    """
    A = A.toarray() if sp.issparse(A) else np.asarray(A, float)
    n = A.shape[0]
    topo = topology_of(model)
    T = model.reference_scales(p)[1]
    partner = mirror_tethers(model, p) if split else None
    split_error = float("nan")
    done = False
    if partner is not None:
        P, n_lon = symmetry_transform(model, partner)
        B = P @ (P @ A.T).T  # P A P^T
        scale = max(np.max(np.abs(A)), 1e-300)
        split_error = max(np.max(np.abs(B[:n_lon, n_lon:])), np.max(np.abs(B[n_lon:, :n_lon]))) / scale
        if split_error <= split_tol:
            l1, V1 = np.linalg.eig(B[:n_lon, :n_lon])
            l2, V2 = np.linalg.eig(B[n_lon:, n_lon:])
            W = np.zeros((n, n), complex)
            W[:n_lon, :n_lon] = V1
            W[n_lon:, n_lon:] = V2
            lam = np.concatenate([l1, l2])
            V = P.T @ W
            labels = ["longitudinal"] * n_lon + ["lateral"] * (n - n_lon)
            done = True
    if not done:
        lam, V = np.linalg.eig(A)
        labels = ["mixed"] * n
    lam, V, labels = _sorted(lam, V, labels)
    owner = body_labels(topo)
    bodies = list(dict.fromkeys(owner))
    G = sp.csr_matrix((np.ones(n), ([bodies.index(o) for o in owner], np.arange(n))), shape=(len(bodies), n))
    share = G @ (np.abs(V) ** 2)
    share = share / np.maximum(share.sum(axis=0, keepdims=True), 1e-300)
    return NaturalModes(lam, V, labels, bodies, np.asarray(share), T, split_error)

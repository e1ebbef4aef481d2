"""Collocation coefficients: points, differentiation, continuity and quadrature."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class CollocationScheme:
    """Lagrange basis on ``[0, 1]`` through ``0`` and the ``d`` collocation points.

    Attributes
    ----------
    points
        ``d + 1`` points, ``points[0] = 0``.
    C
        ``C[r, j]``: derivative at point ``j`` of basis polynomial ``r``.
    D
        ``D[r]``: value at 1 of basis polynomial ``r`` (interval end).
    B
        ``B[r]``: integral over ``[0, 1]`` of basis polynomial ``r``.
    W
        Quadrature weights on the ``d`` collocation points alone (Gauss-Legendre:
        exact to degree 2d-1, Gauss-Radau: 2d-2).
    order
        Order of the scheme at the mesh points (2d-1 Radau, 2d Legendre).
    """

    degree: int
    scheme: str
    points: np.ndarray
    C: np.ndarray
    D: np.ndarray
    B: np.ndarray
    W: np.ndarray
    order: int

    def basis_at(self, s: float) -> np.ndarray:
        """Values of the ``d + 1`` basis polynomials at ``s`` in ``[0, 1]``."""
        out = np.ones(self.degree + 1)
        for r in range(self.degree + 1):
            for k in range(self.degree + 1):
                if k != r:
                    out[r] *= (s - self.points[k]) / (self.points[r] - self.points[k])
        return out


def lagrange_basis(points: np.ndarray, j: int) -> np.poly1d:
    """The Lagrange basis polynomial on ``points`` that is 1 at ``points[j]`` and 0 at
    the others."""
    coeff = np.array([1.0])
    for k in range(len(points)):
        if k != j:
            coeff = np.convolve(coeff, [1.0, -points[k]]) / (points[j] - points[k])
    return np.poly1d(coeff)


def collocation_scheme(degree: int, scheme: str = "radau") -> CollocationScheme:
    """Coefficients of the ``degree``-point Radau or Legendre scheme."""
    pts = np.append(0.0, ca.collocation_points(degree, scheme))
    d = degree
    C = np.zeros((d + 1, d + 1))
    D = np.zeros(d + 1)
    B = np.zeros(d + 1)
    for r in range(d + 1):
        poly = lagrange_basis(pts, r)
        D[r] = poly(1.0)
        dpoly = np.polyder(poly)
        for j in range(d + 1):
            C[r, j] = dpoly(pts[j])
        B[r] = np.polyint(poly)(1.0)
    W = np.array([np.polyint(lagrange_basis(pts[1:], j))(1.0) for j in range(d)])
    order = 2 * d - 1 if scheme == "radau" else 2 * d
    return CollocationScheme(d, scheme, pts, C, D, B, W, order)

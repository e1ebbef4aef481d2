"""Passive rotation matrices (LAKSA's convention).

``R_nm`` maps components in frame ``m`` to components in frame ``n``:
``v_n = R_nm @ v_m``. Row ``k`` of ``R_nE`` is unit vector ``k`` of frame ``n`` in
Earth components.
"""

from __future__ import annotations

import casadi as ca


def rot_x(a: ca.SX) -> ca.SX:
    """Passive rotation by ``a`` about x."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, s), ca.horzcat(0, -s, c))


def rot_y(a: ca.SX) -> ca.SX:
    """Passive rotation by ``a`` about y."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, -s), ca.horzcat(0, 1, 0), ca.horzcat(s, 0, c))


def rot_z(a: ca.SX) -> ca.SX:
    """Passive rotation by ``a`` about z."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, s, 0), ca.horzcat(-s, c, 0), ca.horzcat(0, 0, 1))


def unit_vectors(R: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The frame's unit vectors (i, j, k) in the reference frame: the rows of ``R``."""
    return R[0, :].T, R[1, :].T, R[2, :].T


def body_angular_velocity(R: ca.SX, x: ca.SX, xdot: ca.SX) -> ca.SX:
    """Angular velocity in the rotating frame's components.

    Uses ``[omega]_x = -Rdot R^T`` with ``Rdot`` the total time derivative of ``R(x)``
    along ``xdot``.
    """
    Rdot = ca.reshape(ca.jtimes(ca.vec(R), x, xdot), 3, 3)
    W = -Rdot @ R.T
    return ca.vertcat(W[2, 1], W[0, 2], W[1, 0])


def euler_321(R: ca.SX) -> ca.SX:
    """Yaw, pitch, roll ``(psi, theta, phi)`` of ``R = Rx(phi) Ry(theta) Rz(psi)``."""
    theta = -ca.asin(R[0, 2])
    psi = ca.atan2(R[0, 1], R[0, 0])
    phi = ca.atan2(R[1, 2], R[2, 2])
    return ca.vertcat(psi, theta, phi)

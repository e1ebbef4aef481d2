"""Grid and variable layout of the output-error collocation problem.

The mesh points are every ``q``-th sample time; the NLP vector holds the free parameters
(scaled by their starting magnitude), the ``nx x (M d + 1)`` Radau collocation columns,
then the state at every sample between mesh points. :class:`OutputErrorLayout` knows
where each of them sits (packing, splitting, interpolation, the NLP index of an
interval's or a sample's local variables and the constant links of the inner samples);
the equations are in :mod:`laksa_ocp.identification.transcription`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..model import Model
from ..ocp.scheme import collocation_scheme
from .measurements import Measurements


@dataclass
class OutputErrorLayout:
    """Grid and variable layout of the collocation NLP of one identification.

    Where every unknown sits in the NLP vector and how it is packed, split and
    interpolated; the equations are those of
    :class:`~laksa_ocp.identification.transcription.OutputErrorTranscription`.

    Parameters
    ----------
    model
        The model.
    p_fixed
        Full parameter vector (SI, model order); the fixed parameters keep these values
        (they are folded into the kernels as constants).
    free
        Indices (in ``p``) of the free parameters.
    theta_scale
        Scale of each free parameter: the NLP variable is ``p[free] / theta_scale``.
    time
        Sample times [s], shape ``(n,)``.
    controls
        Recorded controls (SI) at the sample times, shape ``(n, n_controls)``.
    measured
        The measured signals and weights on the same samples.
    samples_per_interval
        Samples per collocation interval (the mesh is every ``q``-th sample).
    degree
        Radau collocation degree.
    prior_weight, prior_center
        Optional a-priori information on the scaled free parameters: the residuals
        ``prior_weight * (xi - prior_center)`` follow the measurement residuals.
    """

    model: Model
    p_fixed: np.ndarray
    free: Sequence[int]
    theta_scale: np.ndarray
    time: np.ndarray
    controls: np.ndarray
    measured: Measurements
    samples_per_interval: int = 1
    degree: int = 3
    prior_weight: np.ndarray | None = None
    prior_center: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.free = [int(i) for i in self.free]
        self.theta_scale = np.asarray(self.theta_scale, float)
        self.p_fixed = np.asarray(self.p_fixed, float)
        self.time = np.asarray(self.time, float)
        self.scheme = collocation_scheme(self.degree, "radau")
        self.nx, self.nu, self.nf = self.model.n_states, self.model.n_controls, len(self.free)
        self.n_sig = len(self.measured.refs)
        n = self.time.size
        q = int(self.samples_per_interval)
        if q < 1:
            raise ValueError("samples_per_interval must be >= 1")
        mesh = list(range(0, n, q))
        if mesh[-1] != n - 1:
            mesh.append(n - 1)
        self.mesh = np.asarray(mesh)
        self.mesh_time = self.time[self.mesh]
        self.M = self.mesh.size - 1
        self.n_cols = self.M * self.degree + 1
        # where each sample's state lives: a mesh column, or an inner variable
        interval = np.clip(np.searchsorted(self.mesh, np.arange(n), side="right") - 1, 0, self.M - 1)
        on_mesh = np.isin(np.arange(n), self.mesh)
        self.inner = np.flatnonzero(~on_mesh)
        self.inner_interval = interval[self.inner]
        h = np.diff(self.mesh_time)
        self.inner_fraction = (self.time[self.inner] - self.mesh_time[self.inner_interval]) / h[
            self.inner_interval
        ]
        self.n_inner = self.inner.size
        offsets = np.empty(n, np.int64)
        offsets[self.mesh] = self.nf + self.nx * self.degree * np.arange(self.M + 1)
        offsets[self.inner] = self.nf + self.nx * self.n_cols + self.nx * np.arange(self.n_inner)
        self.sample_offset = offsets
        if self.prior_weight is None:
            self.prior_weight, self.prior_center = np.zeros(self.nf), np.zeros(self.nf)
        self.prior_weight = np.broadcast_to(np.asarray(self.prior_weight, float), (self.nf,)).copy()
        self.prior_center = np.broadcast_to(np.asarray(self.prior_center, float), (self.nf,)).copy()
        self.prior_rows = np.flatnonzero(self.prior_weight)

    @staticmethod
    def radau_points(degree: int) -> np.ndarray:
        """The collocation points in ``(0, 1]`` (the last is 1)."""
        return collocation_scheme(degree, "radau").points[1:]

    # -- layout ------------------------------------------------------------------------
    @property
    def n_w(self) -> int:
        return self.nf + self.nx * (self.n_cols + self.n_inner)

    @property
    def n_collocation(self) -> int:
        return self.nx * self.degree * self.M

    @property
    def n_g(self) -> int:
        return self.n_collocation + self.nx * self.n_inner

    @property
    def n_data(self) -> int:
        """Number of measurement residuals (every signal at every sample, 0 where missing)."""
        return self.n_sig * self.time.size

    @property
    def n_r(self) -> int:
        return self.n_data + self.prior_rows.size

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(theta, Z)``: free parameters (SI) and the ``nx x n_cols`` collocation columns."""
        w = np.asarray(w, float).ravel()
        Z = np.reshape(w[self.nf : self.nf + self.nx * self.n_cols], (self.n_cols, self.nx)).T
        return w[: self.nf] * self.theta_scale, Z

    def sample_states(self, w: np.ndarray) -> np.ndarray:
        """State at every sample, ``(n, nx)``."""
        w = np.asarray(w, float).ravel()
        return np.stack([w[o : o + self.nx] for o in self.sample_offset])

    def pack(self, theta: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """NLP vector from free parameters (SI) and collocation columns (inner sample
        states interpolated from them)."""
        Z = np.asarray(Z, float)
        Yin = self.interpolate(Z)
        return np.concatenate([np.asarray(theta, float) / self.theta_scale, Z.T.ravel(), Yin.T.ravel()])

    def interpolate(self, Z: np.ndarray) -> np.ndarray:
        """Inner sample states ``(nx, n_inner)`` from the collocation polynomials of ``Z``."""
        d = self.degree
        out = np.empty((self.nx, self.n_inner))
        for q, (i, s) in enumerate(zip(self.inner_interval, self.inner_fraction, strict=True)):
            out[:, q] = Z[:, i * d : i * d + d + 1] @ self.scheme.basis_at(s)
        return out

    def parameters(self, theta: np.ndarray) -> np.ndarray:
        """Full parameter vector with the free ones set to ``theta`` (SI)."""
        p = self.p_fixed.copy()
        p[self.free] = np.asarray(theta, float).ravel()
        return p

    def collocation_times(self) -> np.ndarray:
        """Times [s] of every collocation column."""
        h = np.diff(self.mesh_time)
        inner = self.mesh_time[:-1, None] + h[:, None] * self.scheme.points[None, 1:]
        return np.concatenate([[self.mesh_time[0]], inner.ravel()])

    def column_controls(self) -> np.ndarray:
        """Recorded controls (SI) linearly interpolated at every collocation column, ``(nu, n_cols)``."""
        tc = self.collocation_times()
        return np.stack([np.interp(tc, self.time, self.controls[:, i]) for i in range(self.nu)])

    def _interval_global(self, local: np.ndarray) -> np.ndarray:
        """NLP index ``(M, len(local))`` of local interval variables (columns, then xi)."""
        n_states = self.nx * (self.degree + 1)
        base = self.nf + self.nx * self.degree * np.arange(self.M)[:, None]
        return np.where(local[None, :] < n_states, base + local[None, :], (local - n_states)[None, :])

    def _sample_global(self, local: np.ndarray) -> np.ndarray:
        """NLP index ``(n, len(local))`` of local sample variables (state, then xi)."""
        base = self.sample_offset[:, None]
        return np.where(local[None, :] < self.nx, base + local[None, :], (local - self.nx)[None, :])

    @cached_property
    def _link_jacobian(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Triplets of the (constant) Jacobian of the inner-sample links
        ``y_q - sum_r l_r(s_q) Z[:, i_q d + r]``."""
        nx, d = self.nx, self.degree
        rows, cols, vals = [], [], []
        for q, (i, s) in enumerate(zip(self.inner_interval, self.inner_fraction, strict=True)):
            r0 = self.n_collocation + q * nx
            ell = self.scheme.basis_at(s)
            for c in range(nx):
                rows.append(r0 + c)
                cols.append(self.nf + nx * (self.n_cols + q) + c)
                vals.append(1.0)
                for r in range(d + 1):
                    rows.append(r0 + c)
                    cols.append(self.nf + nx * (i * d + r) + c)
                    vals.append(-ell[r])
        return np.asarray(rows, np.int64), np.asarray(cols, np.int64), np.asarray(vals)

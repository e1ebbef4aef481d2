"""Physical plausibility of results, from the models' named outputs.

A result can be a correct solution of the equations and still describe something that
cannot happen: rigid lines in compression (a negative ``tension*`` output), lines that
carry no load at all (slack), the vehicle at or below the ground (``altitude <= 0``) or
non-finite numbers. :func:`physical_warnings` lists each such finding in one line; the
result objects carry the list (``Equilibrium.warnings``, ``Trajectory.warnings``) and a
status that is not plain success, and the CLI prints the lines and exits with code 3.

The physics is not changed: the checks only read outputs the models already compute.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

#: a line tension at or below this fraction of the largest tension counts as slack
#: (round-off of a force balance is ~1e-12 of the forces involved; 1e-9 is far above it
#: and far below any loaded line of a flying kite)
SLACK_FRACTION = 1e-9


def _first(mask: np.ndarray, times: np.ndarray | None) -> str:
    if times is None or mask.ndim == 0:
        return ""
    k = int(np.argmax(mask.reshape(len(mask), -1).any(axis=1)))
    return f" (first at t = {times[k]:.4g} s)"


def axial_joint_forces(outputs: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Signed tension at each joint of a tether of rods (``> 0`` pulling, ``< 0`` pushing),
    from the outputs ``tether_forces`` (joint forces, 3 per node) and ``node_positions``
    when a model has both: the joint force projected on its rod, from the ground to the
    vehicle. (Such a model's ``tension*`` outputs are magnitudes, blind to the sign.)"""
    if "tether_forces" not in outputs or "node_positions" not in outputs:
        return {}
    F = np.asarray(outputs["tether_forces"], dtype=float)
    X = np.asarray(outputs["node_positions"], dtype=float)
    F = F.reshape(*F.shape[:-1], -1, 3)
    X = X.reshape(*X.shape[:-1], -1, 3)
    n = X.shape[-2] - 1
    if n < 1 or F.shape[-2] != n + 1:
        return {}
    out = {}
    for j in range(n + 1):
        a, b = (j, j + 1) if j < n else (n - 1, n)
        d = X[..., b, :] - X[..., a, :]
        d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)
        out[f"axial tether force at node {j}"] = np.sum(F[..., j, :] * d, axis=-1)
    return out


def physical_warnings(
    outputs: Mapping[str, Any],
    state: np.ndarray | None = None,
    times: np.ndarray | None = None,
    *,
    slack: bool = True,
) -> list[str]:
    """One line per physically impossible finding in ``outputs`` (SI, by name).

    Parameters
    ----------
    outputs
        Named outputs, scalars (an equilibrium) or series whose first axis is time.
    state
        The state(s) too, checked for non-finite values.
    times
        Times [s] of the series (to say when a finding first occurs).
    slack
        Also report lines without load (:data:`SLACK_FRACTION`); meant for equilibria,
        where a slack line means the trim is degenerate (a line may go slack for a
        moment along a trajectory).

    Returns
    -------
    list of str
        Empty when nothing is wrong.
    """
    out: list[str] = []
    arrays = {k: np.asarray(v, dtype=float) for k, v in outputs.items()}
    bad = []
    if arrays and not _all_finite(arrays.values()):
        bad = [k for k, a in arrays.items() if not np.all(np.isfinite(a))]
    if state is not None and not np.all(np.isfinite(state)):
        bad.insert(0, "state")
    if bad:
        out.append(f"non-finite values in {', '.join(bad)}")
    tensions = {k: a for k, a in arrays.items() if "tension" in k and a.size}
    tensions.update(axial_joint_forces(outputs))
    if tensions:
        peak = max(_nanmax(np.abs(v)) for v in tensions.values())
        for name, v in tensions.items():
            if (v < 0).any():
                out.append(
                    f"{name} is compressive (minimum {_nanmin(v):.4g} N < 0): a line cannot push"
                    + _first(v < 0, times)
                )
            elif slack and (v <= SLACK_FRACTION * peak).any():
                out.append(f"{name} is slack (minimum {_nanmin(v):.4g} N)")
    if "altitude" in arrays:
        alt = arrays["altitude"]
        if (alt <= 0).any():
            out.append(
                f"the vehicle is at or below the ground (altitude {_nanmin(alt):.4g} m)"
                + _first(alt <= 0, times)
            )
    return out


#: arrays up to this size are checked for finiteness together (one concatenation);
#: larger ones by their sums
_SMALL = 64


def _all_finite(arrays) -> bool:
    """Whether every value of ``arrays`` is finite. Small arrays are joined and checked
    at once; a large one by its sum (finite when every term is: it overflows only where
    values near 1e308 are summed, and then each value is checked)."""
    small, large = [], []
    for a in arrays:
        (small if a.size <= _SMALL else large).append(a)
    if small and not np.isfinite(np.concatenate([a.ravel() for a in small])).all():
        return False
    with np.errstate(over="ignore", invalid="ignore"):
        for a in large:
            if not np.isfinite(np.add.reduce(a, axis=None)) and not np.isfinite(a).all():
                return False
    return True


def _nanmax(v: np.ndarray) -> float:
    """``np.nanmax(v)`` as a float (``np.max`` where ``v`` has no ``nan``: the same
    value, without NumPy's ``nan`` bookkeeping)."""
    m = float(v.max())
    return float(np.nanmax(v)) if m != m else m


def _nanmin(v: np.ndarray) -> float:
    """``np.nanmin(v)`` as a float (see :func:`_nanmax`)."""
    m = float(v.min())
    return float(np.nanmin(v)) if m != m else m
